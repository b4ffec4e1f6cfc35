"""Camera and box geometry against brute force and the simulator's conventions."""

from __future__ import annotations

import math

import numpy as np

from services.perception.core.boxgeom import (
    bin_of_yaw,
    bin_yaws_rad,
    face_view_geometry,
    face_visible_fraction,
    look_at_rotations,
)
from services.perception.core.camera import CameraPose

from .conftest import INTR


def test_rays_and_projection_round_trip():
    rng = np.random.default_rng(1)
    p = np.c_[rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(0.5, 6, 50)]
    uv = INTR.project(p)
    rays = INTR.rays_cam(uv[:, 0], uv[:, 1])
    np.testing.assert_allclose(rays * p[:, 2:3], p, atol=1e-9)


def test_camera_pose_matches_sim_head_camera():
    """Our CameraPose.from_yaw_pitch == sim.sensors.HeadCamera.pose (optical frame)."""
    import pybullet as pb

    from sim.scenario import CameraSpec
    from sim.sensors import CAMERA_FORWARD_M, HeadCamera

    cid = pb.connect(pb.DIRECT)
    try:
        cam = HeadCamera(CameraSpec(), cid)
        sim_pose = cam.pose((1.0, 2.0, 0.3), pan_rad=0.4, tilt_rad=-0.25)
    finally:
        pb.disconnect(physicsClientId=cid)
    heading = 0.7
    eye = [1.0 + CAMERA_FORWARD_M * math.cos(heading), 2.0 + CAMERA_FORWARD_M * math.sin(heading),
           1.4]
    ours = CameraPose.from_yaw_pitch(eye, heading, 0.25)
    np.testing.assert_allclose(ours.R_map_cam, sim_pose.rotation, atol=1e-12)
    np.testing.assert_allclose(ours.t_map_m, sim_pose.eye_m, atol=1e-12)
    rot = look_at_rotations(np.array([eye]), np.array([eye[0] + math.cos(heading),
                                                       eye[1] + math.sin(heading), 0.0]), -0.25)
    np.testing.assert_allclose(rot[0], sim_pose.rotation, atol=1e-12)


def test_face_angle_is_acos_cos_yaw_cos_elevation():
    """For side faces the relative angle equals acos(cos(yaw_rel) cos(elevation))."""
    rng = np.random.default_rng(2)
    size = np.array([0.4, 0.3, 0.5])
    centre = np.array([1.0, -2.0, 0.9])
    for _ in range(20):
        cam = np.array([[rng.uniform(-3, 3), rng.uniform(-5, 1), rng.uniform(0.5, 2.0)]])
        yaw = rng.uniform(-np.pi, np.pi)
        dist, ang = face_view_geometry(cam, centre, np.array(yaw), size)
        n_plus_x = np.array([np.cos(yaw), np.sin(yaw)])
        fc = centre + np.array([*n_plus_x * size[0] / 2, 0.0])
        v = cam[0] - fc
        yaw_rel = np.arctan2(n_plus_x[0] * v[1] - n_plus_x[1] * v[0], n_plus_x @ v[:2])
        elev = np.arctan2(v[2], np.linalg.norm(v[:2]))
        assert math.isclose(dist[0, 0], np.linalg.norm(v), rel_tol=1e-12)
        assert math.isclose(ang[0, 0], math.acos(math.cos(yaw_rel) * math.cos(elev)),
                            abs_tol=1e-9)


def test_bins_centred_on_multiples_of_45_deg():
    assert list(bin_of_yaw(np.radians([0, 22, 23, 44, 46, 180, -45, 337.6]))) == [0, 0, 1, 1, 1,
                                                                                  4, 7, 0]
    y = bin_yaws_rad(5)
    assert y.shape == (8, 5)
    assert np.all(bin_of_yaw(y) == np.arange(8)[:, None])


def test_visible_fraction_full_far_and_cut_near():
    centre = np.array([0.0, 0.0, 0.9])
    size = np.array([0.4, 0.4, 0.4])
    eyes = np.array([[3.0, 0.0, 1.4], [0.45, 0.0, 1.4]])
    rot = look_at_rotations(eyes, centre, math.radians(-15))
    vis = face_visible_fraction(eyes, rot, INTR.fx_px, INTR.fy_px, INTR.cx_px, INTR.cy_px,
                                INTR.width_px, INTR.height_px, centre, np.array(0.0), size)
    assert vis[0, 0] == 1.0  # +x face fully in view from 3 m
    assert vis[1, 0] < 0.3  # from 0.25 m the fixed-tilt camera sees little of it


def test_visible_fraction_shortcut_matches_sampling():
    """The bounding-sphere shortcut (whole object in view -> 1) agrees with sampling."""
    from services.perception.core.boxgeom import _sampled_fraction

    rng = np.random.default_rng(3)
    centre = np.array([2.0, 1.0, 0.9])
    size = np.array([0.4, 0.4, 0.4])
    a = rng.uniform(0, 2 * np.pi, 40)
    r = rng.uniform(0.4, 6.0, 40)
    eyes = np.c_[centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), np.full(40, 1.4)]
    rot = look_at_rotations(eyes, centre, math.radians(-15))
    yaw = rng.uniform(-np.pi, np.pi, (3, 2))
    fast = face_visible_fraction(eyes, rot, INTR.fx_px, INTR.fy_px, INTR.cx_px, INTR.cy_px,
                                 INTR.width_px, INTR.height_px, centre, yaw, size)
    planes = np.array([[INTR.fx_px, 0, INTR.cx_px + 0.5],
                       [-INTR.fx_px, 0, INTR.width_px - 0.5 - INTR.cx_px],
                       [0, INTR.fy_px, INTR.cy_px + 0.5],
                       [0, -INTR.fy_px, INTR.height_px - 0.5 - INTR.cy_px], [0, 0, 1.0]]).T
    slow = _sampled_fraction(eyes, np.matmul(rot, planes), centre, yaw, size, 4)
    np.testing.assert_allclose(fast, slow)
    assert np.any(fast < 1) and np.any(fast == 1)


def test_face_geometry_and_face_products_are_numpys_reductions_to_the_bit():
    """The written-out sums and products equal np.linalg.norm / np.sum / np.prod over the
    short axes they replace (left to right, as numpy reduces an axis of fewer than 8)."""
    from services.perception.core.boxgeom import face_normals_and_centres
    from services.perception.core.recognition import _product_last_axis

    rng = np.random.default_rng(12)
    cam = rng.uniform(-4.0, 4.0, (30, 3))
    centre, size, yaw = np.array([0.5, -0.2, 0.9]), np.array([0.3, 0.5, 0.4]), bin_yaws_rad(5)
    dist, ang = face_view_geometry(cam, centre, yaw, size)
    normals, centres = face_normals_and_centres(centre, yaw, size)
    v = cam.reshape(30, 1, 1, 1, 3) - centres[None]
    want_d = np.linalg.norm(v, axis=-1)
    want_cos = np.sum(v * normals[None], axis=-1) / np.maximum(want_d, 1e-9)
    np.testing.assert_array_equal(dist, want_d)
    np.testing.assert_array_equal(ang, np.arccos(np.clip(want_cos, -1.0, 1.0)))
    p = rng.uniform(size=(30, 8, 5, 6))
    np.testing.assert_array_equal(_product_last_axis(p), np.prod(p, axis=-1))
