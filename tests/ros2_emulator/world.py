"""The emulated robot's world: a rectangular room with one box, a unicycle, a LRF, a camera.

Pure and analytic, so tests can compare what robot_io republishes with exact values: rays are
cast against the room's four walls and the box (slab method), the unicycle integrates exact
arcs, and the camera is a column ray-caster (walls 2 m high with stripes along them, a box,
a floor), 160x120 by default, with depth along the optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WALL_HEIGHT_M = 2.0
# colours (RGB) of the walls x=0, x=W, y=0, y=H, the box, the floor
SURFACE_RGB = np.array(
    [[200, 80, 80], [80, 200, 80], [80, 80, 200], [200, 200, 80], [230, 120, 20], [110, 110, 110]],
    dtype=np.uint8,
)
BOX, FLOOR = 4, 5


@dataclass(frozen=True)
class Room:
    """The room [0, W] x [0, H] and an axis-aligned box (centre, size, height)."""

    width_m: float = 6.0
    depth_m: float = 4.0
    box_center_m: tuple[float, float] = (4.0, 2.5)
    box_size_m: tuple[float, float] = (0.8, 0.6)
    box_height_m: float = 0.8

    @property
    def box_bounds(self) -> tuple[float, float, float, float]:
        (cx, cy), (sx, sy) = self.box_center_m, self.box_size_m
        return cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2

    def polygon(self) -> list[tuple[float, float]]:
        """The inner wall outline (counter-clockwise)."""
        return [(0.0, 0.0), (self.width_m, 0.0), (self.width_m, self.depth_m), (0.0, self.depth_m)]

    def blocked(self, x_m: float, y_m: float, radius_m: float) -> bool:
        """Whether a disc of ``radius_m`` at (x, y) overlaps a wall or the box."""
        if not (radius_m <= x_m <= self.width_m - radius_m):
            return True
        if not (radius_m <= y_m <= self.depth_m - radius_m):
            return True
        x0, x1, y0, y1 = self.box_bounds
        dx = max(x0 - x_m, 0.0, x_m - x1)
        dy = max(y0 - y_m, 0.0, y_m - y1)
        return dx * dx + dy * dy < radius_m * radius_m


def _wall_hits(room: Room, x: float, y: float, c: np.ndarray, s: np.ndarray):
    """Distance to and id of the wall each ray (direction c, s) leaves the room through."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (room.width_m - x) / c, np.where(c < 0, -x / c, np.inf))
        ty = np.where(s > 0, (room.depth_m - y) / s, np.where(s < 0, -y / s, np.inf))
    wall_x = np.where(c > 0, 1, 0)
    wall_y = np.where(s > 0, 3, 2)
    t = np.minimum(tx, ty)
    ids = np.where(tx <= ty, wall_x, wall_y)
    return t, ids


def _box_hits(room: Room, x: float, y: float, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Distance to the box along each ray (inf where it misses)."""
    x0, x1, y0, y1 = room.box_bounds
    with np.errstate(divide="ignore", invalid="ignore"):
        ax, bx = (x0 - x) / c, (x1 - x) / c
        ay, by = (y0 - y) / s, (y1 - y) / s
    ax = np.where(c == 0, np.where((x0 <= x) & (x <= x1), -np.inf, np.inf), ax)
    bx = np.where(c == 0, np.where((x0 <= x) & (x <= x1), np.inf, np.inf), bx)
    ay = np.where(s == 0, np.where((y0 <= y) & (y <= y1), -np.inf, np.inf), ay)
    by = np.where(s == 0, np.where((y0 <= y) & (y <= y1), np.inf, np.inf), by)
    t_in = np.maximum(np.minimum(ax, bx), np.minimum(ay, by))
    t_out = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
    hit = (t_out >= t_in) & (t_in > 0)
    return np.where(hit, t_in, np.inf)


def cast(
    room: Room, x_m: float, y_m: float, angles_rad: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(distance, surface id) along each world-frame ray from (x, y)."""
    a = np.asarray(angles_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    c = np.where(np.abs(c) < 1e-12, 0.0, c)
    s = np.where(np.abs(s) < 1e-12, 0.0, s)
    t_wall, ids = _wall_hits(room, x_m, y_m, c, s)
    t_box = _box_hits(room, x_m, y_m, c, s)
    box = t_box < t_wall
    return np.where(box, t_box, t_wall), np.where(box, BOX, ids)


def scan(room: Room, pose: tuple[float, float, float], angle_min_rad: float,
         increment_rad: float, beams: int, range_max_m: float) -> np.ndarray:
    """LaserScan ranges (float32) from a laser at ``pose``; beyond ``range_max_m`` is +inf."""
    x, y, yaw = pose
    angles = yaw + angle_min_rad + increment_rad * np.arange(beams)
    t, _ = cast(room, x, y, angles)
    out = t.astype(np.float32)
    out[t > range_max_m] = np.inf
    return out


def unicycle_step(pose: tuple[float, float, float], v_m_s: float, w_rad_s: float,
                  dt_s: float) -> tuple[float, float, float]:
    """Exact integration of a constant (v, w) over ``dt_s``."""
    x, y, th = pose
    if abs(w_rad_s) < 1e-9:
        return x + v_m_s * dt_s * math.cos(th), y + v_m_s * dt_s * math.sin(th), th
    th2 = th + w_rad_s * dt_s
    r = v_m_s / w_rad_s
    x2 = x + r * (math.sin(th2) - math.sin(th))
    y2 = y - r * (math.cos(th2) - math.cos(th))
    return x2, y2, (th2 + math.pi) % (2 * math.pi) - math.pi


def render(room: Room, pose: tuple[float, float, float], width_px: int = 160,
           height_px: int = 120, hfov_rad: float = math.radians(60.0),
           camera_z_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(HxWx3 uint8 RGB, HxW float32 depth in m, NaN above the walls) of the camera at pose."""
    x, y, yaw = pose
    f = width_px / 2 / math.tan(hfov_rad / 2)
    cx, cy = width_px / 2, height_px / 2
    u = np.arange(width_px) + 0.5
    offsets = np.arctan((cx - u) / f)  # column angle, left positive
    angles = yaw + offsets
    c, s = np.cos(angles), np.sin(angles)
    t_wall, wall_ids = _wall_hits(room, x, y, c, s)
    t_box = _box_hits(room, x, y, c, s)
    cos_off = np.cos(offsets)
    z_wall, z_box = t_wall * cos_off, t_box * cos_off  # depth along the optical axis
    v = np.arange(height_px)[:, None] + 0.5
    slope = (cy - v) / f  # height gained per metre of depth, per row
    h_wall = camera_z_m + slope * z_wall[None, :]
    h_box = camera_z_m + slope * z_box[None, :]
    surface = np.full((height_px, width_px), -1, dtype=int)
    depth = np.full((height_px, width_px), np.nan, dtype=np.float32)
    on_wall = (h_wall >= 0) & (h_wall <= WALL_HEIGHT_M)
    surface[on_wall] = np.broadcast_to(wall_ids, surface.shape)[on_wall]
    depth[on_wall] = np.broadcast_to(z_wall, depth.shape)[on_wall]
    floor = h_wall < 0
    with np.errstate(divide="ignore"):
        z_floor = np.broadcast_to(camera_z_m / -slope, depth.shape)
    surface[floor] = FLOOR
    depth[floor] = z_floor[floor]
    on_box = np.isfinite(z_box)[None, :] & (h_box >= 0) & (h_box <= room.box_height_m)
    surface[on_box] = BOX
    depth[on_box] = np.broadcast_to(z_box, depth.shape)[on_box]
    rgb = np.zeros((height_px, width_px, 3), dtype=np.uint8)
    known = surface >= 0
    rgb[known] = SURFACE_RGB[surface[known]]
    # stripes every 0.5 m along the walls, so that turning changes the picture
    hx = x + t_wall * c
    hy = y + t_wall * s
    along = np.where(wall_ids < 2, hy, hx)
    stripe = (np.floor(along / 0.5).astype(int) % 2 == 0)[None, :] & on_wall & ~on_box
    rgb[stripe] = (rgb[stripe] * 0.6).astype(np.uint8)
    return rgb, depth
