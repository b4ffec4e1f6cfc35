"""No ghost tracks: biased detections of one object give one track, distinct objects stay two.

The biased detections are the ones measured in the simulator (``test_measured_detection_error``,
numbers in ``services/perception/core/tracker.py``): clean views err ~0.03 m (p90 0.05 m)
along the ray; partial views (blob at the image border) of a floor box seen steeply from
1.4 m err up to 0.43 m along the ray, close table views up to 0.14 m across it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.perception.core.detection import Detection
from services.perception.core.tracker import VERIFIED, Tracker, TrackerConfig

from .sim_helpers import SimRig

# the paper's classes' box sizes
SIZES_M = {"A": (0.4, 0.4, 0.4), "B": (0.4, 0.4, 0.4), "C": (0.35, 0.35, 0.35)}
CLEAN_P90_M = 0.055  # measured p90 horizontal error of one clean detection (table and floor)


def _det(name: str, pos, cam=(0.0, 0.0, 1.4), border: bool = False,
         occluded: float = 0.0) -> Detection:
    pos = np.asarray(pos, float)
    ray = pos - np.asarray(cam, float)
    r = float(np.linalg.norm(ray))
    return Detection(name, (0, 0, 10, 10), (5.0, 5.0), 100, float(np.arctan2(ray[1], ray[0])),
                     float(np.arcsin(ray[2] / r)), r, r, r, pos, ray / r, border, occluded)


def _off(truth, cam, along_m: float = 0.0, across_m: float = 0.0, dz_m: float = 0.0):
    """truth moved along_m along the horizontal viewing ray from cam, across_m across it."""
    t, c = np.asarray(truth, float), np.asarray(cam, float)
    u = (t - c)[:2] / np.linalg.norm((t - c)[:2])
    return t + np.array([*(along_m * u + across_m * np.array([-u[1], u[0]])), dz_m])


def _ring(centre, dist_m: float, n: int, z_m: float = 1.4) -> list[tuple[float, float, float]]:
    c = np.asarray(centre, float)
    return [(c[0] + dist_m * math.cos(a), c[1] + dist_m * math.sin(a), z_m)
            for a in np.linspace(0.0, 2 * math.pi, n, endpoint=False) + 0.2]


# ---- unit tests ---------------------------------------------------------------------------
FLOOR_BOX = np.array([3.0, 2.0, 0.2])  # 0.4 m box on the floor (centre at 0.2 m)
TABLE_BOX = np.array([3.0, 2.0, 0.9])  # on a 0.7 m table


def test_biased_detections_of_one_object_give_one_track_after_many_confident_updates():
    tr = Tracker(TrackerConfig(), SIZES_M)
    cams = _ring(FLOOR_BOX[:2], 2.5, 8)
    for k in range(60):  # many clean views from every side, with the measured +0.03 m bias
        cam = cams[k % len(cams)]
        tr.update([_det("A", _off(FLOOR_BOX, cam, along_m=0.03), cam)], float(k))
    assert np.all(np.sqrt(np.linalg.eigvalsh(tr.tracks[0].covariance_m2)) >= 0.05 - 1e-9)
    cam_near = (1.8, 2.0, 1.4)  # floor box 1.2 m away: only its far top part in view
    biased = [
        _det("A", _off(FLOOR_BOX, cam_near, along_m=0.43, dz_m=0.08), cam_near, border=True),
        _det("A", _off(FLOOR_BOX, cam_near, along_m=0.3), cam_near),  # clean flag, 0.3 along
        _det("A", _off(FLOOR_BOX, cam_near, across_m=0.3), cam_near),  # 0.3 m across the ray
        _det("A", _off(FLOOR_BOX, (3.0, 5.0, 1.4), along_m=0.35), (3.0, 5.0, 1.4)),  # 3 m
        _det("A", _off(FLOOR_BOX, (6.0, 2.0, 1.4), across_m=-0.3), (6.0, 2.0, 1.4),
             occluded=0.4),
    ]
    for k, det in enumerate(biased):
        out = tr.update([det], 100.0 + k)
        assert [t.id for t in tr.tracks] == ["A-1"] and out[0].id == "A-1"
    assert np.linalg.norm(tr.tracks[0].position_m[:2] - FLOOR_BOX[:2]) < 0.1


def test_ghost_started_first_is_absorbed_by_the_clean_views():
    """A partial view first (walking towards the box), then clean views: one track."""
    tr = Tracker(TrackerConfig(), SIZES_M)
    cam = (1.8, 2.0, 1.4)
    tr.update([_det("C", _off(FLOOR_BOX, cam, along_m=0.4), cam, border=True)], 0.0)
    for k, c in enumerate(_ring(FLOOR_BOX[:2], 2.0, 6)):
        tr.update([_det("C", _off(FLOOR_BOX, c, along_m=0.03), c)], 1.0 + k)
    assert [t.id for t in tr.tracks] == ["C-1"]
    assert np.linalg.norm(tr.tracks[0].position_m[:2] - FLOOR_BOX[:2]) < CLEAN_P90_M


def test_verified_track_absorbs_a_candidate_within_the_radius():
    tr = Tracker(TrackerConfig(), SIZES_M)
    cam = (3.0, 0.0, 1.4)
    a = tr.update([_det("A", TABLE_BOX, cam)], 0.0)[0]
    a.state, a.p_target, a.inliers_history = VERIFIED, 1.0, [40]
    # a second object? 0.5 m away across the ray: outside gate and radius -> a new track
    b = tr.update([_det("A", TABLE_BOX + [0.5, 0.0, 0.0], cam)], 1.0)[0]
    b.inliers_history.append(3)
    assert [t.id for t in tr.tracks] == ["A-1", "A-2"]
    # ... until views in between pull A-2 within the radius of A-1: merged into A-1
    for k in range(4):
        tr.update([_det("A", TABLE_BOX + [0.3, 0.0, 0.0], cam)], 2.0 + k)
    assert [t.id for t in tr.tracks] == ["A-1"]
    t = tr.tracks[0]
    assert t.state == VERIFIED and t.inliers_history == [40, 3] and t.detections == 6
    assert t.first_stamp_s == 0.0 and t.last_stamp_s == 5.0


def test_radius_is_per_class_smallest_footprint_side_with_override():
    tr = Tracker(TrackerConfig(), {"A": (0.4, 0.35, 0.3), "C": (0.35, 0.35, 0.35)})
    assert tr.radius_m("A") == pytest.approx(0.35) and tr.radius_m("C") == pytest.approx(0.35)
    assert tr.radius_m("unknown") == pytest.approx(0.4)
    assert Tracker(TrackerConfig(same_object_radius_m=0.3), SIZES_M).radius_m("A") == 0.3


def test_boxes_on_two_tables_1_4_m_apart_stay_two_tracks():
    tr = Tracker(TrackerConfig(), SIZES_M)
    b1, b2 = TABLE_BOX, TABLE_BOX + [1.4, 0.0, 0.0]
    for k, cam in enumerate(_ring((b1[:2] + b2[:2]) / 2, 2.0, 8) * 3):
        border = k % 3 == 0  # partial views too
        tr.update([_det("A", _off(b1, cam, 0.03 + 0.2 * border), cam, border),
                   _det("A", _off(b2, cam, 0.03), cam)], float(k))
        tr.update([_det("A", _off(b2, cam, 0.1 * border), cam, border)], k + 0.5)
    assert [t.id for t in tr.tracks] == ["A-1", "A-2"]
    for t, truth in zip(tr.tracks, (b1, b2), strict=True):
        assert np.linalg.norm(t.position_m[:2] - truth[:2]) < 0.1


@pytest.mark.parametrize("range_m", [1.5, 2.0, 3.0])
@pytest.mark.parametrize("together", [True, False])
def test_side_by_side_boxes_0_05_m_apart_seen_clearly_stay_two(range_m: float, together: bool):
    """Centres 0.45 m apart (0.4 m boxes), seen across the line of boxes from the front and
    obliquely, each estimate erring 0.03 m along the ray and 0.02 m towards the other box
    (the measured clean p90s); in one image or one box at a time."""
    tr = Tracker(TrackerConfig(), SIZES_M)
    b1, b2 = TABLE_BOX, TABLE_BOX + [0.45, 0.0, 0.0]
    mid = (b1 + b2) / 2
    for k, az in enumerate(np.radians([-90, -60, -120, -75, -105] * 4)):
        cam = (mid[0] + range_m * math.cos(az), mid[1] + range_m * math.sin(az), 1.4)
        d1 = _det("A", _off(b1, cam, 0.03) + [0.02, 0, 0], cam)
        d2 = _det("A", _off(b2, cam, 0.03) - [0.02, 0, 0], cam)
        if together:
            tr.update([d1, d2], float(k))
        else:
            tr.update([d1], float(k))
            tr.update([d2], k + 0.5)
    assert [t.id for t in tr.tracks] == ["A-1", "A-2"]
    assert np.linalg.norm(tr.tracks[0].position_m - tr.tracks[1].position_m) > 0.38


# ---- simulator ----------------------------------------------------------------------------
T_BOX = (2.5, 2.0)  # class A (0.4 m) on a table
F_BOX = (6.0, 4.5)  # class C (0.35 m) on the floor
F_BOX_B = (2.5, 5.0)  # class B (0.4 m) on the floor (measurement only, rarely in view)


def ghost_scenario():
    """A 9 x 7 m room: a table box, two floor boxes, a cabinet."""
    from sim.scenario import parse_scenario

    table = {"kind": "table", "center_m": list(T_BOX), "size_m": [0.6, 0.6, 0.7]}
    cabinet = {"kind": "cabinet", "center_m": [4.3, 3.3], "size_m": [0.5, 0.5, 1.0]}
    return parse_scenario({
        "name": "ghosts", "seed": 3,
        "room": {"outline_m": [[0, 0], [9, 0], [9, 7], [0, 7]]},
        "furniture": [table, cabinet],
        "objects": [
            {"id": "tA", "class": "A", "position_m": list(T_BOX), "z_m": 0.7, "yaw_rad": 0.4},
            {"id": "fC", "class": "C", "position_m": list(F_BOX), "z_m": 0.0, "yaw_rad": 1.0},
            {"id": "fB", "class": "B", "position_m": list(F_BOX_B), "z_m": 0.0,
             "yaw_rad": 0.2},
        ],
        "mission": {
            "robot": {"start_m": [0.5, 0.5], "start_yaw_rad": 0.0},
            "catalog": {k: {"value": 10.0, "expected_number": 1.0, "size_m": list(v),
                            "faces": f"catalog/paper/{k}"} for k, v in SIZES_M.items()},
        },
    })


@pytest.fixture(scope="module")
def rig():
    r = SimRig(ghost_scenario())
    yield r
    r.close()


def _approach(c, az_rad: float, r0_m: float, r1_m: float) -> list[tuple[float, float, float]]:
    """Robot poses walking towards c along azimuth az_rad, facing it, 0.25 m steps."""
    u = np.array([math.cos(az_rad), math.sin(az_rad)])
    return [(*(np.asarray(c) + r * u), az_rad + math.pi)
            for r in np.arange(r0_m, r1_m - 1e-9, -0.25)]


def ghost_prone_views() -> list[tuple[tuple[float, float, float], float]]:
    """(robot pose, pan): walking up to the floor box from three sides until it leaves the
    image's lower edge (the 0.3-0.43 m biased partial views); walking past the table box
    0.9 m aside until it leaves the image's side edge."""
    views = [(p, 0.0) for az in (0.3, 1.9, 3.5) for p in _approach(F_BOX, az, 2.5, 1.0)]
    views += [((x, T_BOX[1] - 0.9, 0.0), 0.0) for x in np.arange(0.8, 3.3, 0.25)]
    return views


def test_sim_ghost_prone_views_give_one_track_per_object(rig):
    """Reproduces the generated-room ghosts (before the fix: 2-4 tracks for the floor box,
    0.32-0.35 m apart) and asserts one track per object within the measured error."""
    core = rig.new_core()
    rng = np.random.default_rng(31)
    for k, (pose, pan) in enumerate(ghost_prone_views()):
        rgb, depth, cam = rig.frame(pose, pan, rng)
        assert core.process_frame(float(k), rgb, "rgb8", depth, rig.intr, cam,
                                  verify=False).error is None
    tracks = core.candidates()
    for obj in rig.world.object_poses():
        mine = [t for t in tracks if t.class_name == obj.class_name]
        assert len(mine) <= 1, [(t.id, t.position_m.round(2), t.detections) for t in mine]
        if obj.id == "fB":  # seen in passing only
            continue
        assert len(mine) == 1
        err = float(np.linalg.norm(mine[0].position_m[:2] - np.asarray(obj.center_m[:2])))
        # floor box: clean views from three sides -> within one clean view's p90; table box:
        # seen from one side, most views partial -> within a partial view's median (0.09 m)
        assert err < (CLEAN_P90_M if obj.id == "fC" else 0.09), (obj.id, err)
        assert mine[0].detections >= 8


# ---- measurement (slow) -------------------------------------------------------------------
def measure_detection_errors(rig: SimRig, seed: int = 1) -> list[tuple[str, float, bool,
                                                                             float, float]]:
    """One detection per view of each box from 8 sides x 6 distances (0.8-5 m) x 4 pans:
    (box id, camera -> true centre range, partial view?, horizontal error, along-ray error)."""
    core, tracker = rig.new_core(), Tracker(sizes_m=rig.sizes)
    rng = np.random.default_rng(seed)
    rows = []
    for obj in rig.world.object_poses():
        c = np.asarray(obj.center_m)
        for r in (0.8, 1.2, 1.8, 2.5, 3.5, 5.0):
            for az in np.radians(np.arange(0, 360, 45)) + 0.1:
                xy = c[:2] + r * np.array([math.cos(az), math.sin(az)])
                if not (0.35 < xy[0] < 8.65 and 0.35 < xy[1] < 6.65):
                    continue
                pose = (float(xy[0]), float(xy[1]), float(az + math.pi))
                for pan in np.radians([0.0, 20.0, 27.0, -27.0]):
                    rgb, depth, cam = rig.frame(pose, float(pan), rng)
                    for d in core.detect(rgb, depth, rig.intr, cam):
                        e = d.position_m - c
                        if d.class_name != obj.class_name or np.linalg.norm(e[:2]) > 0.8:
                            continue
                        u = d.ray_map[:2] / np.linalg.norm(d.ray_map[:2])
                        rows.append((obj.id, float(np.linalg.norm(c - cam.t_map_m)),
                                     tracker.is_partial(d), float(np.linalg.norm(e[:2])),
                                     float(e[:2] @ u)))
    return rows


@pytest.mark.slow
def test_measured_detection_error(rig):
    """Prints the error table behind TrackerConfig's sigma_floor_m / partial_sigma_frac
    (``pytest -m slow -s tests/perception/test_ghosts.py -k measured``, ~75 s)."""
    rows = measure_detection_errors(rig)
    for box in ("tA", "fB", "fC"):
        for partial in (False, True):
            for lo, hi in ((0.0, 1.5), (1.5, 2.5), (2.5, 9.0)):
                e = np.array([(r[3], r[4]) for r in rows if r[0] == box and r[2] == partial
                              and lo <= r[1] < hi])
                if e.size:
                    print(f"{box} {'partial' if partial else 'clean  '} {lo}-{hi} m n={len(e)}"
                          f" xy median {np.median(e[:, 0]):.3f} p90 "
                          f"{np.percentile(e[:, 0], 90):.3f} max {e[:, 0].max():.3f},"
                          f" along mean {e[:, 1].mean():+.3f}")
    clean = np.array([r[3] for r in rows if not r[2]])
    assert np.percentile(clean, 90) <= 0.06 and np.max([r[3] for r in rows]) < 0.6
