"""Unknown regions (the paper's unknown-region groups, Sec. II-B / IV-A / IV-C.2).

An unknown region is a connected set of unknown cells inside the room shape given as prior
knowledge, that

- survives a morphological opening (thin unknown slivers along walls are not regions; the
  opening is undone within its radius so genuine regions keep their full area),
- has an area ``|R| >= min_area_m2`` (small shadows behind furniture are not regions),
  counting neither unknown cells within ``obstacle_interior_m`` of an occupied cell (the unseen
  inside of a wall or piece of furniture whose face was hit: obstacles are rarely thinner than
  two cells) nor cells outside the room polygon,
- borders known free space over at least ``min_frontier_m`` (unknown furniture interiors and
  closed-off spaces border only occupied cells), and
- has a part of that free boundary within ``entry_snap_m`` of a traversable cell connected to
  the robot on the inflated grid (unknown space behind walls that the robot cannot get to does
  not count).

Entry points are picked at a regular spacing (geodesic distance along the free boundary,
centred on each boundary piece) and snapped to the nearest robot-reachable traversable cell, so
travel times to them are finite; snapped points closer than half the spacing are merged.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import cv2
import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from .diagnostics import WarnOnce
from .grid_map import OCCUPIED_MIN, OccupancyMap
from .room import polygon_mask
from .travel_time import TravelTimeField, _shifted

logger = logging.getLogger(__name__)

_EIGHT = np.ones((3, 3), dtype=bool)
_BRIDGE_CELLS = 3
_HALF_NEIGHBOURHOOD = tuple((dy, dx) for dy in range(0, _BRIDGE_CELLS + 1)
                            for dx in range(-_BRIDGE_CELLS, _BRIDGE_CELLS + 1)
                            if (dy > 0 or dx > 0) and dy * dy + dx * dx <= _BRIDGE_CELLS ** 2)


@dataclass(frozen=True)
class RegionParams:
    """Tunables for :func:`find_unknown_regions` (metres / square metres)."""

    min_area_m2: float = 0.25
    opening_radius_m: float = 0.1
    obstacle_interior_m: float = 0.05
    min_frontier_m: float = 0.2
    entry_spacing_m: float = 0.5
    entry_snap_m: float = 0.3
    occupied_min: int = OCCUPIED_MIN

    def __post_init__(self) -> None:
        for name in ("min_area_m2", "opening_radius_m", "obstacle_interior_m", "min_frontier_m",
                     "entry_snap_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"RegionParams.{name} must be finite and >= 0, got {v}")
        if not (math.isfinite(self.entry_spacing_m) and self.entry_spacing_m > 0.0):
            raise ValueError("RegionParams.entry_spacing_m must be > 0")


@dataclass(frozen=True, eq=False)
class UnknownRegion:
    """One unknown region: ``area_m2`` is the paper's ``|R|``."""

    region_id: int
    area_m2: float
    centroid_m: tuple[float, float]
    entry_points_m: np.ndarray  # (K, 2), K >= 1, robot-reachable cell centres
    frontier_length_m: float  # approximate length of the free boundary
    mask: np.ndarray  # bool (height, width) of the region's cells

    def outline_m(self, resolution_m: float, origin_m: tuple[float, float]) -> np.ndarray:
        """Outer boundary polygon ``(P, 2)`` (cell corners) of the region's largest piece."""
        img = self.mask.astype(np.uint8)
        up = cv2.resize(img, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
        contours, _ = cv2.findContours(up, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return np.zeros((0, 2))
        c = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
        # In the 2x image, pixel p spans [p, p+1); corners of cells sit at even coordinates.
        c = np.round((c + (c % 2 == 1)) / 2.0)
        return np.column_stack([origin_m[0] + c[:, 0] * resolution_m,
                                origin_m[1] + c[:, 1] * resolution_m])


@dataclass
class RegionStats:
    """What :func:`find_unknown_regions` dropped, for logs and the node's diagnostics."""

    candidates: int = 0
    dropped_small: int = 0
    dropped_no_free_boundary: int = 0
    dropped_unreachable: int = 0
    robot_invalid: bool = False

    def as_dict(self) -> dict[str, int | bool]:
        return asdict(self)


def _disk(radius_cells: int) -> np.ndarray:
    r = np.arange(-radius_cells, radius_cells + 1)
    return (r[:, None] ** 2 + r[None, :] ** 2) <= radius_cells ** 2 + 1e-9


def _spaced_cells(mask: np.ndarray, resolution_m: float, spacing_m: float) -> np.ndarray:
    """Flat indices of cells at regular geodesic spacing along each 8-connected piece of mask.

    Pieces are connected over gaps of up to ``_BRIDGE_CELLS - 1`` cells. Each piece gets a first
    point near one of its ends (double sweep), offset to centre the points on an open piece;
    then points are added greedily, each the geodesically nearest cell at least ``spacing``
    from all chosen ones (so closed loops are covered too).
    """
    h, w = mask.shape
    flat = np.flatnonzero(mask)
    n = flat.size
    if n == 0:
        return flat
    node = np.full(h * w, -1, dtype=np.int64)
    node[flat] = np.arange(n)
    rows, cols, wts = [], [], []
    # Offsets up to _BRIDGE_CELLS apart are neighbours, so a boundary broken by a few isolated
    # cells (grazing hits on a wall) stays one piece.
    for dy, dx in _HALF_NEIGHBOURHOOD:
        length = math.hypot(dy, dx)
        ys, xs = np.nonzero(mask & _shifted(mask, dy, dx))
        rows.append(node[ys * w + xs])
        cols.append(node[(ys + dy) * w + xs + dx])
        wts.append(np.full(ys.size, length * resolution_m))
    graph = csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    first = np.unique(label, return_index=True)[1]
    d0 = np.atleast_1d(dijkstra(graph, directed=False, indices=first, min_only=True))
    ends = [int(np.flatnonzero(label == c)[np.argmax(d0[label == c])]) for c in range(n_comp)]
    d_end = np.atleast_1d(dijkstra(graph, directed=False, indices=ends, min_only=True))
    chosen: list[int] = []
    for c in range(n_comp):
        # Start half the remainder in from the end, so an open piece's points are centred.
        members = np.flatnonzero(label == c)
        length = float(d_end[members].max())
        offset = 0.5 * (length - spacing_m * math.floor(length / spacing_m + 1e-9))
        chosen.append(int(members[np.argmin(np.abs(d_end[members] - offset))]))
    # Greedy: the next point is the nearest cell (geodesically) at least one spacing away from
    # every chosen point. Walks along open pieces and both ways round closed loops.
    while True:
        d = np.atleast_1d(dijkstra(graph, directed=False, indices=chosen, min_only=True))
        far = np.flatnonzero(d >= spacing_m - 1e-9)
        if far.size == 0:
            break
        chosen.append(int(far[np.argmin(d[far])]))
    return flat[np.array(chosen, dtype=np.int64)]


def _thin(points_m: np.ndarray, min_gap_m: float) -> np.ndarray:
    """Keep points in order, dropping any closer than ``min_gap_m`` to one already kept
    (snapping onto the reachable set can bunch up points picked along the boundary)."""
    kept: list[np.ndarray] = []
    for q in points_m:
        if all(float(np.hypot(*(q - k))) >= min_gap_m for k in kept):
            kept.append(q)
    return np.array(kept).reshape(-1, 2)


def find_unknown_regions(occ_map: OccupancyMap,
                         room_polygon_m: Sequence[Sequence[float]] | np.ndarray | None,
                         robot_xy_m: Sequence[float], *, robot_radius_m: float = 0.3,
                         params: RegionParams | None = None,
                         field: TravelTimeField | None = None,
                         room_mask: np.ndarray | None = None,
                         warn: WarnOnce | None = None,
                         ) -> tuple[list[UnknownRegion], RegionStats]:
    """Unknown regions of ``occ_map`` inside the room, reachable from the robot.

    Give the room as a polygon or as a precomputed ``room_mask`` (bool, map-shaped). ``field``
    (a :class:`TravelTimeField` of the same map, robot radius and ``unknown_is_free=False``) is
    built if not given. Regions are sorted by decreasing area; ``region_id`` is 1-based in that
    order. A NaN / off-map / blocked robot position yields no regions and ``robot_invalid``
    (logged as a warning; pass a long-lived ``warn`` to log it once per caller, not per call).
    """
    p = params or RegionParams()
    geo = occ_map.geometry
    res = geo.resolution_m
    stats = RegionStats()
    if room_mask is None:
        if room_polygon_m is None:
            raise ValueError("give room_polygon_m or room_mask")
        room_mask = polygon_mask(geo, room_polygon_m)
    elif room_mask.shape != geo.shape:
        raise ValueError(f"room_mask shape {room_mask.shape} != map shape {geo.shape}")
    if field is None:
        field = TravelTimeField(occ_map, robot_radius_m, occupied_min=p.occupied_min)

    unknown = occ_map.unknown_mask() & room_mask
    depth_cells = int(round(p.obstacle_interior_m / res))
    if depth_cells > 0:
        occupied = occ_map.occupied_mask(p.occupied_min)
        unknown &= ~ndimage.binary_dilation(occupied, structure=_disk(depth_cells))
    r_cells = int(round(p.opening_radius_m / res))
    if r_cells > 0:
        disk = _disk(r_cells)
        opened = ndimage.binary_opening(unknown, structure=disk)
        unknown = unknown & ndimage.binary_dilation(opened, structure=disk)
    labels, n_labels = ndimage.label(unknown, structure=_EIGHT)
    stats.candidates = int(n_labels)
    if n_labels == 0:
        return [], stats

    counts = np.bincount(labels.ravel(), minlength=n_labels + 1)
    free = occ_map.free_mask(p.occupied_min)
    reachable = field.reachable_mask(robot_xy_m)
    if not reachable.any():
        stats.robot_invalid = True
        (warn or WarnOnce(logger))("robot", "unknown regions: robot position %s is NaN, off the "
                                   "map or not on traversable space; no region is reachable",
                                   tuple(robot_xy_m))
    dist_reach, (ry, rx) = ndimage.distance_transform_edt(~reachable, return_indices=True) \
        if reachable.any() else (np.full(geo.shape, np.inf), (None, None))

    found: list[tuple[float, tuple[float, float], np.ndarray, float, np.ndarray]] = []
    for lab in range(1, n_labels + 1):
        area = float(counts[lab]) * res * res
        if area < p.min_area_m2:
            stats.dropped_small += 1
            continue
        region = labels == lab
        # Bounding-box-limited dilation keeps this cheap for many labels.
        frontier = free & ndimage.binary_dilation(region, structure=_EIGHT)
        frontier_len = float(np.count_nonzero(frontier)) * res
        if frontier_len < p.min_frontier_m or frontier_len == 0.0:
            stats.dropped_no_free_boundary += 1
            continue
        near = frontier & (dist_reach * res <= p.entry_snap_m + 1e-9)
        if not near.any():
            stats.dropped_unreachable += 1
            continue
        cells = _spaced_cells(near, res, p.entry_spacing_m)
        snapped = (ry.ravel()[cells] * geo.width + rx.ravel()[cells])
        entries = _thin(geo.cell_centres(snapped % geo.width, snapped // geo.width),
                        0.5 * p.entry_spacing_m)
        iy, ix = np.nonzero(region)
        centroid = geo.cell_centres(np.array([ix.mean()]), np.array([iy.mean()]))[0]
        found.append((area, (float(centroid[0]), float(centroid[1])), entries, frontier_len,
                      region))

    found.sort(key=lambda f: (-f[0], f[1]))
    regions = [UnknownRegion(i + 1, a, c, e, fl, m) for i, (a, c, e, fl, m) in enumerate(found)]
    return regions, stats
