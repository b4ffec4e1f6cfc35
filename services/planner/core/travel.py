"""Travel-time functions for offline planning and tests (the mapper provides the real one).

- ``euclidean_travel_time_fn``: dist / v_robot.
- ``room_travel_time_fn``: dist / v_robot inside a convex room outline shrunk by a margin (the
  robot radius); points outside are unreachable (inf), like viewpoints inside walls.
- ``grid_travel_time_fn``: shortest 8-connected paths on an occupancy grid (scipy csgraph
  Dijkstra; diagonals may cut corners), obstacles inflated by the robot radius: an
  obstacle-aware stand-in for tests and offline planning.
"""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .planner import euclidean_travel_time_fn

__all__ = ["euclidean_travel_time_fn", "room_travel_time_fn", "grid_travel_time_fn"]


def room_travel_time_fn(outline_m, v_robot_m_s: float, margin_m: float = 0.0,
                        boxes_m: tuple = ()):
    """Euclidean travel inside a convex polygon shrunk by margin_m; inf for points outside
    it or inside an obstacle box (cx, cy, sx, sy) grown by margin_m (paths are straight)."""
    poly = Path(np.asarray(outline_m, dtype=float).reshape(-1, 2))
    base = euclidean_travel_time_fn(v_robot_m_s)
    boxes = np.asarray(boxes_m, dtype=float).reshape(-1, 4)

    seen: dict[bytes, np.ndarray] = {}  # the last few point sets (a planning cycle asks the
    # same viewpoints from the robot, to the goal and among all points: three tests of each)

    def inside(p: np.ndarray) -> np.ndarray:
        key = p.tobytes()
        hit = seen.get(key)
        if hit is None:
            hit = _inside(p)
            if len(seen) >= 8:
                seen.clear()
            seen[key] = hit
        return hit

    def _inside(p: np.ndarray) -> np.ndarray:
        ok = np.isfinite(p[:, 0]) & np.isfinite(p[:, 1])
        safe = np.where(ok[:, None], p, 0.0)
        # radius < 0 shrinks for CCW outlines in matplotlib; test both signs robustly
        a = poly.contains_points(safe, radius=-margin_m)
        b = poly.contains_points(safe, radius=margin_m)
        ok = ok & a & b
        for cx, cy, sx, sy in boxes:
            ok &= ~((np.abs(safe[:, 0] - cx) < sx / 2 + margin_m)
                    & (np.abs(safe[:, 1] - cy) < sy / 2 + margin_m))
        return ok

    def fn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        t = base(a, b)
        in_a = inside(a)
        in_b = in_a if b.shape == a.shape and np.array_equal(a, b) else inside(b)
        return np.where(in_a[:, None] & in_b[None, :], t, np.inf)

    return fn


def grid_travel_time_fn(occupied: np.ndarray, resolution_m: float, origin_m, v_robot_m_s: float,
                        robot_radius_m: float = 0.0):
    """Shortest-path travel times on a grid (True = occupied); inf if blocked or outside."""
    occ = np.asarray(occupied, dtype=bool)
    if robot_radius_m > 0:
        r = int(np.ceil(robot_radius_m / resolution_m))
        yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
        occ = ndimage.binary_dilation(occ, structure=(xx * xx + yy * yy) <= r * r)
    h, w = occ.shape
    free = ~occ
    ids = np.arange(h * w).reshape(h, w)
    rows, cols, wts = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = free[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)]
        b = free[max(0, dy):h - max(0, -dy) or None, max(0, dx):w - max(0, -dx) or None]
        ia = ids[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)]
        ib = ids[max(0, dy):h - max(0, -dy) or None, max(0, dx):w - max(0, -dx) or None]
        m = a & b
        rows.append(ia[m])
        cols.append(ib[m])
        wts.append(np.full(int(m.sum()), np.hypot(dy, dx) * resolution_m))
    r_, c_, w_ = (np.concatenate(x) for x in (rows, cols, wts))
    graph = coo_matrix((np.concatenate([w_, w_]), (np.concatenate([r_, c_]),
                                                   np.concatenate([c_, r_]))),
                       shape=(h * w, h * w)).tocsr()
    origin = np.asarray(origin_m, dtype=float)

    def cell(p: np.ndarray) -> np.ndarray:
        ok = np.isfinite(p[:, 0]) & np.isfinite(p[:, 1])
        ij = np.floor((np.where(ok[:, None], p, 0.0) - origin) / resolution_m).astype(int)
        ok &= (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        idx = np.where(ok, np.clip(ij[:, 1], 0, h - 1) * w + np.clip(ij[:, 0], 0, w - 1), -1)
        ok &= np.where(idx >= 0, free.reshape(-1)[np.maximum(idx, 0)], False)
        return np.where(ok, idx, -1)

    def fn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        ca, cb = cell(a), cell(b)
        out = np.full((a.shape[0], b.shape[0]), np.inf)
        src = np.unique(ca[ca >= 0])
        if src.size == 0:
            return out
        dist = dijkstra(graph, indices=src)
        row_of = {int(s): i for i, s in enumerate(src)}
        for i, c in enumerate(ca):
            if c >= 0:
                d = dist[row_of[int(c)]]
                out[i] = np.where(cb >= 0, d[np.maximum(cb, 0)], np.inf) / v_robot_m_s
        return out

    return fn
