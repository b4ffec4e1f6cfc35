"""Vectorised grid traversal: every cell a straight segment passes through (exact DDA).

Instead of stepping cell by cell per ray, all crossings of all segments with the vertical and
horizontal grid lines are enumerated at once with numpy (ragged arrays via ``np.repeat``). The
cell entered at each crossing, plus the start cell, is exactly the set of cells the segment
passes through (a segment through a cell corner touches only the cells on its two sides, as in
Amanatides-Woo). All arithmetic is deterministic float64 + floor, so the same input always gives
the same cells.
"""

from __future__ import annotations

import math

import numpy as np

from .grid_map import GridGeometry


def clip_to_grid(geometry: GridGeometry, x0_m: float, y0_m: float, x1_m: np.ndarray,
                 y1_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clip segments from an on-grid start point to the grid's extent.

    Returns the clipped end points and a mask of the segments that were shortened (their
    original end lay off the grid). The start ``(x0, y0)`` must lie on the grid.
    """
    dx = x1_m - x0_m
    dy = y1_m - y0_m
    xmax = geometry.origin_x_m + geometry.width * geometry.resolution_m
    ymax = geometry.origin_y_m + geometry.height * geometry.resolution_m
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > 0, (xmax - x0_m) / dx,
                      np.where(dx < 0, (geometry.origin_x_m - x0_m) / dx, np.inf))
        ty = np.where(dy > 0, (ymax - y0_m) / dy,
                      np.where(dy < 0, (geometry.origin_y_m - y0_m) / dy, np.inf))
    t = np.minimum(np.minimum(tx, ty), 1.0)
    clipped = t < 1.0
    return x0_m + t * dx, y0_m + t * dy, clipped


def _axis_crossings(f0: int, g0: float, other0: float, f1: np.ndarray, d_axis: np.ndarray,
                    d_other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells entered where segments from a common start cross the grid lines of one axis.

    ``f0``/``g0``: start cell index and grid coordinate along this axis; ``other0``: the start's
    grid coordinate on the other axis; ``f1``: end cell indices; ``d_*``: segment extents in grid
    units. Returns (index along this axis, index along the other axis) of every entered cell.
    """
    counts = np.abs(f1 - f0).astype(np.int32)
    total = int(counts.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int32)
        return empty, empty
    pos = d_axis > 0
    step_sign = np.where(pos, np.int32(1), np.int32(-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(counts > 0, d_other / d_axis, 0.0)
    # The j-th crossed line is k_j = f0 + pos + sign * j; the other coordinate there is
    # other0 + (k_j - g0) * slope = base + j * (sign * slope).
    base = other0 + (f0 + pos - g0) * slope
    rate = step_sign * slope
    starts = np.cumsum(counts, dtype=np.int32) - counts
    # in place and in int32 (a grid is far smaller than 2**31 cells): the same numbers with
    # half the memory traffic; this is most of a scan's integration
    j = np.arange(total, dtype=np.int32)
    j -= np.repeat(starts, counts)
    other = np.repeat(rate, counts)
    other *= j
    other += np.repeat(base, counts)
    np.floor(other, out=other)
    along = np.repeat(step_sign, counts)
    j += np.int32(1)
    along *= j
    along += np.int32(f0)
    return along, other.astype(np.int32)


def _crossing_fractions(f0: int, g0: float, f1: np.ndarray,
                        d_axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and fraction of its length (0..1) at each grid-line crossing of one axis,
    in the order :func:`_axis_crossings` lists the cells entered there."""
    counts = np.abs(f1 - f0).astype(np.int32)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    ray = np.repeat(np.arange(counts.size), counts)
    starts = np.cumsum(counts) - counts
    j = np.arange(total, dtype=np.int64) - np.repeat(starts, counts)
    pos = d_axis[ray] > 0
    line = f0 + pos + np.where(pos, 1, -1) * j  # the j-th grid line crossed
    with np.errstate(divide="ignore", invalid="ignore"):
        return ray, (line - g0) / d_axis[ray]


def _grid_coords(geometry: GridGeometry, x0_m: float, y0_m: float, x1_m: np.ndarray,
                 y1_m: np.ndarray) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Start and end points in grid units (cell (i, j) spans [i, i+1) x [j, j+1))."""
    res = geometry.resolution_m
    gx0 = (float(x0_m) - geometry.origin_x_m) / res
    gy0 = (float(y0_m) - geometry.origin_y_m) / res
    gx1 = (np.asarray(x1_m, dtype=np.float64).ravel() - geometry.origin_x_m) / res
    gy1 = (np.asarray(y1_m, dtype=np.float64).ravel() - geometry.origin_y_m) / res
    return gx0, gy0, gx1, gy1


def open_fraction(geometry: GridGeometry, x0_m: float, y0_m: float, x1_m: np.ndarray,
                  y1_m: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """Per segment ``p0 -> p1_i``: the fraction of its length before it enters a cell of the
    flat mask ``blocked`` (1.0 if it enters none, 0.0 if it starts in one).

    Same start and end conditions as :func:`traverse`; exact (the grid-line crossings).
    """
    w, h = int(geometry.width), int(geometry.height)
    gx0, gy0, gx1, gy1 = _grid_coords(geometry, x0_m, y0_m, x1_m, y1_m)
    fx0, fy0 = math.floor(gx0), math.floor(gy0)
    start = min(max(fy0, 0), h - 1) * w + min(max(fx0, 0), w - 1)
    if blocked[start]:
        return np.zeros(gx1.size)
    fx1, fy1 = np.floor(gx1).astype(np.int32), np.floor(gy1).astype(np.int32)
    dgx, dgy = gx1 - gx0, gy1 - gy0
    frac = np.ones(gx1.size)
    ax, ay = _axis_crossings(fx0, gx0, gy0, fx1, dgx, dgy)
    by, bx = _axis_crossings(fy0, gy0, gx0, fy1, dgy, dgx)
    for ix, iy, (ray, t) in ((ax, ay, _crossing_fractions(fx0, gx0, fx1, dgx)),
                             (bx, by, _crossing_fractions(fy0, gy0, fy1, dgy))):
        cells = np.clip(iy, 0, h - 1).astype(np.int64) * w + np.clip(ix, 0, w - 1)
        entered = blocked[cells]
        np.minimum.at(frac, ray[entered], t[entered])
    return frac


def traverse(geometry: GridGeometry, x0_m: float, y0_m: float, x1_m: np.ndarray,
             y1_m: np.ndarray) -> np.ndarray:
    """Flat cell indices (``iy * width + ix``) of all cells passed by segments ``p0 -> p1_i``.

    All segments start at the common point ``(x0, y0)``, which must lie on the grid, and must end
    on it (see :func:`clip_to_grid`). Includes the start and each end cell; a cell passed by
    several segments appears several times (callers scatter into a mask).
    """
    w, h = int(geometry.width), int(geometry.height)
    gx0, gy0, gx1, gy1 = _grid_coords(geometry, x0_m, y0_m, x1_m, y1_m)
    fx0, fy0 = math.floor(gx0), math.floor(gy0)
    fx1 = np.floor(gx1).astype(np.int32)
    fy1 = np.floor(gy1).astype(np.int32)
    dgx = gx1 - gx0
    dgy = gy1 - gy0
    ax, ay = _axis_crossings(fx0, gx0, gy0, fx1, dgx, dgy)  # vertical lines: ix along, iy other
    by, bx = _axis_crossings(fy0, gy0, gx0, fy1, dgy, dgx)  # horizontal lines
    ix = np.concatenate([np.array([fx0], dtype=np.int32), ax, bx])
    iy = np.concatenate([np.array([fy0], dtype=np.int32), ay, by])
    # Ends exactly on the grid's outer edge floor to width/height: clamp onto the edge cell.
    np.clip(ix, 0, w - 1, out=ix)
    np.clip(iy, 0, h - 1, out=iy)
    iy *= np.int32(w)
    iy += ix
    return iy


def end_cells(geometry: GridGeometry, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Flat indices of the cells containing points, dropping points off the grid."""
    ix, iy, inside = geometry.world_to_cell(np.stack([np.ravel(x_m), np.ravel(y_m)], axis=1))
    return iy[inside] * geometry.width + ix[inside]
