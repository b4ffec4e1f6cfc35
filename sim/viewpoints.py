"""Viewpoints relative to a box face: for tests, calibration and appearance-model sweeps.

A face of a box (index as in :mod:`sim.textures`: ``+x, -x, +y, -y, +z, -z``) has an outward
normal in the box frame; :func:`viewpoint_for_face` returns the robot pose (and camera tilt)
that puts the head camera's eye at a horizontal distance from the face centre, at a relative
yaw angle off the face normal, looking at the face centre.
"""

from __future__ import annotations

import math

import numpy as np

from sim.sensors import CAMERA_FORWARD_M, Pose2
from sim.world import ObjectPose

_SIDE_NORMALS = {0: (1.0, 0.0), 1: (-1.0, 0.0), 2: (0.0, 1.0), 3: (0.0, -1.0)}


def face_normal_xy(obj: ObjectPose, face_index: int) -> np.ndarray:
    """Outward unit normal (map frame, xy) of a side face (0..3) of a box."""
    if face_index not in _SIDE_NORMALS:
        raise ValueError(f"face_index must be a side face 0..3, got {face_index!r}")
    nx, ny = _SIDE_NORMALS[face_index]
    c, s = math.cos(obj.yaw_rad), math.sin(obj.yaw_rad)
    return np.array([c * nx - s * ny, s * nx + c * ny])


def face_centre_m(obj: ObjectPose, face_index: int) -> np.ndarray:
    """Centre (x, y, z) of a side face, map frame."""
    n = face_normal_xy(obj, face_index)
    half = obj.size_m[0] / 2.0 if face_index in (0, 1) else obj.size_m[1] / 2.0
    cx, cy, cz = obj.center_m
    return np.array([cx + n[0] * half, cy + n[1] * half, cz])


def viewpoint_for_face(
    obj: ObjectPose,
    face_index: int,
    distance_m: float,
    angle_rad: float = 0.0,
    camera_height_m: float = 1.4,
) -> tuple[Pose2, float]:
    """(robot pose, camera tilt) seeing a side face from distance_m at angle_rad off-normal.

    ``distance_m`` is the horizontal distance from the camera eye to the face centre; the
    camera looks straight at the face centre with pan 0.
    """
    if not (math.isfinite(distance_m) and distance_m > 0 and math.isfinite(angle_rad)):
        raise ValueError(f"bad distance/angle: {distance_m!r}, {angle_rad!r}")
    n = face_normal_xy(obj, face_index)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    d = np.array([c * n[0] - s * n[1], s * n[0] + c * n[1]])
    centre = face_centre_m(obj, face_index)
    eye = centre[:2] + d * distance_m
    yaw = math.atan2(-d[1], -d[0])
    robot_xy = eye - np.array([math.cos(yaw), math.sin(yaw)]) * CAMERA_FORWARD_M
    tilt = math.atan2(centre[2] - camera_height_m, distance_m)
    return (float(robot_xy[0]), float(robot_xy[1]), yaw), tilt
