"""Pinhole camera geometry: intrinsics, camera pose in the map frame, pixel rays.

Camera frame convention: OpenCV optical frame (x right, y down, z forward). A camera pose is
the rigid transform map <- camera (rotation ``R_map_cam`` and camera centre ``t_map_m``), so a
point ``p_cam`` in the camera frame is ``R_map_cam @ p_cam + t_map_m`` in the map frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an undistorted image (pixels)."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    width_px: int
    height_px: int

    @staticmethod
    def from_hfov(width_px: int, height_px: int, hfov_deg: float) -> Intrinsics:
        """Square pixels, principal point at the image centre, horizontal FOV in degrees."""
        f = 0.5 * width_px / math.tan(math.radians(hfov_deg) / 2.0)
        return Intrinsics(f, f, (width_px - 1) / 2.0, (height_px - 1) / 2.0, width_px, height_px)

    @staticmethod
    def from_k(k: np.ndarray | list[float], width_px: int, height_px: int) -> Intrinsics:
        """From a row-major 3x3 camera matrix K (CameraInfo.k)."""
        km = np.asarray(k, dtype=float).reshape(3, 3)
        return Intrinsics(km[0, 0], km[1, 1], km[0, 2], km[1, 2], int(width_px), int(height_px))

    def validate(self) -> None:
        """Raise ValueError when the intrinsics are not usable."""
        vals = (self.fx_px, self.fy_px, self.cx_px, self.cy_px)
        if not all(math.isfinite(v) for v in vals) or self.fx_px <= 0 or self.fy_px <= 0:
            raise ValueError(f"bad intrinsics {self}")
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError(f"bad image size in intrinsics {self}")

    def rays_cam(self, u_px: np.ndarray, v_px: np.ndarray) -> np.ndarray:
        """Unnormalised rays (x/z, y/z, 1) through pixels, shape (..., 3), camera frame."""
        u = np.asarray(u_px, dtype=float)
        v = np.asarray(v_px, dtype=float)
        return np.stack(
            [(u - self.cx_px) / self.fx_px, (v - self.cy_px) / self.fy_px, np.ones_like(u)],
            axis=-1,
        )

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """Pixel coordinates (..., 2) of camera-frame points (..., 3) (z must be > 0)."""
        p = np.asarray(p_cam, dtype=float)
        z = p[..., 2]
        return np.stack(
            [self.fx_px * p[..., 0] / z + self.cx_px, self.fy_px * p[..., 1] / z + self.cy_px],
            axis=-1,
        )


@dataclass(frozen=True)
class CameraPose:
    """Transform map <- camera (OpenCV optical frame)."""

    R_map_cam: np.ndarray  # (3, 3)
    t_map_m: np.ndarray  # (3,) camera centre in the map frame

    @staticmethod
    def from_yaw_pitch(position_m: np.ndarray | list[float], yaw_rad: float,
                       pitch_down_rad: float = 0.0) -> CameraPose:
        """Camera at ``position_m`` whose optical axis has map azimuth ``yaw_rad`` and is tilted
        down by ``pitch_down_rad`` (no roll): the usual head camera with pan and tilt."""
        cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
        cp, sp = math.cos(pitch_down_rad), math.sin(pitch_down_rad)
        z_axis = np.array([cy * cp, sy * cp, -sp])  # forward
        x_axis = np.array([sy, -cy, 0.0])  # right
        y_axis = np.cross(z_axis, x_axis)  # down
        r = np.stack([x_axis, y_axis, z_axis], axis=1)
        return CameraPose(r, np.asarray(position_m, dtype=float).reshape(3))

    @staticmethod
    def from_matrix(t_map_cam: np.ndarray) -> CameraPose:
        """From a 4x4 homogeneous transform map <- camera (optical frame)."""
        m = np.asarray(t_map_cam, dtype=float).reshape(4, 4)
        return CameraPose(m[:3, :3].copy(), m[:3, 3].copy())

    def validate(self) -> None:
        """Raise ValueError when the pose is not a finite rigid transform."""
        r = np.asarray(self.R_map_cam, dtype=float)
        t = np.asarray(self.t_map_m, dtype=float)
        if r.shape != (3, 3) or t.shape != (3,):
            raise ValueError("camera pose must be a 3x3 rotation and a 3-vector")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise ValueError("camera pose is not finite")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-4):
            raise ValueError("camera rotation is not orthonormal")

    def to_map(self, p_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) to the map frame."""
        return np.asarray(p_cam, dtype=float) @ self.R_map_cam.T + self.t_map_m

    def to_cam(self, p_map: np.ndarray) -> np.ndarray:
        """Map-frame points (..., 3) to the camera frame."""
        return (np.asarray(p_map, dtype=float) - self.t_map_m) @ self.R_map_cam
