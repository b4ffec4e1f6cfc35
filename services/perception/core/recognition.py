"""Predicted recognition probability P_recog(X, X_obj) (paper Sec. III-B, used by eq. (1)).

For a viewpoint X (the robot's position; camera at height ``camera_height_m``, turned
towards the object, the eye ``forward_m`` ahead of the neck, with the calibrated camera's
fixed tilt and field of view) and an object of class c at X_obj (centre height
``object_height_m``) with yaw psi, every surface s has a distance d_s, a relative angle a_s
and a visible fraction v_s; recognition succeeds when some surface reaches the threshold T:

    P(success | X, psi) = 1 - prod_s P(K_s <= T - 1 | d_s, a_s, v_s)      (appearance model)

Per orientation bin the probability is averaged over ``n_sub`` yaws spread inside the 45 deg
bin (an object between two bin centres is handled by the average), and P_recog is the
belief-weighted sum over the 8 bins. Everything is vectorised over viewpoints.
"""

from __future__ import annotations

import logging

import numpy as np

from .appearance import AppearanceModel
from .boxgeom import (
    N_BINS,
    bin_yaws_rad,
    face_view_geometry,
    face_visible_fraction,
    look_at_rotations,
)

log = logging.getLogger(__name__)

DEFAULT_N_SUB = 5


def _eyes(viewpoints_xy: np.ndarray, object_xy: np.ndarray, camera_height_m: float,
          forward_m: float) -> np.ndarray:
    """Camera eyes (K, 3): the head turned towards the object puts the eye forward_m ahead."""
    v = np.nan_to_num(np.asarray(viewpoints_xy, dtype=float).reshape(-1, 2))
    d = np.asarray(object_xy, dtype=float).reshape(1, 2) - v
    u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    xy = v + forward_m * u
    return np.concatenate([xy, np.full((len(v), 1), float(camera_height_m))], axis=1)


def _inside_mask(viewpoints_xy: np.ndarray, object_xy: np.ndarray, size_m: np.ndarray
                 ) -> np.ndarray:
    """Viewpoints (or non-finite ones) horizontally closer to the object centre than half its
    smallest horizontal size: the camera would be inside the box."""
    v = np.asarray(viewpoints_xy, dtype=float).reshape(-1, 2)
    d = np.linalg.norm(v - np.asarray(object_xy, dtype=float).reshape(1, 2), axis=1)
    return ~np.isfinite(d) | (d < 0.5 * float(np.min(size_m[:2])))


def p_recog_at_yaw(
    viewpoints_xy: np.ndarray,
    object_xy: np.ndarray,
    yaw_rad: np.ndarray,
    object_class: str,
    camera_height_m: float,
    object_height_m: float,
    model: AppearanceModel,
    threshold: int | None = None,
) -> np.ndarray:
    """P(success) for each viewpoint (K,) and object yaw (any shape Y): shape (K, *Y).
    Viewpoints inside the object (or non-finite) get 0 and a logged warning; a class the
    model does not know raises ValueError."""
    if object_class not in model.classes:
        raise ValueError(f"appearance model has no class {object_class!r}")
    size = model.size_m(object_class)
    t = model.threshold if threshold is None else int(threshold)
    cam = model.camera
    centre = np.array([*np.asarray(object_xy, float).reshape(2), float(object_height_m)])
    eyes = _eyes(viewpoints_xy, object_xy, camera_height_m, cam.forward_m if cam else 0.0)
    yaw = np.asarray(yaw_rad, float)
    dist, ang = face_view_geometry(eyes, centre, yaw, size)
    vis: np.ndarray | float = 1.0
    if cam is not None:
        rot = look_at_rotations(eyes, centre, cam.tilt_rad)
        vis = face_visible_fraction(eyes, rot, cam.fx_px, cam.fx_px, cam.cx_px, cam.cy_px,
                                    cam.width_px, cam.height_px, centre, yaw, size)
    p_fail = model.cdf(t - 1, object_class, dist, ang, vis)
    p = 1.0 - _product_last_axis(p_fail)
    bad = _inside_mask(viewpoints_xy, object_xy, size)
    if np.any(bad):
        log.warning("P_recog: %d viewpoint(s) inside object or non-finite -> 0", int(bad.sum()))
        p[bad] = 0.0
    return p


def _product_last_axis(a: np.ndarray) -> np.ndarray:
    """``np.prod(a, axis=-1)`` for a short last axis (the 6 faces), its factors multiplied
    left to right as numpy's reduction does (the same floats, tested), as element-wise
    products: a reduction walks a short last axis element by element."""
    out = a[..., 0].copy()
    for j in range(1, a.shape[-1]):
        out *= a[..., j]
    return out


def p_recog_by_bin(
    viewpoints_xy: np.ndarray,
    object_xy: np.ndarray,
    object_class: str,
    camera_height_m: float,
    object_height_m: float,
    model: AppearanceModel,
    threshold: int | None = None,
    n_sub: int = DEFAULT_N_SUB,
) -> np.ndarray:
    """(K, 8): probability that inliers >= threshold from each viewpoint, per yaw bin
    (bin k centred on k * 45 deg, averaged over n_sub yaws inside the bin)."""
    p = p_recog_at_yaw(viewpoints_xy, object_xy, bin_yaws_rad(n_sub), object_class,
                       camera_height_m, object_height_m, model, threshold)
    return p.mean(axis=-1)


def p_recog(
    viewpoints_xy: np.ndarray,
    object_xy: np.ndarray,
    belief8: np.ndarray,
    object_class: str,
    camera_height_m: float,
    object_height_m: float,
    model: AppearanceModel,
    threshold: int | None = None,
    n_sub: int = DEFAULT_N_SUB,
) -> np.ndarray:
    """(K,): belief-weighted P_recog. ``belief8`` is renormalised; a belief that is not 8
    finite non-negative numbers with a positive sum raises ValueError."""
    b = np.asarray(belief8, dtype=float).reshape(-1)
    if b.shape != (N_BINS,) or not np.all(np.isfinite(b)) or np.any(b < 0) or b.sum() <= 0:
        raise ValueError(f"belief must be 8 non-negative finite numbers, got {belief8!r}")
    pb = p_recog_by_bin(viewpoints_xy, object_xy, object_class, camera_height_m,
                        object_height_m, model, threshold, n_sub)
    return pb @ (b / b.sum())
