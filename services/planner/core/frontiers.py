"""Frontiers and viewpoints for the greedy baseline (nearest frontier, nearest candidate).

Frontier exploration in the style of ROS explore_lite: a frontier cell is a free cell inside
the room with an unknown 4-neighbour inside the room; frontier cells form 8-connected
clusters, and a cluster shorter than ``min_size_m`` (cells x resolution, as explore_lite
measures it) is ignored. Unknown cells next to an occupied cell are not counted as unknown
(the unseen inside of a wall or an unhit sliver along it, cf. the mapper's
``obstacle_interior_m``), and frontier cells within ``blacklist_radius_m`` of a blacklisted
point (a failed or fruitless goal) are removed before clustering.

A frontier's target is its cell with the smallest travel time from the robot (cells the
robot cannot reach are skipped; a frontier with none is dropped); the greedy goes to the
frontier with the smallest such time. Verification viewpoints are the outer-circle points of
``viewpoints.viewpoints_around`` at a recognition-friendly radius.

Pure: arrays in, arrays out; travel times come from a callable (the map's travel-time
function), so no map, clock or I/O is touched here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from .viewpoints import viewpoints_around

OCCUPIED_MIN = 50  # ROS value >= this is occupied (the mapper's classification)
_FOUR = ndimage.generate_binary_structure(2, 1)
_EIGHT = ndimage.generate_binary_structure(2, 2)

TravelFn = Callable[[np.ndarray], np.ndarray]  # (K, 2) points -> (K,) seconds from the robot


@dataclass(frozen=True)
class FrontierParams:
    """Tunables (metres): minimum cluster length, blacklist radius, wall sliver, look radius."""

    min_size_m: float
    blacklist_radius_m: float
    wall_sliver_m: float = 0.05
    look_radius_m: float = 1.0  # unknown cells this close to the frontier set where to look
    occupied_min: int = OCCUPIED_MIN


@dataclass(frozen=True, eq=False)
class Frontier:
    """One frontier cluster: its cells, length, where it looks into, and its target."""

    cells_m: np.ndarray  # (K, 2) cell centres
    size_m: float
    centroid_m: tuple[float, float]
    unknown_centroid_m: tuple[float, float]  # centre of the unknown cells near it
    target_m: tuple[float, float] = (math.nan, math.nan)
    travel_s: float = math.inf

    @property
    def id(self) -> str:
        """Group id for plans and logs: the target (or centroid) to the centimetre."""
        x, y = self.target_m if math.isfinite(self.travel_s) else self.centroid_m
        return f"frontier:{x:.2f},{y:.2f}"


def _cell_centres(iy: np.ndarray, ix: np.ndarray, origin_m: Sequence[float],
                  resolution_m: float) -> np.ndarray:
    return np.column_stack([origin_m[0] + (ix + 0.5) * resolution_m,
                            origin_m[1] + (iy + 0.5) * resolution_m]).astype(float)


def unknown_mask(data: np.ndarray, room_mask: np.ndarray, resolution_m: float,
                 params: FrontierParams) -> np.ndarray:
    """Unknown cells inside the room that count: not within the wall sliver of an obstacle."""
    occupied = data >= params.occupied_min
    unknown = (data < 0) & room_mask
    if occupied.any() and params.wall_sliver_m > 0:
        clearance_m = ndimage.distance_transform_edt(~occupied) * resolution_m
        unknown &= clearance_m > params.wall_sliver_m + 1e-9
    return unknown


def frontier_mask(data: np.ndarray, room_mask: np.ndarray, origin_m: Sequence[float],
                  resolution_m: float, params: FrontierParams,
                  blacklist_m: Sequence[Sequence[float]] = ()) -> np.ndarray:
    """Free room cells with a counted unknown 4-neighbour, minus blacklisted surroundings."""
    data = np.asarray(data)
    free = (data >= 0) & (data < params.occupied_min) & room_mask
    unknown = unknown_mask(data, room_mask, resolution_m, params)
    mask = free & ndimage.binary_dilation(unknown, structure=_FOUR)
    if len(blacklist_m) and mask.any():
        iy, ix = np.nonzero(mask)
        pts = _cell_centres(iy, ix, origin_m, resolution_m)
        bl = np.asarray(blacklist_m, float).reshape(-1, 2)
        d = np.linalg.norm(pts[:, None, :] - bl[None, :, :], axis=-1).min(axis=1)
        near = d <= params.blacklist_radius_m
        mask[iy[near], ix[near]] = False
    return mask


def find_frontiers(data: np.ndarray, room_mask: np.ndarray, origin_m: Sequence[float],
                   resolution_m: float, params: FrontierParams,
                   blacklist_m: Sequence[Sequence[float]] = ()) -> list[Frontier]:
    """Frontier clusters of an occupancy grid (ROS values, rows = y), without targets.

    Ordered by label (row-major first cell), so the result is a function of the grid only.
    """
    data = np.asarray(data)
    mask = frontier_mask(data, room_mask, origin_m, resolution_m, params, blacklist_m)
    labels, n = ndimage.label(mask, structure=_EIGHT)
    unknown = unknown_mask(data, room_mask, resolution_m, params)
    out: list[Frontier] = []
    for k in range(1, n + 1):
        iy, ix = np.nonzero(labels == k)
        size_m = iy.size * resolution_m
        if size_m < params.min_size_m - 1e-9:
            continue
        cells = _cell_centres(iy, ix, origin_m, resolution_m)
        near_m = ndimage.distance_transform_edt(labels != k) * resolution_m
        uy, ux = np.nonzero(unknown & (near_m <= max(params.look_radius_m, resolution_m)))
        look = _cell_centres(uy, ux, origin_m, resolution_m).mean(axis=0)
        centroid = cells.mean(axis=0)
        out.append(Frontier(cells, float(size_m), (float(centroid[0]), float(centroid[1])),
                            (float(look[0]), float(look[1]))))
    return out


def with_targets(frontiers: Sequence[Frontier], travel_s: TravelFn) -> list[Frontier]:
    """Each frontier with its nearest reachable cell as target; unreachable ones dropped.

    ``travel_s`` is called once with every frontier cell (one shortest-path search).
    """
    if not frontiers:
        return []
    all_cells = np.concatenate([f.cells_m for f in frontiers], axis=0)
    times = np.asarray(travel_s(all_cells), float).reshape(-1)
    if times.size != all_cells.shape[0]:
        raise ValueError(f"travel_s returned {times.size} times for {all_cells.shape[0]} points")
    out: list[Frontier] = []
    start = 0
    for f in frontiers:
        t = times[start:start + f.cells_m.shape[0]]
        start += f.cells_m.shape[0]
        finite = np.isfinite(t)
        if not finite.any():
            continue
        i = int(np.argmin(np.where(finite, t, np.inf)))
        xy = f.cells_m[i]
        out.append(replace(f, target_m=(float(xy[0]), float(xy[1])), travel_s=float(t[i])))
    return out


def nearest_frontier(frontiers: Sequence[Frontier]) -> Frontier | None:
    """The frontier with the smallest finite travel time (first one on ties)."""
    best = None
    for f in frontiers:
        if math.isfinite(f.travel_s) and (best is None or f.travel_s < best.travel_s):
            best = f
    return best


def near_any(xy: Sequence[float], points: Sequence[Sequence[float]], radius_m: float) -> bool:
    """Whether ``xy`` lies within ``radius_m`` of one of ``points``."""
    return any(math.dist(xy, p) <= radius_m for p in points)


def verification_viewpoints(object_xy: Sequence[float], radius_m: float,
                            tried_m: Sequence[Sequence[float]] = (),
                            revisit_m: float = 0.2) -> np.ndarray:
    """The 8 viewpoints on the circle of ``radius_m`` around an object, minus tried ones."""
    vps = viewpoints_around(np.asarray(object_xy, float), radius_m, (1.0,))
    keep = [not near_any(v, tried_m, revisit_m) for v in vps]
    return vps[np.asarray(keep, bool)].reshape(-1, 2)


def nearest_point(points_m: np.ndarray, travel_s: TravelFn) -> tuple[int, float] | None:
    """Index and travel time of the point reached soonest (None if none is reachable)."""
    pts = np.asarray(points_m, float).reshape(-1, 2)
    if pts.shape[0] == 0:
        return None
    t = np.asarray(travel_s(pts), float).reshape(-1)
    if t.size != pts.shape[0] or not np.isfinite(t).any():
        return None
    i = int(np.argmin(np.where(np.isfinite(t), t, np.inf)))
    return i, float(t[i])
