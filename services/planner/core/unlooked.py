"""Unlooked regions: mapped floor the camera has never looked at, still unknown for objects.

The paper's unknown regions are the LRF's: once a place is mapped it draws the robot no more,
though an object there is found only if the camera saw it (behind a table, along the door
wall, in a corner the robot walked away from). Here, from the LRF map and perception's
coverage (cells an object standing in would have shown in some image), an unlooked region is
a connected part of the free space where an object's centre may stand (farther than half
the smallest object side from anything not free), that the camera has not looked at, and
that can hide a whole object (what remains after an opening with a disc of that half side).
Its value is eq. (9)'s object term only (it is mapped already); its entry points are free
cells on rings around it from which its centre is in sight, far enough that an object on
the floor there is inside the image (``near_m``). Pure: arrays in, regions out.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from services.mapper.core.grid_map import OccupancyMap

N_BEARINGS = 16
MAX_REGIONS = 6  # the largest ones; each is a group of the order search


@dataclass(frozen=True)
class UnlookedRegion:
    """A region of mapped free space the camera has not looked at."""

    id: str
    area_m2: float
    centroid_m: tuple[float, float]
    entry_points_m: tuple[tuple[float, float], ...]


def looked_mask(occ: OccupancyMap, origin_m: tuple[float, float], resolution_m: float,
                width: int, height: int, data: np.ndarray) -> np.ndarray:
    """The coverage grid (0 = looked at) sampled at every map cell centre, (H, W) bool."""
    g = occ.geometry
    out = np.zeros((g.height, g.width), dtype=bool)
    if width <= 0 or height <= 0 or not resolution_m > 0 or data.size != width * height:
        return out
    cov = np.asarray(data).reshape(height, width) == 0
    xs = g.origin_x_m + (np.arange(g.width) + 0.5) * g.resolution_m
    ys = g.origin_y_m + (np.arange(g.height) + 0.5) * g.resolution_m
    ix = np.floor((xs - origin_m[0]) / resolution_m).astype(np.int64)
    iy = np.floor((ys - origin_m[1]) / resolution_m).astype(np.int64)
    okx, oky = (ix >= 0) & (ix < width), (iy >= 0) & (iy < height)
    sub = cov[np.ix_(iy[oky], ix[okx])]
    out[np.ix_(np.flatnonzero(oky), np.flatnonzero(okx))] = sub
    return out


def _disc(radius_cells: int) -> np.ndarray:
    k = np.arange(-radius_cells, radius_cells + 1)
    return (k[:, None] ** 2 + k[None, :] ** 2) <= radius_cells ** 2


def unlooked_mask(occ: OccupancyMap, looked: np.ndarray, object_side_m: float,
                  room: np.ndarray | None = None) -> np.ndarray:
    """Cells where a whole object could stand unseen (module docstring), (H, W) bool; only
    inside ``room`` (the room prior, map-shaped bool) when given."""
    res = occ.resolution_m
    free = occ.free_mask() if room is None else occ.free_mask() & room
    half = max(object_side_m / 2.0, res)
    room = ndimage.distance_transform_edt(free) * res >= half
    hidden = room & ~looked
    r_cells = max(int(round(half / res)) - 1, 1)
    return ndimage.binary_opening(hidden, structure=_disc(r_cells))


def unlooked_regions(occ: OccupancyMap, looked: np.ndarray, object_side_m: float,
                     rings_m: tuple[float, ...],
                     reachable: Callable[[np.ndarray], np.ndarray],
                     visible: Callable[[np.ndarray, np.ndarray], np.ndarray],
                     room: np.ndarray | None = None,
                     ) -> tuple[list[UnlookedRegion], float]:
    """The unlooked regions (largest first, at most ``MAX_REGIONS``) and the total unlooked
    area (every region, with entry points or not: eq. (9)'s A_U share).

    ``reachable(points (K, 2)) -> bool (K,)``: the robot can stand there;
    ``visible(points (K, 2), target (2,)) -> bool (K,)``: line of sight at camera height;
    ``room``: the room prior as a map-shaped mask (the mapper's regions are inside it too).
    """
    mask = unlooked_mask(occ, looked, object_side_m, room)
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return [], 0.0
    res = occ.resolution_m
    counts = np.bincount(labels.ravel(), minlength=n + 1)[1:]
    total_m2 = float(counts.sum()) * res * res
    iy, ix = np.nonzero(labels)
    lab = labels[iy, ix] - 1
    cx = np.bincount(lab, weights=ix, minlength=n) / counts
    cy = np.bincount(lab, weights=iy, minlength=n) / counts
    g = occ.geometry
    order = sorted(range(n), key=lambda k: (-int(counts[k]), round(cy[k], 6), round(cx[k], 6)))
    bearings = np.arange(N_BEARINGS) * 2.0 * math.pi / N_BEARINGS
    unit = np.stack([np.cos(bearings), np.sin(bearings)], axis=1)
    out: list[UnlookedRegion] = []
    for k in order[:MAX_REGIONS]:
        centre = np.array([g.origin_x_m + (cx[k] + 0.5) * res, g.origin_y_m + (cy[k] + 0.5) * res])
        extent_m = math.sqrt(counts[k] / math.pi) * res  # radius of a disc of its area
        entries = np.zeros((0, 2))
        for ring in rings_m:
            pts = centre + (ring + extent_m) * unit
            ok = reachable(pts)
            if np.any(ok):
                ok[ok] = visible(pts[ok], centre)
            if np.any(ok):
                entries = pts[ok]
                break
        if not len(entries):
            continue
        out.append(UnlookedRegion(
            f"L{int(round(centre[0] / 0.25))}_{int(round(centre[1] / 0.25))}",
            float(counts[k]) * res * res, (float(centre[0]), float(centre[1])),
            tuple((float(x), float(y)) for x, y in entries)))
    return out, total_m2
