"""Perception on simulator renders of the paper's room (needs sim/; ~10-20 s)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.perception.core.tracker import REJECTED, VERIFIED

from .sim_helpers import SimRig, face_on_viewpoint

PANS_RAD = [math.radians(a) for a in (-75, -50, -25, 0, 25, 50, 75)]


@pytest.fixture(scope="module")
def fig10():
    rig = SimRig("paper_fig10")
    yield rig
    rig.close()


@pytest.fixture(scope="module")
def distractors():
    rig = SimRig("distractors")
    yield rig
    rig.close()


def _look_around(rig, core, rng):
    s = rig.scenario.robot
    for k, pan in enumerate(PANS_RAD):
        res = rig.look(core, (s.start_m[0], s.start_m[1], s.start_yaw_rad), pan, float(k), rng)
        assert res.error is None


def test_fig10_look_around_finds_every_target_within_15cm(fig10):
    core = fig10.new_core()
    _look_around(fig10, core, np.random.default_rng(20))
    tracks = core.candidates()
    for obj in fig10.world.object_poses():
        mine = [t for t in tracks if t.class_name == obj.class_name]
        assert len(mine) == 1, [(t.id, t.position_m) for t in tracks]
        err = np.linalg.norm(mine[0].position_m[:2] - np.asarray(obj.center_m[:2]))
        assert err < 0.15, (obj.id, err)
        assert mine[0].detections >= 2  # seen in overlapping pans, fused


def test_fig10_each_target_verified_from_1_5_m_face_on(fig10):
    rng = np.random.default_rng(21)
    for obj in fig10.world.object_poses():
        core = fig10.new_core()
        xy = face_on_viewpoint(obj, 1.5, fig10.scenario.room.outline_m)
        res = fig10.look_at(core, xy, np.asarray(obj.center_m[:2]), 0.0, rng)
        mine = [o for o in res.observations if o.detection.class_name == obj.class_name]
        assert len(mine) == 1 and mine[0].scores is not None
        assert mine[0].scores.verified, (obj.id, mine[0].scores.inliers)
        assert core.tracker.get(mine[0].track_id).state == VERIFIED


def _check_distractors(rig, ranges_m, azimuths_deg, seed):
    rng = np.random.default_rng(seed)
    core = rig.new_core()
    _look_around(rig, core, rng)
    dis = [o for o in rig.world.object_poses() if not o.is_target]
    tracks = core.candidates()
    for d in dis:  # every distractor is a colour candidate
        near = [t for t in tracks if t.class_name == d.class_name
                and np.linalg.norm(t.position_m[:2] - np.asarray(d.center_m[:2])) < 0.3]
        assert len(near) == 1, d.id
    # approach each from several distances and sides: never verified
    for d in dis:
        c = np.asarray(d.center_m[:2])
        for r in ranges_m:
            for a in np.radians(azimuths_deg) + d.yaw_rad:
                xy = c + r * np.array([math.cos(a), math.sin(a)])
                res = rig.look_at(core, xy, c, 10.0, rng)
                for o in res.observations:
                    if np.linalg.norm(o.detection.position_m[:2] - c) < 0.4:
                        assert o.scores is None or not o.scores.verified, (d.id, o.scores)
        tr = [t for t in core.candidates() if t.class_name == d.class_name
              and np.linalg.norm(t.position_m[:2] - c) < 0.3]
        assert tr and all(t.state == REJECTED for t in tr), [(t.id, t.state, t.p_target)
                                                             for t in tr]


def test_distractors_detected_never_verified(distractors):
    """Look-around from the start, then each distractor face-on and from the edges."""
    _check_distractors(distractors, (1.0, 1.5, 2.5), (0, 45, 90, 180, 270), seed=22)


@pytest.mark.slow
def test_distractors_never_verified_from_any_distance(distractors):
    _check_distractors(distractors, (0.8, 1.2, 1.8, 2.5, 3.5, 5.0),
                       (0, 30, 60, 90, 135, 180, 225, 270, 315), seed=23)


def test_target_hidden_behind_another_is_not_rejected(fig10):
    """C seen behind A: its blob's outline has A in front, so failed SIFT attempts do not
    count against it (the appearance model assumes an unoccluded box)."""
    rng = np.random.default_rng(24)
    core = fig10.new_core()
    objs = {o.id: o for o in fig10.world.object_poses()}
    c, a = np.asarray(objs["C"].center_m[:2]), np.asarray(objs["A"].center_m[:2])
    u = (a - c) / np.linalg.norm(a - c)
    for k, d in enumerate((0.8, 1.5, 2.5)):
        res = fig10.look_at(core, a + d * u, c, float(k), rng)
        hidden = [o for o in res.observations if o.detection.class_name == "C"]
        assert hidden and all(o.detection.occluded_frac > 0.1 for o in hidden)
    tr_c = [t for t in core.candidates() if t.class_name == "C"]
    assert tr_c and all(t.state != REJECTED and t.p_target == 0.5 for t in tr_c)
    assert core.counts["partly_hidden"] >= 3
    assert any(t.class_name == "A" and t.state == VERIFIED for t in core.candidates())
