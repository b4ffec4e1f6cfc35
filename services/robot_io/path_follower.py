"""Pure pursuit path following and in-place turning for a unicycle robot (pure, no clock).

The ros2 backend drives a real robot by publishing velocity commands computed here from the
latest odometry. :class:`PurePursuit` steers towards a point ``lookahead_m`` further along the
path (curvature ``2 sin(alpha) / L``), slows down so that a deceleration of
``decel_fraction * a_max`` stops it at the goal (``v <= sqrt(2 a d)``), turns in place when the
path lies far off its heading, and may back up a little at the very end when it overshot.
:func:`turn_command` turns in place to a heading with the same kind of braking profile.
:class:`TwistLimiter` enforces the velocity and acceleration limits on whatever is commanded.
Poses are in the map frame; time steps are passed in by the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.bus.tf_buffer import Pose2D


def wrap_angle(a_rad: float) -> float:
    """``a_rad`` wrapped into [-pi, pi)."""
    return (a_rad + math.pi) % (2 * math.pi) - math.pi


def _require_positive(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class MotionLimits:
    """What the robot may be commanded: speeds and accelerations (absolute values)."""

    v_max_m_s: float = 0.3
    w_max_rad_s: float = 1.0
    a_max_m_s2: float = 0.5
    alpha_max_rad_s2: float = 2.0

    def __post_init__(self) -> None:
        _require_positive(self, ("v_max_m_s", "w_max_rad_s", "a_max_m_s2", "alpha_max_rad_s2"))


@dataclass(frozen=True)
class FollowerParams:
    """Tuning of the path follower and of in-place turns."""

    lookahead_m: float = 0.35
    goal_tol_m: float = 0.05
    yaw_tol_rad: float = 0.05
    turn_in_place_rad: float = 0.8  # turn on the spot when the lookahead point is further off
    v_min_m_s: float = 0.03  # creep speed so that the last centimetres are covered
    w_min_rad_s: float = 0.08  # creep yaw rate of in-place turns
    k_turn_per_s: float = 2.5  # proportional gain of in-place turns
    reverse_max_m: float = 0.3  # back up (instead of turning round) when this close past the goal
    decel_fraction: float = 0.8  # brake profile uses this fraction of the acceleration limit

    def __post_init__(self) -> None:
        _require_positive(
            self,
            (
                "lookahead_m",
                "goal_tol_m",
                "yaw_tol_rad",
                "turn_in_place_rad",
                "v_min_m_s",
                "w_min_rad_s",
                "k_turn_per_s",
                "reverse_max_m",
                "decel_fraction",
            ),
        )


@dataclass(frozen=True)
class Twist2D:
    """A unicycle velocity command: forward speed and yaw rate."""

    v_m_s: float = 0.0
    w_rad_s: float = 0.0

    @property
    def is_zero(self) -> bool:
        return self.v_m_s == 0.0 and self.w_rad_s == 0.0


ZERO = Twist2D()


def _turn_rate(err_rad: float, params: FollowerParams, limits: MotionLimits) -> float:
    """Yaw rate of an in-place turn with ``err_rad`` left to go (brakes to stop on target)."""
    mag = min(
        limits.w_max_rad_s,
        params.k_turn_per_s * abs(err_rad),
        math.sqrt(2.0 * params.decel_fraction * limits.alpha_max_rad_s2 * abs(err_rad)),
    )
    return math.copysign(max(mag, params.w_min_rad_s), err_rad)


def turn_command(
    yaw_rad: float, target_yaw_rad: float, params: FollowerParams, limits: MotionLimits
) -> tuple[Twist2D, bool]:
    """The command turning on the spot from ``yaw_rad`` to ``target_yaw_rad``; True once there."""
    err = wrap_angle(target_yaw_rad - yaw_rad)
    if abs(err) <= params.yaw_tol_rad:
        return ZERO, True
    return Twist2D(0.0, _turn_rate(err, params, limits)), False


class PurePursuit:
    """Follows a polyline of waypoints to its last point (see the module docstring).

    ``path_xy_m`` should start at the robot's position; progress along the path only moves
    forward, so a path that comes back near itself is still followed in order.
    """

    def __init__(self, path_xy_m: np.ndarray, params: FollowerParams, limits: MotionLimits) -> None:
        path = np.asarray(path_xy_m, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1:
            raise ValueError(f"path must be (N>=1, 2), got shape {path.shape}")
        if not np.all(np.isfinite(path)):
            raise ValueError("path has non-finite points")
        # drop repeated points (zero-length segments have no direction)
        keep = np.ones(len(path), dtype=bool)
        keep[1:] = np.any(np.abs(np.diff(path, axis=0)) > 1e-9, axis=1)
        path = path[keep]
        if len(path) == 1:
            path = np.vstack([path, path])  # a single point: a degenerate segment to the goal
        self.path = path
        self.params = params
        self.limits = limits
        seg = np.diff(path, axis=0)
        self._seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self._seg = 0  # index of the segment being followed
        self._s_m = 0.0  # arc length of the robot's projection onto the path

    @property
    def goal(self) -> np.ndarray:
        return self.path[-1]

    @property
    def length_m(self) -> float:
        return float(self._cum[-1])

    def _project(self, x: float, y: float) -> None:
        """Advance the followed segment to the closest point of the path ahead."""
        best_d2, best_seg, best_s = math.inf, self._seg, self._s_m
        last = len(self._seg_len) - 1
        # look a few segments ahead only: a path passing near itself is not short-cut
        for i in range(self._seg, min(self._seg + 4, last + 1)):
            a, length = self.path[i], self._seg_len[i]
            if length < 1e-12:
                t = 0.0
            else:
                d = (self.path[i + 1] - a) / length
                t = float(np.clip((x - a[0]) * d[0] + (y - a[1]) * d[1], 0.0, length))
                a = a + t * d
            d2 = (x - a[0]) ** 2 + (y - a[1]) ** 2
            if d2 < best_d2 - 1e-12:
                best_d2, best_seg, best_s = d2, i, self._cum[i] + t
        if best_s >= self._s_m:
            self._seg, self._s_m = best_seg, best_s

    def _point_at(self, s_m: float) -> np.ndarray:
        """The path point at arc length ``s_m`` (clamped to the ends)."""
        if s_m >= self._cum[-1]:
            return self.path[-1]
        i = int(np.searchsorted(self._cum, s_m, side="right") - 1)
        i = min(max(i, 0), len(self._seg_len) - 1)
        length = self._seg_len[i]
        t = 0.0 if length < 1e-12 else (s_m - self._cum[i]) / length
        return self.path[i] + t * (self.path[i + 1] - self.path[i])

    def remaining_m(self) -> float:
        """Path length left from the robot's projection to the goal."""
        return float(self._cum[-1] - self._s_m)

    def goal_distance_m(self, pose: Pose2D) -> float:
        return math.hypot(self.goal[0] - pose.x_m, self.goal[1] - pose.y_m)

    def at_goal(self, pose: Pose2D) -> bool:
        """Within the goal tolerance (and on the last segment)."""
        self._project(pose.x_m, pose.y_m)
        on_last = (
            self._seg >= len(self._seg_len) - 1 or self.remaining_m() <= self.params.goal_tol_m
        )
        return on_last and self.goal_distance_m(pose) <= self.params.goal_tol_m

    def command(self, pose: Pose2D) -> tuple[Twist2D, bool]:
        """The velocity command at ``pose``, and whether the goal is reached (command zero)."""
        p, lim = self.params, self.limits
        if not all(math.isfinite(v) for v in (pose.x_m, pose.y_m, pose.yaw_rad)):
            raise ValueError(f"non-finite pose {pose}")
        if self.at_goal(pose):
            return ZERO, True
        d_goal = self.goal_distance_m(pose)
        remaining = max(self.remaining_m(), d_goal)
        final = self.remaining_m() <= p.lookahead_m
        target = self.goal if final else self._point_at(self._s_m + p.lookahead_m)
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        dx, dy = target[0] - pose.x_m, target[1] - pose.y_m
        fx, fy = c * dx + s * dy, -s * dx + c * dy  # target in the robot frame
        ld = math.hypot(fx, fy)
        if ld < 1e-9:
            return ZERO, True
        alpha = math.atan2(fy, fx)
        brake = 2.0 * p.decel_fraction * lim.a_max_m_s2 * max(remaining - 0.5 * p.goal_tol_m, 0.0)
        speed = min(lim.v_max_m_s, math.sqrt(brake))
        speed = max(speed, p.v_min_m_s)
        near_end = final and d_goal <= p.reverse_max_m
        if near_end and abs(alpha) > math.pi / 2:
            # just past the goal: back up along the line instead of turning round
            alpha_back = wrap_angle(alpha - math.pi)
            w = 2.0 * speed * math.sin(alpha_back) / ld
            return self._clip(Twist2D(-speed, w)), False
        if abs(alpha) > p.turn_in_place_rad:
            return Twist2D(0.0, _turn_rate(alpha, p, lim)), False
        w = 2.0 * speed * math.sin(alpha) / ld
        return self._clip(Twist2D(speed, w)), False

    def _clip(self, cmd: Twist2D) -> Twist2D:
        """Keep the curvature, scale both speeds so the yaw rate is within its limit."""
        w_max = self.limits.w_max_rad_s
        if abs(cmd.w_rad_s) <= w_max:
            return cmd
        scale = w_max / abs(cmd.w_rad_s)
        return Twist2D(cmd.v_m_s * scale, math.copysign(w_max, cmd.w_rad_s))


class TwistLimiter:
    """Clips commands to the speed limits and their changes to the acceleration limits."""

    def __init__(self, limits: MotionLimits) -> None:
        self.limits = limits
        self.last = ZERO

    def reset(self, twist: Twist2D = ZERO) -> None:
        """Forget the previous command (after a halt, the robot is at rest)."""
        self.last = twist

    def apply(self, target: Twist2D, dt_s: float) -> Twist2D:
        """The command closest to ``target`` reachable from the previous one in ``dt_s``."""
        lim = self.limits
        if not (math.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        if not (math.isfinite(target.v_m_s) and math.isfinite(target.w_rad_s)):
            raise ValueError(f"non-finite command {target}")
        v = float(np.clip(target.v_m_s, -lim.v_max_m_s, lim.v_max_m_s))
        w = float(np.clip(target.w_rad_s, -lim.w_max_rad_s, lim.w_max_rad_s))
        dv, dw = lim.a_max_m_s2 * dt_s, lim.alpha_max_rad_s2 * dt_s
        v = float(np.clip(v, self.last.v_m_s - dv, self.last.v_m_s + dv))
        w = float(np.clip(w, self.last.w_rad_s - dw, self.last.w_rad_s + dw))
        self.last = Twist2D(v, w)
        return self.last
