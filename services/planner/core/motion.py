"""How long the robot's actions take, from its declared motion limits (no simulator code).

The robot walks a path as a humanoid does: at every waypoint it first turns in place
towards the next one at ``yaw_rate_rad_s``, then walks straight at ``v_robot_m_s``; a final
heading, if given, is another turn in place. An observation turns to its heading and dwells
``capture_s`` per head pan; a verification dwells ``t_verify_s`` per head pan; a look-around
turns to each heading and dwells ``capture_s`` there. The same declared parameters
configure robot_io's backend, so for the simulator these estimates are exact up to its time
step; on a real robot the executive's learned margin corrects what they miss.

Pure functions of their arguments.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def wrap_rad(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True)
class MotionModel:
    """Declared motion limits and dwell times of the robot."""

    v_robot_m_s: float
    yaw_rate_rad_s: float
    capture_s: float
    t_verify_s: float

    def turn_s(self, from_yaw_rad: float, to_yaw_rad: float) -> float:
        """In-place turn between two headings (0 if either is not finite)."""
        if not (math.isfinite(from_yaw_rad) and math.isfinite(to_yaw_rad)):
            return 0.0
        return abs(wrap_rad(to_yaw_rad - from_yaw_rad)) / self.yaw_rate_rad_s

    def path_s(self, start_xy: Sequence[float], start_yaw_rad: float,
               path_xy: np.ndarray, end_yaw_rad: float = math.nan) -> tuple[float, float]:
        """(time, final heading) of walking ``path_xy`` (N, 2) from a pose, then turning to
        ``end_yaw_rad`` if finite. Waypoints closer than 1e-9 m are skipped, as the robot does."""
        x, y = float(start_xy[0]), float(start_xy[1])
        yaw, total = float(start_yaw_rad), 0.0
        for px, py in np.asarray(path_xy, dtype=float).reshape(-1, 2):
            dist = math.hypot(px - x, py - y)
            if dist < 1e-9:
                continue
            heading = math.atan2(py - y, px - x)
            total += self.turn_s(yaw, heading) + dist / self.v_robot_m_s
            x, y, yaw = float(px), float(py), heading
        if math.isfinite(end_yaw_rad):
            total += self.turn_s(yaw, end_yaw_rad)
            yaw = end_yaw_rad
        return total, yaw

    def first_turn_s(self, start_xy: Sequence[float], start_yaw_rad: float,
                     path_xy: np.ndarray) -> float:
        """The turn in place before the first step of ``path_xy`` (0 for an empty path)."""
        x, y = float(start_xy[0]), float(start_xy[1])
        for px, py in np.asarray(path_xy, dtype=float).reshape(-1, 2):
            if math.hypot(px - x, py - y) >= 1e-9:
                return self.turn_s(start_yaw_rad, math.atan2(py - y, px - x))
        return 0.0

    def dwell_s(self, action: str, n_pans: int) -> float:
        """Dwell of an observe/verify/look_around with ``n_pans`` head pans (>= 1 image)."""
        per = self.t_verify_s if action == "verify" else self.capture_s
        return per * max(int(n_pans), 1)

    def look_around_s(self, start_yaw_rad: float, pans_rad: Sequence[float]) -> float:
        """Turn to ``start + pan`` for each pan, dwelling ``capture_s`` at each."""
        yaw, total = float(start_yaw_rad), 0.0
        for pan in pans_rad:
            target = float(start_yaw_rad) + float(pan)
            total += self.turn_s(yaw, target) + self.capture_s
            yaw = target
        return total

    def leg_turn_allowance_s(self) -> float:
        """Expected turn at the start of a leg whose arrival heading is unknown (pi / 2)."""
        return 0.5 * math.pi / self.yaw_rate_rad_s


ENTRANCE_SWEEP_RAD = math.pi
"""What the start look-around must see: the robot enters through a wall, so the whole room
lies within +-90 deg of its inward heading (occlusions aside)."""


def look_around_pans(hfov_rad: float, sweep_rad: float = ENTRANCE_SWEEP_RAD
                     ) -> tuple[float, ...]:
    """Headings (relative to the start heading) whose images together span ``sweep_rad``.

    The fewest equally spaced headings no more than one field of view apart, the outer ones
    half a field of view inside the sweep's edges: 60 deg hfov, 180 deg -> (-60, 0, 60) deg.
    """
    if not (math.isfinite(hfov_rad) and hfov_rad > 0):
        raise ValueError(f"hfov must be positive and finite, got {hfov_rad!r}")
    half_span = max(float(sweep_rad) - hfov_rad, 0.0) / 2.0
    n = math.ceil(2.0 * half_span / hfov_rad - 1e-9) + 1
    if n == 1:
        return (0.0,)
    return tuple(round(-half_span + k * 2.0 * half_span / (n - 1), 6) for k in range(n))
