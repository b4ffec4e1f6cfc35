"""P_recog under the candidate's position uncertainty: the planner averages the appearance
model's P over the cubature points of the tracker's covariance, so a viewpoint where the
fixed tilt starts to cut the box off is not chosen as if the estimate were exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.bus import codec
from services.perception.core.appearance import AppearanceModel
from services.perception.core.recognition import p_recog_by_bin
from services.planner.core.recognition import position_offsets_m
from services.planner.world_model import WorldModel


def _cov(sx: float, sy: float, rot_rad: float = 0.0) -> np.ndarray:
    c, s = math.cos(rot_rad), math.sin(rot_rad)
    r = np.array([[c, -s], [s, c]])
    return r @ np.diag([sx * sx, sy * sy]) @ r.T


@pytest.mark.parametrize(("sx", "sy", "rot"), [(0.1, 0.1, 0.0), (0.2, 0.05, 0.7),
                                               (0.02, 0.3, -1.2)])
def test_cubature_points_have_the_covariance_and_zero_mean(sx, sy, rot):
    cov = _cov(sx, sy, rot)
    off = position_offsets_m(cov.ravel())
    assert off is not None and off.shape == (4, 2)
    assert np.allclose(off.mean(axis=0), 0.0, atol=1e-12)
    assert np.allclose(off.T @ off / 4.0, cov, atol=1e-12)


@pytest.mark.parametrize("bad", [
    [np.nan, 0.0, 0.0, 0.01],  # not finite
    [0.01, 0.02, 0.0, 0.01],  # not symmetric
    [0.01, 0.0, 0.0, -0.01],  # not positive semi-definite
    [0.01, 0.0, 0.0],  # not 2x2
    [1e-6, 0.0, 0.0, 1e-6],  # a millimetre: nothing to average
    [4.0, 0.0, 0.0, 4.0],  # 2 m: not a position estimate
])
def test_unusable_covariances_are_not_used(bad):
    assert position_offsets_m(bad) is None


def _world(cov_xy) -> WorldModel:
    cand = codec.make("eis_msgs/msg/Candidate", id="A-2", class_name="A",
                      position=codec.make("geometry_msgs/msg/Point", x=1.61, y=1.15, z=0.9),
                      covariance_xy=np.asarray(cov_xy, dtype=float))
    world = WorldModel(0.3, 1.4, {}, AppearanceModel.load())
    world.update("/perception/candidates",
                 codec.make("eis_msgs/msg/CandidateArray", candidates=[cand]))
    return world


def test_p_recog_is_the_mean_over_the_candidates_position_uncertainty():
    """Generated room 7010: A on a table estimated at (1.61, 1.15), sigma 0.10 m; the
    planner verified it from (2.43, 0.98), 0.84 m away, where the camera's tilt cuts the
    box off if it stands a little nearer (it did: 10 inliers, threshold 12)."""
    xy = np.array([1.61, 1.15])
    vps = np.array([[2.43, 0.98], [2.9, 1.0]])
    cov = _cov(0.10, 0.10)
    model = AppearanceModel.load()
    exact = _world(np.zeros(4)).p_recog_fn()(vps, xy, "A")
    averaged = _world(cov.ravel()).p_recog_fn()(vps, xy, "A")
    direct = np.mean([p_recog_by_bin(vps, xy + d, "A", 1.4, 0.9, model)
                      for d in position_offsets_m(cov.ravel())], axis=0)
    assert averaged.shape == exact.shape == (2, 8)
    assert np.allclose(averaged, direct, atol=1e-12)
    # close: the best bins are less sure (0.78 -> 0.69; the object may be nearer, where the
    # box is cut off), the worst more (it may be farther, where another face shows)
    assert exact[0].max() > 0.7 and averaged[0].max() < exact[0].max() - 0.05
    assert averaged[0].min() > exact[0].min()
    assert averaged[1].max() > 0.95  # 1.3 m away: still sure
