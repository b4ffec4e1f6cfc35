"""The room shape given as prior knowledge, rasterised onto a grid."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .grid_map import GridGeometry, MapFormatError, finite_rows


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
    return _crossings_inside(poly, xs.ravel(), ys.ravel()).reshape(geometry.shape)


def points_in_polygon(points_m: np.ndarray,
                      polygon_m: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """Bool ``(N,)``: which points lie inside the polygon (non-finite points: False)."""
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    finite = finite_rows(pts)
    out = np.zeros(pts.shape[0], dtype=bool)
    if finite.any():
        out[finite] = _crossings_inside(as_polygon(polygon_m), pts[finite, 0], pts[finite, 1])
    return out


def _crossings_inside(poly: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> np.ndarray:
    """Even-odd crossing test of points ``(tx, ty)`` against the closed polygon ``poly``:
    the rule (and the float expression) of matplotlib's ``Path.contains_points`` at radius 0
    (``point_in_path_impl`` in its ``_path.h``), so a point on an edge falls the same way.
    NumPy instead of matplotlib: importing matplotlib for this cost every service 0.15 s of
    start-up. All edges at once, in blocks of points (a few MB of temporaries at most)."""
    x1, y1 = poly[:, :1], poly[:, 1:]
    x0, y0 = np.roll(x1, 1, axis=0), np.roll(y1, 1, axis=0)  # edge k: vertex k-1 -> k
    inside = np.zeros(tx.shape, dtype=bool)
    block = max(1, _BLOCK_ELEMENTS // poly.shape[0])
    for lo in range(0, tx.size, block):
        px, py = tx[lo:lo + block][None, :], ty[lo:lo + block][None, :]
        yflag1 = y1 >= py
        crosses = ((y0 >= py) != yflag1) & ((((y1 - py) * (x0 - x1)) >= ((x1 - px) * (y0 - y1)))
                                            == yflag1)
        inside[lo:lo + block] = np.logical_xor.reduce(crosses, axis=0)
    return inside


_BLOCK_ELEMENTS = 1 << 18  # edges x points per block of :func:`_crossings_inside`
