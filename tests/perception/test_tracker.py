"""Track association (Mahalanobis gate) and Kalman fusion of static objects."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from services.perception.core.detection import Detection
from services.perception.core.tracker import (
    StaticKalmanFilter,
    Tracker,
    TrackerConfig,
    assign,
    measurement_cov,
)


def _det(name, pos, cam=(0.0, 0.0, 1.4)):
    pos = np.asarray(pos, float)
    ray = pos - np.asarray(cam)
    r = float(np.linalg.norm(ray))
    return Detection(name, (0, 0, 10, 10), (5.0, 5.0), 100, float(np.arctan2(ray[1], ray[0])), 0.0,
                     r, r, r, pos, ray / r, False)


def test_static_filter_is_filterpys_kalman_filter_bit_for_bit():
    kalman = pytest.importorskip("filterpy.kalman")
    rng = np.random.default_rng(3)
    cfg = TrackerConfig()
    x0 = rng.normal(0, 2, (3, 1))
    p0 = measurement_cov(rng.normal(0, 1, 3), 2.0, cfg)
    ref = kalman.KalmanFilter(dim_x=3, dim_z=3)
    ref.x, ref.F, ref.H, ref.P, ref.Q = x0.copy(), np.eye(3), np.eye(3), p0.copy(), np.eye(3) * 1e-6
    ours = StaticKalmanFilter(x0.copy(), p0.copy(), np.eye(3) * 1e-6)
    for _ in range(30):
        z = rng.normal(0, 2, (3, 1))
        r = measurement_cov(rng.normal(0, 1, 3), float(rng.uniform(0.5, 5)), cfg, 0.1)
        ref.predict()
        ref.update(z, R=r)
        ours.predict()
        ours.update(z, R=r)
        assert ours.x.tobytes() == ref.x.tobytes() and ours.P.tobytes() == ref.P.tobytes()


def test_fusion_converges_to_truth_and_ids_are_deterministic():
    rng = np.random.default_rng(5)
    truth = {"A": np.array([3.9, 0.7, 0.9]), "B": np.array([2.8, 4.9, 0.9])}
    cfg = TrackerConfig()
    tr = Tracker(cfg)
    cams = [np.array([0.5, 2.75, 1.4]) + rng.normal(0, 0.5, 3) * [1, 1, 0] for _ in range(10)]
    for k, cam in enumerate(cams):
        dets = []
        for name, t in truth.items():
            r = measurement_cov(t - cam, np.linalg.norm(t - cam), cfg)
            dets.append(_det(name, rng.multivariate_normal(t, r), cam))
        tr.update(dets, float(k))
    assert [t.id for t in tr.tracks] == ["A-1", "B-1"]
    for t in tr.tracks:
        assert t.detections == 10
        assert np.linalg.norm(t.position_m - truth[t.class_name]) < 0.1
        assert np.all(np.linalg.eigvalsh(t.covariance_m2) < 0.01)


def test_two_same_class_objects_stay_separate():
    tr = Tracker()
    for k in range(5):
        out = tr.update([_det("A", [3.0, 1.0, 0.9]), _det("A", [3.0, 3.0, 0.9])], float(k))
        assert [t.id for t in out] == ["A-1", "A-2"]
    assert len(tr.tracks) == 2


def test_far_detection_starts_new_track_and_classes_never_mix():
    tr = Tracker()
    tr.update([_det("A", [3.0, 1.0, 0.9])], 0.0)
    tr.update([_det("A", [4.5, 1.0, 0.9]), _det("B", [3.0, 1.0, 0.9])], 1.0)
    assert [t.id for t in tr.tracks] == ["A-1", "A-2", "B-1"]


def test_non_finite_detection_ignored(caplog):
    tr = Tracker()
    out = tr.update([_det("A", [np.nan, 1.0, 0.9]), _det("A", [3.0, 1.0, 0.9])], 0.0)
    assert out[0] is None and out[1] is not None
    assert len(tr.tracks) == 1
    assert "non-finite" in caplog.text


def test_close_detection_joins_the_track_and_converging_tracks_merge():
    tr = Tracker(TrackerConfig(same_object_radius_m=0.3))
    tr.update([_det("A", [3.0, 1.0, 0.9], cam=(2.0, 1.0, 1.4))], 0.0)
    # 0.25 m off with a 1 m range: outside the Mahalanobis gate, inside the object radius
    out = tr.update([_det("A", [3.25, 1.0, 0.9], cam=(2.0, 1.0, 1.4))], 1.0)
    assert [t.id for t in tr.tracks] == ["A-1"] and out[0].id == "A-1"
    # a second track 0.5 m away, then both pulled together by detections in between
    tr.update([_det("A", [3.7, 1.0, 0.9], cam=(2.0, 1.0, 1.4))], 2.0)
    assert [t.id for t in tr.tracks] == ["A-1", "A-2"]
    for k in range(6):
        tr.update([_det("A", [3.3, 1.0, 0.9], cam=(2.0, 1.0, 1.4)),
                   _det("A", [3.45, 1.0, 0.9], cam=(2.0, 1.0, 1.4))], 3.0 + k)
    assert [t.id for t in tr.tracks] == ["A-1"]
    assert tr.tracks[0].detections >= 10


def test_a_verified_detection_re_seats_a_track_that_fused_two_boxes():
    """Two A boxes 1 m apart seen from 7 m as one blob (or alternately, inside the wide
    across-ray gate) make one track between them; SIFT then verifies one of them from 1.5 m:
    the verified track stands where that box is, not between the two."""
    box_1, box_2 = np.array([6.69, 1.43, 0.2]), np.array([7.73, 0.53, 0.2])
    tr = Tracker(sizes_m={"A": (0.4, 0.4, 0.4)})
    tr.update([_det("A", (box_1 + box_2) / 2, (0.5, 1.0, 1.4))], 0.0)
    track = tr.tracks[0]
    near = _det("A", box_2 + [0.05, 0.0, 0.0], (6.3, 0.5, 1.4))
    assert tr.pin(track, near)
    assert np.linalg.norm(track.position_m[:2] - box_2[:2]) < 0.1
    assert not tr.pin(track, _det("A", box_2, (6.3, 0.5, 1.4)))  # already there: kept


def _brute_force(cost: np.ndarray) -> tuple[int, float]:
    """(most gated pairs, least total gated cost) over every assignment of the smaller side."""
    n, m = cost.shape
    best = (-1, np.inf)
    small, large = (n, m) if n <= m else (m, n)
    c = cost if n <= m else cost.T
    for cols in itertools.permutations(range(large), small):
        pairs = [c[r, col] for r, col in enumerate(cols) if np.isfinite(c[r, col])]
        key = (len(pairs), sum(pairs))
        if key[0] > best[0] or (key[0] == best[0] and key[1] < best[1] - 1e-12):
            best = key
    return best


def test_assignment_is_optimal_against_brute_force():
    """``assign`` pairs as many detections with tracks inside the gate as any assignment
    can, at the least total cost (every assignment of up to 5 x 5 enumerated), rows in
    ascending order, each row and column at most once."""
    rng = np.random.default_rng(7)
    for _ in range(400):
        n, m = (int(k) for k in rng.integers(1, 6, 2))
        cost = rng.random((n, m)) * 12.0
        cost[rng.random((n, m)) < 0.45] = np.inf
        rows, cols = assign(cost)
        assert len(rows) == min(n, m) and list(rows) == sorted(set(rows.tolist()))
        assert len(set(cols.tolist())) == len(cols)
        gated = [cost[r, c] for r, c in zip(rows, cols, strict=True) if np.isfinite(cost[r, c])]
        count, total = _brute_force(cost)
        assert len(gated) == count
        assert sum(gated) == pytest.approx(total, abs=1e-9)
