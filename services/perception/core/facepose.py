"""Object yaw from one matched side face (the pose-estimation cue of paper Fig. 4).

The verified homography maps the reference texture's corners into the image; with the
face's metric size and the intrinsics, ``cv2.solvePnP`` (IPPE, planar) gives the face's
pose in the camera frame, hence its outward normal in the map frame and the object's yaw
(normal azimuth minus the face's azimuth in the object frame). Only side faces (0..3).
"""

from __future__ import annotations

import cv2
import numpy as np

from .boxgeom import SIDE_FACE_AZIMUTH_RAD, face_dims_m
from .camera import CameraPose, Intrinsics


def yaw_from_face_quad(quad_px: np.ndarray, face: int, size_m: np.ndarray, intr: Intrinsics,
                       pose: CameraPose) -> float | None:
    """Object yaw (rad, map frame) from a side face's image corners (TL, TR, BR, BL of its
    texture); None for the top/bottom faces, a degenerate quad or a failed solve."""
    q = np.asarray(quad_px, dtype=np.float64).reshape(4, 2)
    if face > 3 or not np.all(np.isfinite(q)):
        return None
    w, h = face_dims_m(size_m, face)
    obj = np.array([[-w / 2, -h / 2, 0.0], [w / 2, -h / 2, 0.0], [w / 2, h / 2, 0.0],
                    [-w / 2, h / 2, 0.0]])
    k = np.array([[intr.fx_px, 0, intr.cx_px], [0, intr.fy_px, intr.cy_px], [0, 0, 1.0]])
    try:
        ok, rvec, _ = cv2.solvePnP(obj, q, k, None, flags=cv2.SOLVEPNP_IPPE)
    except cv2.error:
        return None
    if not ok:
        return None
    r_cam_face, _ = cv2.Rodrigues(rvec)
    n_map = pose.R_map_cam @ (r_cam_face @ np.array([0.0, 0.0, -1.0]))  # outward normal
    if np.hypot(n_map[0], n_map[1]) < 0.5:  # the normal must be roughly horizontal
        return None
    yaw = np.arctan2(n_map[1], n_map[0]) - SIDE_FACE_AZIMUTH_RAD[face]
    return float(np.angle(np.exp(1j * yaw)))
