"""The room shape given as prior knowledge, rasterised onto a grid."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.path import Path

from .grid_map import GridGeometry, MapFormatError


def as_polygon(polygon_m: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """Validate a polygon given as ``(P, 2)`` vertices (P >= 3, finite); returns float64 array."""
    poly = np.asarray(polygon_m, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
        raise MapFormatError(f"polygon must be (P>=3, 2), got shape {poly.shape}")
    if not np.all(np.isfinite(poly)):
        raise MapFormatError("polygon has non-finite vertices")
    return poly


def polygon_mask(geometry: GridGeometry,
                 polygon_m: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """Bool ``(height, width)``: cells whose centre lies inside the polygon."""
    poly = as_polygon(polygon_m)
    xs, ys = geometry.centre_grids()
    inside = Path(poly).contains_points(np.column_stack([xs.ravel(), ys.ravel()]))
    return inside.reshape(geometry.shape)


def points_in_polygon(points_m: np.ndarray,
                      polygon_m: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """Bool ``(N,)``: which points lie inside the polygon (non-finite points: False)."""
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    finite = np.all(np.isfinite(pts), axis=1)
    out = np.zeros(pts.shape[0], dtype=bool)
    if finite.any():
        out[finite] = Path(as_polygon(polygon_m)).contains_points(pts[finite])
    return out
