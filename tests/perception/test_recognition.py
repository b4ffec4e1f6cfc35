"""P_recog: shapes, brute force, belief weighting, monotonicity, bad viewpoints."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from services.perception.core.boxgeom import bin_yaws_rad
from services.perception.core.recognition import p_recog, p_recog_at_yaw, p_recog_by_bin

from .test_appearance import toy_model

CAM_META = {"camera": {"width_px": 640, "height_px": 480, "hfov_deg": 60.0, "tilt_deg": -15.0,
                       "forward_m": 0.12}}


@pytest.fixture(scope="module")
def model():
    m = toy_model()
    return type(m)(m.classes, m.noise_pmf, m.threshold, m.eps, CAM_META)


def _ring(r, n=24):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[r * np.cos(a), r * np.sin(a)] + [3.0, 1.0]


def test_shapes_and_range(model):
    vp = np.concatenate([_ring(1.0, 8), _ring(2.0, 8), _ring(3.0, 8)])
    pb = p_recog_by_bin(vp, [3.0, 1.0], "A", 1.4, 0.9, model)
    assert pb.shape == (24, 8) and np.all((pb >= 0) & (pb <= 1))
    b = np.random.default_rng(0).dirichlet(np.ones(8))
    np.testing.assert_allclose(p_recog(vp, [3.0, 1.0], b, "A", 1.4, 0.9, model), pb @ b)


def test_brute_force_single_viewpoint(model):
    """One viewpoint, one yaw: 1 - prod_s P(K_s < T) computed face by face with the model."""
    from services.perception.core.boxgeom import (
        face_view_geometry,
        face_visible_fraction,
        look_at_rotations,
    )

    vp = np.array([[5.0, 1.5]])
    obj = np.array([3.0, 1.0])
    yaw = 0.3
    d_hat = (obj - vp[0]) / np.linalg.norm(obj - vp[0])
    eye = np.array([[*(vp[0] + 0.12 * d_hat), 1.4]])
    centre = np.array([*obj, 0.9])
    dist, ang = face_view_geometry(eye, centre, np.array(yaw), model.size_m("A"))
    cam = model.camera
    vis = face_visible_fraction(eye, look_at_rotations(eye, centre, cam.tilt_rad), cam.fx_px,
                                cam.fx_px, cam.cx_px, cam.cy_px, 640, 480, centre,
                                np.array(yaw), model.size_m("A"))
    fails = [float(model.cdf(11, "A", dist[0], ang[0], vis[0])[s]) for s in range(6)]
    expected = 1.0 - np.prod(fails)
    got = p_recog_at_yaw(vp, obj, np.array([yaw]), "A", 1.4, 0.9, model)
    assert got.shape == (1, 1)
    assert got[0, 0] == pytest.approx(expected, rel=1e-9)


def test_decreases_with_distance_face_on(model):
    obj = np.array([0.0, 0.0])
    vps = np.c_[np.array([1.2, 2.0, 3.0, 4.0, 5.0, 7.0]), np.zeros(6)]
    p = p_recog_at_yaw(vps, obj, np.array([0.0]), "A", 1.4, 0.9, model)[:, 0]
    assert np.all(np.diff(p) < 0) and p[0] > 0.95 and p[-1] < 0.3


def test_bin_average_and_in_between_yaw(model):
    """A bin's value is the mean over yaws inside it; a yaw at a bin border sits between."""
    vp = _ring(2.0, 12)
    obj = [3.0, 1.0]
    pb = p_recog_by_bin(vp, obj, "A", 1.4, 0.9, model, n_sub=5)
    pa = p_recog_at_yaw(vp, obj, bin_yaws_rad(5), "A", 1.4, 0.9, model)
    np.testing.assert_allclose(pb, pa.mean(axis=-1))


def test_viewpoint_inside_object_is_zero_and_logged(model, caplog):
    vp = np.array([[3.05, 1.0], [np.nan, 1.0], [5.0, 1.0]])
    with caplog.at_level(logging.WARNING):
        p = p_recog_by_bin(vp, [3.0, 1.0], "A", 1.4, 0.9, model)
    assert np.all(p[0] == 0.0) and np.all(p[1] == 0.0) and np.all(p[2] > 0.5)
    assert "inside object" in caplog.text


def test_bad_belief_raises(model):
    vp = _ring(2.0, 4)
    for bad in (np.zeros(8), np.full(8, np.nan), np.ones(7), -np.ones(8)):
        with pytest.raises(ValueError):
            p_recog(vp, [3.0, 1.0], bad, "A", 1.4, 0.9, model)
