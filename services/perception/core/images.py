"""Validation and conversion of incoming colour and depth images (bad input -> InputError)."""

from __future__ import annotations

import numpy as np

from .camera import Intrinsics

#: Colour encodings accepted (sensor_msgs/Image names) -> (channels, RGB channel order).
COLOUR_ENCODINGS: dict[str, tuple[int, tuple[int, int, int]]] = {
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
}


class InputError(ValueError):
    """An image, depth image, camera pose or query the core cannot use (never a crash)."""


def to_rgb(image: np.ndarray, encoding: str, intr: Intrinsics | None = None) -> np.ndarray:
    """A contiguous HxWx3 uint8 RGB view/copy of ``image``; InputError on anything else."""
    if encoding not in COLOUR_ENCODINGS:
        raise InputError(
            f"unknown image encoding {encoding!r}; use one of {sorted(COLOUR_ENCODINGS)}")
    if not isinstance(image, np.ndarray) or image.size == 0:
        raise InputError("empty image")
    n_ch, order = COLOUR_ENCODINGS[encoding]
    if image.ndim != 3 or image.shape[2] != n_ch or image.dtype != np.uint8:
        raise InputError(f"image shape {image.shape} dtype {image.dtype} does not match {encoding}")
    if intr is not None and image.shape[:2] != (intr.height_px, intr.width_px):
        raise InputError(
            f"image size {image.shape[1]}x{image.shape[0]} != camera info "
            f"{intr.width_px}x{intr.height_px}"
        )
    if order == (0, 1, 2) and n_ch == 3:
        return np.ascontiguousarray(image)
    return np.ascontiguousarray(image[:, :, list(order)])


def to_depth_m(depth: np.ndarray, shape_hw: tuple[int, int]) -> np.ndarray:
    """float32 depth (m, z along the optical axis) with non-finite or <= 0 values set to NaN.

    InputError when the depth image is empty or not registered to the colour image (size).
    A depth image that is all NaN is returned as is: blobs without depth are then skipped
    and counted by the detector.
    """
    if not isinstance(depth, np.ndarray) or depth.size == 0:
        raise InputError("empty depth image")
    d = np.asarray(depth)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2 or d.shape != tuple(shape_hw):
        raise InputError(f"depth shape {depth.shape} is not registered to image {shape_hw}")
    if not np.issubdtype(d.dtype, np.floating):
        raise InputError(f"depth must be float metres (32FC1), got {d.dtype}")
    d = d.astype(np.float32, copy=True)
    d[~np.isfinite(d) | (d <= 0.0)] = np.nan
    return d
