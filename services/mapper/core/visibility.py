"""Line of sight on an occupancy grid: can a camera at a viewpoint see an object?

The planner's P_recog (paper Sec. III-B) models distance and angle only; a wall between a
viewpoint and an object makes recognition impossible whatever the appearance model says.
:func:`line_of_sight` samples each segment viewpoint -> object every half cell and calls it
blocked when it crosses

- a blocking cell: an occupied cell of a connected obstacle at least ``min_extent_m`` long
  (walls, partitions, cabinets; :func:`blocking_mask`). The 2-D map has no heights; small
  occupied blobs are table legs and boxes, below the camera's ray to an object standing on a
  table (camera 1.4 m), so they do not block, or
- a run of unknown cells longer than ``max_unknown_run_m`` (unknown space may hold a wall;
  the thin unknown shadow behind a table leg, a few cells, does not hide anything), or
- the edge of the grid.

Cells within ``ignore_radius_m`` of the object are not tested: they are the object itself
(a box on the floor is occupied in the LRF map). A wall closer to the object's centre than
that radius is therefore not seen as blocking. Pure numpy/scipy; no I/O.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .grid_map import OCCUPIED_MIN, OccupancyMap, finite_rows

#: Unknown runs shorter than this along a ray do not block it (leg shadows: 2-4 cells).
MAX_UNKNOWN_RUN_M = 0.15


def blocking_mask(occ_map: OccupancyMap, min_extent_m: float) -> np.ndarray:
    """Occupied cells of 8-connected obstacles whose bounding box is at least
    ``min_extent_m`` long on one side (build once per map)."""
    occupied = occ_map.data >= OCCUPIED_MIN
    labels, n = ndimage.label(occupied, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return occupied
    keep = np.zeros(n + 1, dtype=bool)
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        extent_cells = max(sl[0].stop - sl[0].start, sl[1].stop - sl[1].start)
        keep[k] = extent_cells * occ_map.resolution_m >= min_extent_m
    return keep[labels]


def line_of_sight(occ_map: OccupancyMap, blocking: np.ndarray, viewpoints_xy_m: np.ndarray,
                  object_xy_m: np.ndarray, ignore_radius_m: float,
                  max_unknown_run_m: float = MAX_UNKNOWN_RUN_M) -> np.ndarray:
    """Boolean (K,): True where the segment viewpoint -> object is clear (see module doc).

    Non-finite viewpoints are not clear. A viewpoint inside ``ignore_radius_m`` is clear
    (nothing is tested between it and the object).
    """
    vps = np.asarray(viewpoints_xy_m, dtype=float).reshape(-1, 2)
    obj = np.asarray(object_xy_m, dtype=float).reshape(2)
    out = np.zeros(vps.shape[0], dtype=bool)
    finite = finite_rows(vps)
    if not np.all(np.isfinite(obj)) or not finite.any():
        return out
    geo = occ_map.geometry
    step_m = 0.5 * geo.resolution_m
    seg = obj[None, :] - vps
    length = np.linalg.norm(seg, axis=1)
    n = int(np.ceil(np.nanmax(np.where(finite, length, 0.0)) / step_m)) + 1
    t = np.linspace(0.0, 1.0, max(n, 2))
    pts = vps[:, None, :] + seg[:, None, :] * t[None, :, None]  # (K, n, 2)
    ix, iy, inside = geo.world_to_cell(pts.reshape(-1, 2))
    data = occ_map.data[iy, ix].reshape(pts.shape[:2])
    blocked = blocking[iy, ix].reshape(pts.shape[:2])
    inside = inside.reshape(pts.shape[:2])
    tested = ((1.0 - t)[None, :] * length[:, None]) > ignore_radius_m
    occupied = tested & inside & blocked
    off_grid = tested & ~inside
    unknown = tested & inside & (data < 0)
    max_run = _longest_run(unknown) * step_m
    out = finite & ~occupied.any(axis=1) & ~off_grid.any(axis=1) & (max_run <= max_unknown_run_m)
    return out


def _longest_run(mask: np.ndarray) -> np.ndarray:
    """Length (in samples) of the longest run of True in each row of a (K, n) mask."""
    k, n = mask.shape
    best = np.zeros(k, dtype=int)
    run = np.zeros(k, dtype=int)
    for j in range(n):
        run = np.where(mask[:, j], run + 1, 0)
        best = np.maximum(best, run)
    return best
