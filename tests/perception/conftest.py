"""Shared fixtures of the perception tests: reference textures, sizes, synthetic images."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from services.perception.core.camera import CameraPose, Intrinsics

CLASSES = ("A", "B", "C")
SIZES_M = {"A": (0.4, 0.4, 0.4), "B": (0.4, 0.4, 0.4), "C": (0.35, 0.35, 0.35)}
INTR = Intrinsics.from_hfov(640, 480, 60.0)


@pytest.fixture(scope="session")
def references() -> dict[str, list[np.ndarray]]:
    """The six reference face textures of each class (the robot's prior models)."""
    from sim.textures import face_textures

    return {c: face_textures(c) for c in CLASSES}


def synthetic_face_view(tex_rgb: np.ndarray, dist_m: float, yaw_deg: float, side_m: float,
                        rng: np.random.Generator, offset_x_m: float = 0.0,
                        background_m: float = 8.0) -> tuple[np.ndarray, np.ndarray, CameraPose,
                                                             np.ndarray]:
    """A textured square face (side ``side_m``) centred ``dist_m`` ahead of a level camera at
    the map origin (1.0 m high, looking along +x), turned by ``yaw_deg`` about the vertical.
    Returns RGB, depth (m, z along the optical axis), the camera pose and the face centre in
    the map frame. Grey background at ``background_m``; mild pixel noise."""
    pose = CameraPose.from_yaw_pitch([0.0, 0.0, 1.0], 0.0, 0.0)
    h = side_m / 2
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    # face corners in the camera frame (x right, y down, z forward): TL, TR, BR, BL
    centre_cam = np.array([offset_x_m, 0.0, dist_m])
    right = np.array([c, 0.0, s])
    down = np.array([0.0, 1.0, 0.0])
    corners = np.array([centre_cam - h * right - h * down, centre_cam + h * right - h * down,
                        centre_cam + h * right + h * down, centre_cam - h * right + h * down])
    uv = INTR.project(corners).astype(np.float32)
    th, tw = tex_rgb.shape[:2]
    hm = cv2.getPerspectiveTransform(np.float32([[0, 0], [tw, 0], [tw, th], [0, th]]), uv)
    img = np.full((INTR.height_px, INTR.width_px, 3), 150, np.uint8)
    warped = cv2.warpPerspective(tex_rgb, hm, (INTR.width_px, INTR.height_px),
                                 flags=cv2.INTER_NEAREST)
    mask = cv2.warpPerspective(np.ones((th, tw), np.uint8), hm, (INTR.width_px, INTR.height_px),
                               flags=cv2.INTER_NEAREST) > 0
    img[mask] = warped[mask]
    img = np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
    # depth of the face plane along each pixel ray
    vv, uu = np.mgrid[0:INTR.height_px, 0:INTR.width_px]
    rays = INTR.rays_cam(uu, vv)
    normal = np.cross(right, down)
    t = (centre_cam @ normal) / (rays @ normal)
    depth = np.where(mask, t, background_m).astype(np.float32)
    return img, depth, pose, pose.to_map(centre_cam)
