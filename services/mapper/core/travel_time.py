"""Travel times on an occupancy grid: shortest paths on the grid inflated by the robot radius.

The traversable cells are the free cells (or free + unknown with ``unknown_is_free``) whose
centre is farther than ``robot_radius_m`` from every occupied cell centre (Euclidean distance
transform; unknown cells are not inflated, so frontier cells stay reachable). They form an
undirected graph with metric edge weights, built once per grid by :class:`TravelTimeField`, and
searched with ``scipy.sparse.csgraph.dijkstra`` from each unique source.

Connectivity: 16 (default) adds the knight moves (1, 2) to the 8 king moves. An 8-connected grid
overestimates straight-line distances by up to 8.2 % (at 22.5 deg), more than one cell per metre;
16-connectivity bounds the error to 2.7 %. Diagonal and knight moves are allowed only if every
cell the straight move crosses is traversable (no corner cutting).

Distances are between the centres of the points' cells. Unreachable pairs are ``inf``; so are
NaN points and points off the map (a warning with the counts the first time per field, debug
level after that; totals in ``TravelTimeField.counters``). A point on a
non-traversable cell is snapped to the nearest traversable cell within ``snap_tolerance_m``,
else its row/column is ``inf``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from .diagnostics import WarnOnce
from .grid_map import OCCUPIED_MIN, OccupancyMap, finite_rows

logger = logging.getLogger(__name__)

# (dy, dx, length in cells, cells (dy, dx) the move crosses besides its two end cells)
_MOVES_8 = (
    (0, 1, 1.0, ()),
    (1, 0, 1.0, ()),
    (1, 1, math.sqrt(2.0), ((0, 1), (1, 0))),
    (1, -1, math.sqrt(2.0), ((0, -1), (1, 0))),
)
_MOVES_16 = _MOVES_8 + (
    (1, 2, math.sqrt(5.0), ((0, 1), (1, 1))),
    (2, 1, math.sqrt(5.0), ((1, 0), (1, 1))),
    (1, -2, math.sqrt(5.0), ((0, -1), (1, -1))),
    (2, -1, math.sqrt(5.0), ((1, 0), (1, -1))),
)


@dataclass
class QueryCounters:
    """Totals over a field's queries (for the node or planner to publish)."""

    points_queried: int = 0
    points_nan: int = 0
    points_off_map: int = 0
    points_snapped: int = 0
    points_blocked: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def traversable_mask(occ_map: OccupancyMap, robot_radius_m: float, *,
                     unknown_is_free: bool = False,
                     occupied_min: int = OCCUPIED_MIN,
                     unknown_clearance_m: float = 0.0) -> np.ndarray:
    """Cells where a disc robot of the given radius can stand (centre clearance > radius).

    ``unknown_clearance_m`` > 0 also keeps that far from unknown cells (unknown space may
    hide a wall the robot would refuse to pass close to)."""
    if not (math.isfinite(robot_radius_m) and robot_radius_m >= 0.0):
        raise ValueError(f"robot_radius_m must be finite and >= 0, got {robot_radius_m}")
    occupied = occ_map.occupied_mask(occupied_min)
    allowed = occ_map.free_mask(occupied_min)
    if unknown_is_free:
        allowed = allowed | occ_map.unknown_mask()
    if unknown_clearance_m > 0.0 and occ_map.unknown_mask().any():
        to_unknown_m = ndimage.distance_transform_edt(~occ_map.unknown_mask())
        allowed = allowed & (to_unknown_m * occ_map.resolution_m > unknown_clearance_m)
    if not occupied.any():
        return allowed
    clearance_m = ndimage.distance_transform_edt(~occupied) * occ_map.resolution_m
    return allowed & (clearance_m > robot_radius_m)


def _shifted(mask: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """``out[y, x] = mask[y + dy, x + dx]`` (False off the grid)."""
    h, w = mask.shape
    out = np.zeros_like(mask)
    ys_dst = slice(max(0, -dy), min(h, h - dy))
    xs_dst = slice(max(0, -dx), min(w, w - dx))
    ys_src = slice(max(0, dy), min(h, h + dy))
    xs_src = slice(max(0, dx), min(w, w + dx))
    out[ys_dst, xs_dst] = mask[ys_src, xs_src]
    return out


def _as_points(points_m: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.size == 0:
        return np.zeros((0, 2), dtype=np.float64)
    if pts.ndim == 1 and pts.shape[0] == 2:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {pts.shape}")
    return pts


class TravelTimeField:
    """The graph of traversable cells of one occupancy map, built once and queried many times."""

    def __init__(self, occ_map: OccupancyMap, robot_radius_m: float, *,
                 unknown_is_free: bool = False, connectivity: int = 16,
                 snap_tolerance_m: float = 0.2, occupied_min: int = OCCUPIED_MIN,
                 unknown_clearance_m: float = 0.0, blocked: np.ndarray | None = None) -> None:
        """``blocked``: optional bool ``(height, width)`` cells the robot may not stand on
        whatever the map says (e.g. where it refused to go)."""
        if connectivity not in (8, 16):
            raise ValueError(f"connectivity must be 8 or 16, got {connectivity}")
        if not (math.isfinite(snap_tolerance_m) and snap_tolerance_m >= 0.0):
            raise ValueError("snap_tolerance_m must be finite and >= 0")
        self.map = occ_map
        self.geometry = occ_map.geometry
        self.robot_radius_m = float(robot_radius_m)
        self.unknown_is_free = bool(unknown_is_free)
        self.connectivity = connectivity
        self.snap_tolerance_m = float(snap_tolerance_m)
        self.counters = QueryCounters()
        self._warn = WarnOnce(logger)
        self.traversable = traversable_mask(occ_map, robot_radius_m,
                                            unknown_is_free=unknown_is_free,
                                            occupied_min=occupied_min,
                                            unknown_clearance_m=unknown_clearance_m)
        if blocked is not None:
            self.traversable &= ~np.asarray(blocked, dtype=bool).reshape(self.geometry.shape)
        self.traversable.setflags(write=False)
        h, w = self.geometry.shape
        self._node_of_cell = np.full(h * w, -1, dtype=np.int64)
        flat_cells = np.flatnonzero(self.traversable)
        self._node_of_cell[flat_cells] = np.arange(flat_cells.size)
        self._cell_of_node = flat_cells
        self.n_nodes = int(flat_cells.size)
        self.graph = self._build_graph()
        self._component = connected_components(self.graph, directed=False)[1] \
            if self.n_nodes else np.zeros(0, dtype=np.int32)
        # Nearest traversable cell of every cell, for snapping.
        if self.n_nodes:
            dist, (iy, ix) = ndimage.distance_transform_edt(~self.traversable,
                                                            return_indices=True)
            self._snap_dist_m = dist.ravel() * self.geometry.resolution_m
            self._snap_cell = (iy * w + ix).ravel()
        else:
            self._snap_dist_m = np.full(h * w, np.inf)
            self._snap_cell = np.zeros(h * w, dtype=np.int64)

    def _build_graph(self) -> csr_matrix:
        t = self.traversable
        h, w = t.shape
        res = self.geometry.resolution_m
        moves = _MOVES_16 if self.connectivity == 16 else _MOVES_8
        rows, cols, weights = [], [], []
        for dy, dx, length, crossed in moves:
            ok = t & _shifted(t, dy, dx)
            for cy, cx in crossed:
                ok &= _shifted(t, cy, cx)
            ys, xs = np.nonzero(ok)
            a = self._node_of_cell[ys * w + xs]
            b = self._node_of_cell[(ys + dy) * w + (xs + dx)]
            rows += [a, b]
            cols += [b, a]
            weights.append(np.full(2 * a.size, length * res))
        n = self.n_nodes
        if not rows:
            return csr_matrix((n, n))
        return csr_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n))

    # ------------------------------------------------------------------ points -> nodes
    def nodes_of(self, points_m: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Graph node of each ``(N, 2)`` point (-1 if NaN, off the map, or not snappable)."""
        pts = _as_points(points_m)
        ix, iy, inside = self.geometry.world_to_cell(pts)
        finite = finite_rows(pts)
        flat = iy * self.geometry.width + ix
        cell = np.where(inside, flat, 0)
        direct = inside & (self._node_of_cell[cell] >= 0)
        snappable = inside & ~direct & (self._snap_dist_m[cell] <= self.snap_tolerance_m + 1e-9)
        snapped_cell = np.where(snappable, self._snap_cell[cell], cell)
        nodes = np.where(direct | snappable, self._node_of_cell[snapped_cell], -1)
        n_nan = int(np.count_nonzero(~finite))
        n_off = int(np.count_nonzero(finite & ~inside))
        n_blocked = int(np.count_nonzero(inside & ~direct & ~snappable))
        c = self.counters
        c.points_queried += pts.shape[0]
        c.points_nan += n_nan
        c.points_off_map += n_off
        c.points_snapped += int(np.count_nonzero(snappable))
        c.points_blocked += n_blocked
        if n_nan or n_off or n_blocked:
            self._warn("bad_points", "travel time: %d NaN points, %d off the map, %d in "
                       "obstacles beyond %.2f m of free space -> inf", n_nan, n_off, n_blocked,
                       self.snap_tolerance_m)
        return nodes

    def nearest_traversable_m(self, xy_m: Sequence[float]) -> tuple[np.ndarray, float] | None:
        """The centre of the traversable cell nearest to a point on the map, and how far it
        is (0 on a traversable cell); None off the map or with nothing traversable."""
        ix, iy, inside = self.geometry.world_to_cell(_as_points([xy_m]))
        if not inside[0] or not self.n_nodes:
            return None
        cell = int(iy[0] * self.geometry.width + ix[0])
        target = int(self._snap_cell[cell])
        w = self.geometry.width
        return self.geometry.cell_centres(target % w, target // w), float(self._snap_dist_m[cell])

    def node_positions_m(self, nodes: np.ndarray) -> np.ndarray:
        """Cell-centre coordinates ``(N, 2)`` of graph nodes (NaN for -1)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        cell = self._cell_of_node[np.where(nodes >= 0, nodes, 0)] if self.n_nodes else nodes * 0
        w = self.geometry.width
        xy = self.geometry.cell_centres(cell % w, cell // w)
        xy[nodes < 0] = np.nan
        return xy

    # ------------------------------------------------------------------ queries
    def distance_matrix_m(self, points_a: np.ndarray | Sequence[Sequence[float]],
                          points_b: np.ndarray | Sequence[Sequence[float]], *,
                          max_distance_m: float | None = None) -> np.ndarray:
        """Shortest path lengths ``(N, M)`` in metres; ``inf`` where unreachable.

        Runs one Dijkstra per unique source node of the smaller side (the graph is undirected).
        ``max_distance_m`` bounds the search: longer paths are reported as ``inf``.
        """
        na = self.nodes_of(points_a)
        nb = self.nodes_of(points_b)
        out = np.full((na.size, nb.size), np.inf)
        ua = np.unique(na[na >= 0])
        ub = np.unique(nb[nb >= 0])
        if ua.size == 0 or ub.size == 0:
            return out
        swap = ub.size < ua.size
        src, dst = (ub, ua) if swap else (ua, ub)
        limit = np.inf if max_distance_m is None else float(max_distance_m)
        d = dijkstra(self.graph, directed=True, indices=src, limit=limit)[:, dst]
        if swap:
            d = d.T  # rows: ua, cols: ub
        ia = np.searchsorted(ua, na)
        ib = np.searchsorted(ub, nb)
        va, vb = na >= 0, nb >= 0
        out[np.ix_(va, vb)] = d[np.ix_(ia[va], ib[vb])]
        return out

    def travel_time_matrix(self, points_a: np.ndarray | Sequence[Sequence[float]],
                           points_b: np.ndarray | Sequence[Sequence[float]],
                           v_robot_m_s: float, *,
                           max_time_s: float | None = None) -> np.ndarray:
        """Travel times ``(N, M)`` in seconds = path length / ``v_robot_m_s``; ``inf`` if none."""
        v = _check_speed(v_robot_m_s)
        limit = None if max_time_s is None else max_time_s * v
        return self.distance_matrix_m(points_a, points_b, max_distance_m=limit) / v

    def set_distance_matrix_m(self, sets_a: Sequence[np.ndarray], sets_b: Sequence[np.ndarray]
                              ) -> np.ndarray:
        """``(len(sets_a), len(sets_b))``: shortest path between any point of set i and of set j.

        This is the paper's movement cost between two groups (minimum over entry-point pairs); one
        multi-source Dijkstra (``min_only``) per set of ``sets_a``.
        """
        nodes_b = [self.nodes_of(s) for s in sets_b]
        out = np.full((len(sets_a), len(sets_b)), np.inf)
        for i, sa in enumerate(sets_a):
            na = np.unique(self.nodes_of(sa))
            na = na[na >= 0]
            if na.size == 0:
                continue
            d = dijkstra(self.graph, directed=True, indices=na, min_only=True)
            for j, nb in enumerate(nodes_b):
                nb = nb[nb >= 0]
                if nb.size:
                    out[i, j] = float(d[nb].min())
        return out

    def shortest_path(self, a_m: Sequence[float], b_m: Sequence[float]) -> np.ndarray | None:
        """Waypoints ``(K, 2)`` (cell centres, collinear points removed) from a to b, or None."""
        nodes = self.nodes_of(np.array([a_m, b_m], dtype=np.float64).reshape(2, 2))
        src, dst = int(nodes[0]), int(nodes[1])
        if src < 0 or dst < 0 or self._component[src] != self._component[dst]:
            return None
        _, pred = dijkstra(self.graph, directed=True, indices=src, return_predecessors=True)
        chain = [dst]
        while chain[-1] != src:
            chain.append(int(pred[chain[-1]]))
        xy = self.node_positions_m(np.array(chain[::-1], dtype=np.int64))
        if xy.shape[0] <= 2:
            return xy
        step = np.diff(xy, axis=0)
        turn = np.abs(step[1:, 0] * step[:-1, 1] - step[1:, 1] * step[:-1, 0]) > 1e-12
        keep = np.concatenate([[True], turn, [True]])
        return xy[keep]

    def reachable_mask(self, xy_m: Sequence[float]) -> np.ndarray:
        """Bool ``(height, width)``: traversable cells connected to the point (all False if the
        point is NaN, off the map or not snappable)."""
        out = np.zeros(self.geometry.size, dtype=bool)
        node = int(self.nodes_of(np.asarray(xy_m, dtype=np.float64).reshape(1, 2))[0])
        if node >= 0:
            out[self._cell_of_node[self._component == self._component[node]]] = True
        return out.reshape(self.geometry.shape)


def _check_speed(v_robot_m_s: float) -> float:
    v = float(v_robot_m_s)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"v_robot_m_s must be finite and > 0, got {v_robot_m_s}")
    return v


def _field_for(grid: OccupancyMap | TravelTimeField, robot_radius_m: float,
               unknown_is_free: bool) -> TravelTimeField:
    if isinstance(grid, TravelTimeField):
        if (not math.isclose(grid.robot_radius_m, robot_radius_m)
                or grid.unknown_is_free != unknown_is_free):
            raise ValueError("TravelTimeField was built with a different robot_radius_m or "
                             "unknown_is_free")
        return grid
    return TravelTimeField(grid, robot_radius_m, unknown_is_free=unknown_is_free)


def travel_time_matrix(grid: OccupancyMap | TravelTimeField,
                       points_a: np.ndarray | Sequence[Sequence[float]],
                       points_b: np.ndarray | Sequence[Sequence[float]], v_robot_m_s: float,
                       robot_radius_m: float, unknown_is_free: bool = False) -> np.ndarray:
    """``(N, M)`` travel times in seconds between point sets on a grid (see module docstring).

    Pass a :class:`TravelTimeField` instead of an :class:`OccupancyMap` to reuse its graph.
    Raises ``ValueError`` for a non-positive speed or a malformed point array.
    """
    return _field_for(grid, robot_radius_m, unknown_is_free).travel_time_matrix(
        points_a, points_b, v_robot_m_s)


def shortest_path(grid: OccupancyMap | TravelTimeField, a_m: Sequence[float],
                  b_m: Sequence[float], robot_radius_m: float,
                  unknown_is_free: bool = False) -> np.ndarray | None:
    """Waypoints ``(K, 2)`` of a shortest path from a to b, or None if there is none."""
    return _field_for(grid, robot_radius_m, unknown_is_free).shortest_path(a_m, b_m)
