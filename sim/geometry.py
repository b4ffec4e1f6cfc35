"""Small 2-D geometry helpers shared by the scenario validator, the world and the robot.

Everything is in the map frame (metres). Rectangles are (centre, size, yaw); segments are
pairs of points. NumPy where it vectorises, Python floats for single points; no state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Point = tuple[float, float]


def polygon_area_m2(poly: Sequence[Point]) -> float:
    """Signed shoelace area: positive for a counter-clockwise polygon."""
    p = np.asarray(poly, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def point_in_polygon(pt: Point, poly: Sequence[Point]) -> bool:
    """Even-odd ray-casting test; points exactly on an edge may go either way."""
    x, y = float(pt[0]), float(pt[1])
    inside = False
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if (y1 > y) != (y2 > y):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_cross:
                inside = not inside
    return inside


def points_in_polygon(pts: np.ndarray, poly: Sequence[Point]) -> np.ndarray:
    """Vectorised even-odd test for an (N, 2) array of points."""
    pts = np.asarray(pts, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if y1 == y2:
            continue
        crosses = (y1 > y) != (y2 > y)
        x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < x_cross)
    return inside


def point_segment_distance_m(pt: Point, a: Point, b: Point) -> float:
    """Euclidean distance from a point to the segment a-b.

    In Python floats: robot_io checks every commanded path with it against every obstacle,
    where NumPy's per-call overhead on 2-vectors was 30x the arithmetic. The operations are
    those NumPy did (projection, clamp to [0, 1], sqrt of the squared norm), so the values
    are the same to the bit (``tests/sim/test_geometry.py``)."""
    px, py, ax, ay = float(pt[0]), float(pt[1]), float(a[0]), float(a[1])
    abx, aby = float(b[0]) - ax, float(b[1]) - ay
    denom = abx * abx + aby * aby
    t = 0.0
    if denom != 0.0:
        t = min(max(((px - ax) * abx + (py - ay) * aby) / denom, 0.0), 1.0)
    dx, dy = px - (ax + t * abx), py - (ay + t * aby)
    return math.sqrt(dx * dx + dy * dy)


def segment_distance_m(a: Point, b: Point, c: Point, d: Point) -> float:
    """Minimum distance between segments a-b and c-d (0 if they cross)."""
    if segments_intersect(a, b, c, d):
        return 0.0
    return min(
        point_segment_distance_m(a, c, d),
        point_segment_distance_m(b, c, d),
        point_segment_distance_m(c, a, b),
        point_segment_distance_m(d, a, b),
    )


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """True if the closed segments a-b and c-d share a point."""

    def orient(p: Point, q: Point, r: Point) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    def on_seg(p: Point, q: Point, r: Point) -> bool:
        return min(p[0], r[0]) <= q[0] <= max(p[0], r[0]) and min(p[1], r[1]) <= q[1] <= max(
            p[1], r[1]
        )

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if ((o1 > 0) != (o2 > 0)) and ((o3 > 0) != (o4 > 0)) and o1 * o2 != 0 and o3 * o4 != 0:
        return True
    return (
        (o1 == 0 and on_seg(a, c, b))
        or (o2 == 0 and on_seg(a, d, b))
        or (o3 == 0 and on_seg(c, a, d))
        or (o4 == 0 and on_seg(c, b, d))
    )


def rect_corners(center: Point, size_xy: Point, yaw_rad: float) -> np.ndarray:
    """The 4 corners (CCW) of a yawed rectangle, as a (4, 2) array."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    hx, hy = size_xy[0] / 2.0, size_xy[1] / 2.0
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.asarray(center, dtype=float)


def rect_edges(corners: np.ndarray) -> list[tuple[Point, Point]]:
    """The 4 edges of a polygon given by its corners."""
    pts = [tuple(map(float, p)) for p in corners]
    return [(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]


def point_rect_distance_m(pt: Point, corners: np.ndarray) -> float:
    """Distance from a point to a rectangle (0 inside)."""
    if point_in_polygon(pt, [tuple(c) for c in corners]):
        return 0.0
    return min(point_segment_distance_m(pt, a, b) for a, b in rect_edges(corners))


def segment_rect_distance_m(a: Point, b: Point, corners: np.ndarray) -> float:
    """Distance from segment a-b to a rectangle (0 if they touch or a is inside)."""
    poly = [tuple(c) for c in corners]
    if point_in_polygon(a, poly) or point_in_polygon(b, poly):
        return 0.0
    return min(segment_distance_m(a, b, c, d) for c, d in rect_edges(corners))


def wrap_angle_rad(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)
