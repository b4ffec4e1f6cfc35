"""Analytic 2-D worlds of line segments, for tests and benchmarks (no simulator needed).

A world is a room polygon (inner wall faces) plus convex obstacle polygons (partitions,
furniture). Laser scans are ray-cast exactly against the segments with numpy; the ground truth
occupancy and the set of cells visible from given poses are computed the same way, independently
of the mapper's grid traversal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .grid_map import GridGeometry, OccupancyMap
from .room import as_polygon, points_in_polygon, polygon_mask


def box_polygon(center_m: Sequence[float], size_m: Sequence[float],
                yaw_rad: float = 0.0) -> np.ndarray:
    """Corners (4, 2), counter-clockwise, of a rectangle of size ``(sx, sy)`` rotated by yaw."""
    hx, hy = 0.5 * size_m[0], 0.5 * size_m[1]
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.asarray(center_m, dtype=np.float64)


def wall_polygon(from_m: Sequence[float], to_m: Sequence[float],
                 thickness_m: float) -> np.ndarray:
    """A straight wall of given thickness centred on the segment ``from -> to``."""
    a = np.asarray(from_m, dtype=np.float64)
    b = np.asarray(to_m, dtype=np.float64)
    d = b - a
    length = float(np.hypot(*d))
    centre = 0.5 * (a + b)
    return box_polygon(centre, (length, thickness_m), math.atan2(d[1], d[0]))


def _edges(poly: np.ndarray) -> np.ndarray:
    return np.hstack([poly, np.roll(poly, -1, axis=0)])


@dataclass(frozen=True)
class SegmentWorld:
    """Room polygon (inner faces of the outer walls) + convex obstacles inside it."""

    room_polygon_m: np.ndarray
    obstacles: tuple[np.ndarray, ...] = ()
    wall_thickness_m: float = 0.1
    segments: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        room = as_polygon(self.room_polygon_m)
        obs = tuple(as_polygon(o) for o in self.obstacles)
        object.__setattr__(self, "room_polygon_m", room)
        object.__setattr__(self, "obstacles", obs)
        segs = [_edges(room)] + [_edges(o) for o in obs]
        object.__setattr__(self, "segments", np.vstack(segs))

    def cast(self, x_m: float, y_m: float, angles_rad: np.ndarray) -> np.ndarray:
        """Exact range to the first segment along each beam (inf where nothing is hit)."""
        ang = np.asarray(angles_rad, dtype=np.float64)
        dx, dy = np.cos(ang)[:, None], np.sin(ang)[:, None]
        p = self.segments[None, :, 0:2]
        e = self.segments[None, :, 2:4] - self.segments[None, :, 0:2]
        wx, wy = p[..., 0] - x_m, p[..., 1] - y_m
        denom = dx * e[..., 1] - dy * e[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * e[..., 1] - wy * e[..., 0]) / denom
            u = (wx * dy - wy * dx) / denom
        ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
        return np.where(ok, t, np.inf).min(axis=1)

    def scan(self, x_m: float, y_m: float, yaw_rad: float, rng: np.random.Generator | None,
             n_beams: int = 1081, fov_rad: float = math.radians(270.0),
             range_max_m: float = 10.0, noise_sigma_m: float = 0.01) -> dict[str, object]:
        """A LaserScan-like dict (ranges, angle_min/increment/max, range limits); +inf = none."""
        inc = fov_rad / (n_beams - 1)
        angle_min = -0.5 * fov_rad
        rel = angle_min + np.arange(n_beams) * inc
        r = self.cast(x_m, y_m, yaw_rad + rel)
        if rng is not None and noise_sigma_m > 0.0:
            r = r + rng.normal(0.0, noise_sigma_m, size=r.shape)
        r = np.where(r >= range_max_m, np.inf, r)
        return {"ranges_m": r, "angle_min_rad": angle_min, "angle_increment_rad": inc,
                "angle_max_rad": angle_min + (n_beams - 1) * inc, "range_min_m": 0.1,
                "range_max_m": range_max_m}

    def _in_obstacle(self, pts: np.ndarray) -> np.ndarray:
        out = np.zeros(pts.shape[0], dtype=bool)
        for o in self.obstacles:
            out |= points_in_polygon(pts, o)
        return out

    def ground_truth(self, geometry: GridGeometry) -> tuple[np.ndarray, np.ndarray]:
        """``(free, occupied)`` masks by cell centre: free = in the room and in no obstacle;
        occupied = in an obstacle, or outside the room within the outer wall thickness."""
        xs, ys = geometry.centre_grids()
        pts = np.column_stack([xs.ravel(), ys.ravel()])
        in_room = polygon_mask(geometry, self.room_polygon_m).ravel()
        in_obs = self._in_obstacle(pts)
        d_wall = _distance_to_segments(pts, _edges(self.room_polygon_m))
        occupied = in_obs | (~in_room & (d_wall <= self.wall_thickness_m))
        free = in_room & ~in_obs
        return free.reshape(geometry.shape), occupied.reshape(geometry.shape)

    def ground_truth_map(self, geometry: GridGeometry) -> OccupancyMap:
        """Ground truth as an OccupancyMap: 0 free, 100 occupied, -1 elsewhere."""
        free, occ = self.ground_truth(geometry)
        data = np.full(geometry.shape, -1, dtype=np.int8)
        data[free] = 0
        data[occ] = 100
        return OccupancyMap(geometry, data)

    def visible(self, geometry: GridGeometry, poses: Sequence[Sequence[float]],
                fov_rad: float = math.radians(270.0), range_max_m: float = 10.0) -> np.ndarray:
        """Cells whose centre is in line of sight of a sensor at any ``(x, y, yaw)`` pose."""
        xs, ys = geometry.centre_grids()
        pts = np.column_stack([xs.ravel(), ys.ravel()])
        seen = np.zeros(pts.shape[0], dtype=bool)
        for x, y, yaw in poses:
            vx, vy = pts[:, 0] - x, pts[:, 1] - y
            dist = np.hypot(vx, vy)
            rel = np.angle(np.exp(1j * (np.arctan2(vy, vx) - yaw)))
            cand = (dist <= range_max_m) & (np.abs(rel) <= 0.5 * fov_rad) & ~seen
            idx = np.flatnonzero(cand)
            blocked = _segments_block(x, y, pts[idx], self.segments)
            seen[idx[~blocked]] = True
        return seen.reshape(geometry.shape)


def _distance_to_segments(pts: np.ndarray, segs: np.ndarray) -> np.ndarray:
    a = segs[None, :, 0:2]
    e = segs[None, :, 2:4] - a
    w = pts[:, None, :] - a
    t = np.clip(np.sum(w * e, axis=2) / np.maximum(np.sum(e * e, axis=2), 1e-18), 0.0, 1.0)
    d = w - t[..., None] * e
    return np.sqrt(np.sum(d * d, axis=2)).min(axis=1)


def _segments_block(x: float, y: float, targets: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """For each target, whether the open segment (x, y) -> target crosses any world segment."""
    if targets.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    blocked = np.zeros(targets.shape[0], dtype=bool)
    dx = targets[:, 0:1] - x
    dy = targets[:, 1:2] - y
    for chunk in np.array_split(np.arange(segs.shape[0]), max(1, segs.shape[0] // 8)):
        s = segs[chunk]
        ex = (s[:, 2] - s[:, 0])[None, :]
        ey = (s[:, 3] - s[:, 1])[None, :]
        wx = (s[:, 0] - x)[None, :]
        wy = (s[:, 1] - y)[None, :]
        denom = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex) / denom
            u = (wx * dy - wy * dx) / denom
        hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (t < 1.0 - 1e-9) & (u >= 0.0) & (u <= 1.0)
        blocked |= hit.any(axis=1)
    return blocked


# --------------------------------------------------------------------------- Fig. 10 replica
FIG10_ROOM_M = ((0.0, 0.0), (7.0, 0.0), (7.0, 5.5), (0.0, 5.5))

FIG10_OUTSIDE_POSES = (
    (0.6, 2.75, 0.0), (0.6, 2.75, math.pi), (1.5, 1.2, 0.8), (1.5, 4.3, -0.8),
    (2.0, 4.9, 0.0), (3.6, 4.9, math.pi), (2.8, 2.6, 1.6), (2.8, 2.6, -1.6),
    (3.3, 0.25, 0.0), (4.35, 0.25, 0.0), (5.4, 0.25, math.pi), (3.9, 1.6, -1.6),
    (4.8, 1.7, -1.6), (5.0, 2.5, 0.5), (5.5, 1.0, 1.2), (6.5, 0.6, 2.4),
)
"""Scripted scan poses (x, y, yaw) that never look into the closet (all at x < 5.9 m or facing
away from its doorway) but see the rest of the room, every table face included."""

FIG10_INSIDE_POSES = (
    (6.5, 2.5, 1.57), (6.5, 4.9, -1.57), (6.5, 4.9, math.pi), (5.0, 4.3, 0.0),
    (5.0, 4.3, math.pi), (4.6, 3.5, 1.57), (5.4, 5.1, -1.57),
)
"""Poses in the corridor and inside the closet: with the outside poses, every area is seen."""


def paper_fig10_world() -> SegmentWorld:
    """Analytic replica of ``sim/scenarios/paper_fig10.toml``: 7.0 x 5.5 m room, three 0.6 m
    tables, a closet (partitions W1-W3) in the far-left corner whose doorway faces +x."""
    return SegmentWorld(FIG10_ROOM_M, (
        wall_polygon((4.1, 3.1), (4.1, 5.5), 0.1),
        wall_polygon((4.05, 3.1), (5.95, 3.1), 0.1),
        wall_polygon((5.9, 3.1), (5.9, 4.3), 0.1),
        box_polygon((2.8, 4.9), (0.6, 0.6)),
        box_polygon((3.9, 0.7), (0.6, 0.6)),
        box_polygon((4.8, 0.8), (0.6, 0.6)),
    ))
