"""Orientation belief: discrete Bayes from per-surface scores (scores drawn from a model)."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core.boxgeom import bin_of_yaw, look_at_rotations
from services.perception.core.camera import CameraPose, Intrinsics
from services.perception.core.orientation import (
    OrientationConfig,
    bayes_update,
    bin_log_likelihood,
    noise_log_likelihood,
    surface_geometry,
    update_belief,
    update_p_target,
    yaw_sigma_rad,
)

from .test_appearance import toy_model
from .test_recognition import CAM_META

INTR = Intrinsics.from_hfov(640, 480, 60.0)


def _model():
    m = toy_model()
    return type(m)(m.classes, m.noise_pmf, m.threshold, m.eps, CAM_META)


def _pose_towards(eye_xy, centre):
    eye = np.array([*eye_xy, 1.4])
    return CameraPose(look_at_rotations(eye[None], centre, np.radians(-15))[0], eye)


def _views(rng, centre, n, r_lo=1.0, r_hi=2.0):
    az = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.uniform(0.3, 0.9, n))
    r = rng.uniform(r_lo, r_hi, n)
    return [_pose_towards(centre[:2] + ri * np.array([np.cos(a), np.sin(a)]), centre)
            for a, ri in zip(az, r, strict=True)]


def test_update_is_filterpy_discrete_bayes_with_floor():
    fp_update = pytest.importorskip("filterpy.discrete_bayes").update
    prior = np.random.default_rng(0).dirichlet(np.ones(8))
    ll = np.log(np.random.default_rng(1).uniform(0.01, 1, 8))
    post = update_belief(prior, ll)
    ref = fp_update(np.exp(ll - ll.max()), prior)
    for seed in range(20):  # bayes_update is filterpy's, bit for bit
        rng = np.random.default_rng(seed)
        lik, pri = rng.uniform(0, 1, 8), rng.dirichlet(np.ones(8))
        assert bayes_update(lik, pri.copy()).tobytes() == fp_update(lik, pri.copy()).tobytes()
    np.testing.assert_allclose(post, np.maximum(ref, 1e-4) / np.maximum(ref, 1e-4).sum())
    extreme = update_belief(prior, np.r_[0.0, np.full(7, -1e4)])
    assert extreme.min() > 0 and abs(extreme.sum() - 1) < 1e-12


def _trials(n_trials, with_pose, seed=10):
    """Belief mass on the true bin after three views at 1-2 m, scores (and the face-pose
    yaw, drawn with the configured sigma) sampled from the model itself."""
    m = _model()
    cfg = OrientationConfig()
    rng = np.random.default_rng(seed)
    centre = np.array([3.0, 1.0, 0.9])
    masses, ranks = [], []
    for _ in range(n_trials):
        yaw = rng.uniform(-np.pi, np.pi)
        belief = np.full(8, 1 / 8)
        for pose in _views(rng, centre, 3):
            d, a, v = surface_geometry(pose, INTR, centre, np.array(yaw), m.size_m("A"))
            scores = m.sample(rng, "A", d, a, v)
            side = int(np.argmax(scores[:4]))
            y_meas = None
            if with_pose and scores[side] >= cfg.pose_min_inliers:
                y_meas = yaw + rng.normal(0, yaw_sigma_rad(int(scores[side]), cfg))
            ll = bin_log_likelihood(scores, "A", pose, INTR, centre, m, cfg, y_meas,
                                    int(scores[side]))
            belief = update_belief(belief, ll, cfg)
        b = int(bin_of_yaw(yaw))
        masses.append(belief[b])
        ranks.append(int(np.sum(belief > belief[b])))
    return np.array(masses), np.array(ranks)


def test_belief_converges_on_the_true_bin_with_model_scores_and_pose():
    """Three views at 1-2 m of a box with a random yaw: >= 0.8 on the true bin, >= 90%."""
    masses, _ = _trials(60, with_pose=True)
    assert np.mean(masses >= 0.8) >= 0.9, masses


def test_scores_alone_narrow_the_yaw_to_two_neighbouring_bins():
    """Inlier counts alone tell which faces are seen: the true bin is the best or second."""
    masses, ranks = _trials(40, with_pose=False)
    assert np.mean(ranks <= 1) >= 0.95 and np.mean(masses) > 0.6, (ranks, masses)


def test_p_target_rises_for_the_object_and_falls_for_a_distractor():
    m = _model()
    rng = np.random.default_rng(11)
    centre = np.array([0.0, 0.0, 0.9])
    yaw = 0.4
    pt_obj, pt_dis = 0.5, 0.5
    belief = np.full(8, 1 / 8)
    for pose in _views(rng, centre, 3, 1.2, 2.5):
        d, a, v = surface_geometry(pose, INTR, centre, np.array(yaw), m.size_m("A"))
        s_obj = m.sample(rng, "A", d, a, v)
        s_dis = rng.choice(len(m.noise_pmf), 6, p=m.noise_pmf)
        ll_o = bin_log_likelihood(s_obj, "A", pose, INTR, centre, m)
        ll_d = bin_log_likelihood(s_dis, "A", pose, INTR, centre, m)
        pt_obj = update_p_target(pt_obj, belief, ll_o, noise_log_likelihood(s_obj, m))
        pt_dis = update_p_target(pt_dis, belief, ll_d, noise_log_likelihood(s_dis, m))
    assert pt_obj > 0.99 and pt_dis < 0.02
