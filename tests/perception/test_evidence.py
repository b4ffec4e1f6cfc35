"""P(real object) as the planner sees it: a new track starts at the declared prior, two
tracks of one object merged into one add their evidence, the node publishes both numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.perception.core.detection import Detection
from services.perception.core.tracker import Tracker, TrackerConfig, combine_evidence

SIZES_M = {"A": (0.4, 0.4, 0.4)}


def _det(pos, cam=(3.0, 0.0, 1.4)) -> Detection:
    pos = np.asarray(pos, float)
    ray = pos - np.asarray(cam, float)
    r = float(np.linalg.norm(ray))
    return Detection("A", (0, 0, 10, 10), (5.0, 5.0), 100, float(np.arctan2(ray[1], ray[0])),
                     float(np.arcsin(ray[2] / r)), r, r, r, pos, ray / r, False, 0.0)


def _logit(p: float) -> float:
    return math.log(p) - math.log1p(-p)


def test_a_new_track_starts_at_the_declared_prior():
    tr = Tracker(TrackerConfig(p_real_prior=0.3), SIZES_M)
    (t,) = tr.update([_det((3.0, 2.0, 0.9))], 0.0)
    assert t.p_target == pytest.approx(0.3)


@pytest.mark.parametrize(("p_a", "p_b", "prior"), [(0.1, 0.2, 0.5), (0.9, 0.05, 0.5),
                                                   (0.3, 0.3, 0.3), (0.7, 0.6, 0.2)])
def test_combined_evidence_adds_log_odds_less_the_prior_once(p_a, p_b, prior):
    z = _logit(p_a) + _logit(p_b) - _logit(prior)
    assert combine_evidence(p_a, p_b, prior) == pytest.approx(1.0 / (1.0 + math.exp(-z)))
    # no evidence in one of them: the other's posterior unchanged
    assert combine_evidence(p_a, prior, prior) == pytest.approx(p_a)
    assert 0.0 < combine_evidence(1e-30, 1e-30, prior) < 1e-9  # clamped, never 0 or NaN


def test_two_tracks_of_one_object_merged_keep_both_tracks_evidence():
    tr = Tracker(TrackerConfig(), SIZES_M)
    box = np.array([3.0, 2.0, 0.9])
    a = tr.update([_det(box)], 0.0)[0]
    b = tr.update([_det(box + [0.5, 0.0, 0.0])], 1.0)[0]
    assert [t.id for t in tr.tracks] == ["A-1", "A-2"]
    a.p_target, b.p_target = 0.2, 0.25  # each failed a SIFT look
    for k in range(4):  # views in between pull A-2 within the radius of A-1
        tr.update([_det(box + [0.3, 0.0, 0.0])], 2.0 + k)
    (t,) = tr.tracks
    assert t.p_target == pytest.approx(combine_evidence(0.2, 0.25, 0.5))
    assert t.p_target < 0.2


def _core_with_track(box):
    from services.perception.core.pipeline import PerceptionCore
    from sim.textures import face_textures

    core = PerceptionCore({"A": face_textures("A")}, SIZES_M)
    (t,) = core.tracker.update([_det(box)], 0.0)
    return core, t


def _scores(best: int, face: int = 1):
    from services.perception.core.verification import SurfaceScores

    inliers = np.zeros(6, dtype=int)
    inliers[face] = best
    return SurfaceScores("A", inliers, False, face, None)


def test_a_rejected_candidate_is_a_candidate_again_when_later_scores_raise_it():
    """A box on the floor: two empty views from 3.5 m make P(real) fall below
    reject_p_target (rejected); a view from 2 m with 10 inliers on the face towards the
    camera (below the verification threshold) raises it again, so the track is a candidate
    again and the planner can still verify it; empty views then reject it once more."""
    from services.perception.core.camera import CameraPose, Intrinsics
    from services.perception.core.tracker import CANDIDATE, REJECTED

    box = np.array([3.0, 2.0, 0.2])
    core, t = _core_with_track(box)
    intr = Intrinsics(554.3, 554.3, 319.5, 239.5, 640, 480)
    states, ps = [], []
    for d, best in ((3.5, 0), (3.5, 0), (2.0, 10), (3.5, 0), (3.5, 0), (3.5, 0)):
        cam = np.array([box[0] - d, box[1], 1.4])
        pose = CameraPose.from_yaw_pitch(cam, 0.0, math.atan2(1.4 - box[2], d))
        core._apply_scores(t, _scores(best), intr, pose)
        states.append(t.state)
        ps.append(t.p_target)
    reject = core.cfg.reject_p_target
    assert states[:2] == [CANDIDATE, REJECTED] and ps[1] < reject, ps
    assert states[2] == CANDIDATE and ps[2] > 0.5, ps  # raised by the 10-inlier view
    assert all(st == (REJECTED if p < reject else CANDIDATE)
               for st, p in zip(states[1:], ps[1:], strict=True))
    assert states[-1] == REJECTED, ps  # empty views again: rejected again
    assert core.counts["unrejected"] == 1 and core.counts["rejected"] == 2
