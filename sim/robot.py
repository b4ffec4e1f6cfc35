"""The simulated humanoid: kinematic motion along a path in sim time, plus its sensors.

:class:`SimRobot` is the API the `robot_io` PyBullet backend wraps::

    with World(load_scenario("paper_fig10")) as world:
        robot = SimRobot(world, np.random.default_rng(7))
        reason = robot.plan_check([(3.0, 2.75)])           # None if the path is free
        for state in robot.step_along([(3.0, 2.75)]):      # one state per fixed step
            if state.t_s >= next_scan_s: ranges = robot.scan()
        rgb, depth_m = robot.render(pan_rad=0.5)

Motion model: for each waypoint the robot first turns in place towards it at
``yaw_rate_rad_s``, then walks straight at ``v_robot_m_s``; it advances its own
:class:`SimClock` by exactly the step duration (``dt_s``, the last step of a segment is
shorter), so walking D metres takes D / v sim seconds and the robot ends exactly on the
waypoint. No wall clock is read anywhere. Stopping = ceasing to iterate: the robot stays where
the last yielded state put it.

Safety: a path is checked before any motion (:meth:`SimRobot.plan_check`): finite
waypoints inside the room, no segment leaving the room outline, a swept disc of
``check_radius_m`` (default: ``RobotSpec.refuse_radius_m``, the planner's inflation minus
the declared clearance margin; the humanoid itself is ~0.22 m wide) clear of every wall,
piece of furniture and box, and a bundle of PyBullet rays along the sweep hitting nothing.
A refused path raises :class:`PathRefused` (with the reason) and the robot does not move.

Random numbers: the Generator passed in is split (``rng.spawn``) into independent streams
for LRF noise, depth noise and odometry drift, so e.g. rendering more frames does not change
the scans.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p
import pybullet_data

from sim import geometry as geo
from sim.sensors import CameraInfo, CameraPose, Frame, HeadCamera, Lrf, Odometry, Pose2, check_pose
from sim.world import ROBOT_COLLISION_GROUP, SENSOR_RAY_MASK, World

HUMANOID_URDF = "humanoid/humanoid.urdf"
HUMANOID_HEIGHT_UNITS = 6.48  # feet to head top of pybullet_data's humanoid, unscaled
HUMANOID_FOOT_UNITS = 3.53  # root to sole, unscaled
ROBOT_HEIGHT_M = 1.5
_KNEES = (10, 13)  # right_knee, left_knee (revolute)
_ELBOWS = (4, 7)
_STRIDE_M = 0.6


def _flush_c_stdio() -> None:
    """fflush(NULL): push C-level buffered output (PyBullet's printf) to its fd now."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no libc symbol table (unusual platform): best effort
        pass


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """Send file descriptor 1 to /dev/null for the block, restoring it in ``finally``.

    PyBullet's URDF loader prints ``b3Warning ... urdfdom: no axis element for Joint`` lines
    for the humanoid from C, which ``contextlib.redirect_stdout`` cannot catch. Both Python's
    and C's buffers are flushed before each switch, so no earlier output is swallowed and no
    warning leaks out after the descriptor is restored (stdout to a pipe is fully buffered).
    """
    sys.stdout.flush()
    _flush_c_stdio()
    saved_fd = os.dup(1)
    try:
        devnull_fd = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull_fd, 1)
        finally:
            os.close(devnull_fd)
        yield
    finally:
        _flush_c_stdio()
        os.dup2(saved_fd, 1)
        os.close(saved_fd)


class PathRefused(ValueError):
    """A commanded path was refused; ``reason`` says why. The robot did not move."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class SimClock:
    """Simulation time in seconds, advanced explicitly (never reads the wall clock)."""

    def __init__(self, t0_s: float = 0.0) -> None:
        if not math.isfinite(t0_s) or t0_s < 0:
            raise ValueError(f"t0_s must be finite and >= 0, got {t0_s}")
        self._t_s = float(t0_s)

    @property
    def now_s(self) -> float:
        """Current sim time."""
        return self._t_s

    def advance(self, dt_s: float) -> float:
        """Advance by dt_s (finite, >= 0) and return the new time."""
        if not math.isfinite(dt_s) or dt_s < 0:
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        self._t_s += float(dt_s)
        return self._t_s


@dataclass(frozen=True)
class RobotState:
    """The robot after a step: sim time, true pose, odometry pose, head pan, progress."""

    t_s: float
    pose: Pose2
    odom_pose: Pose2
    pan_rad: float
    moving: bool
    waypoint_index: int
    distance_m: float  # travelled since the command started


class SimRobot:
    """A kinematic humanoid in a World, with LRF, head camera, odometry and a sim clock."""

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        *,
        dt_s: float = 0.1,
        gait: bool = True,
        check_radius_m: float | None = None,
        start_pose: Pose2 | None = None,
        clock: SimClock | None = None,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        if not math.isfinite(dt_s) or dt_s <= 0:
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        self.world = world
        self.client = world.client
        spec = world.scenario.robot
        self.spec = spec
        self.dt_s = float(dt_s)
        self.gait = gait
        self.check_radius_m = (
            spec.refuse_radius_m if check_radius_m is None else float(check_radius_m)
        )
        self.clock = clock if clock is not None else SimClock()
        rng_lrf, rng_depth, rng_odom = rng.spawn(3)
        self._rng_lrf, self._rng_depth = rng_lrf, rng_depth
        sensors = world.scenario.sensors
        self.lrf = Lrf(sensors.lrf, self.client)
        # the boxes are drawn at full size in every frame (levels of detail: HeadCamera)
        self.camera = HeadCamera(sensors.camera, self.client,
                                 tuple(o.body_id for o in world.object_poses()))
        start = (spec.start_m[0], spec.start_m[1], spec.start_yaw_rad)
        self.pose: Pose2 = check_pose(start if start_pose is None else start_pose)
        self.odometry = Odometry(sensors.odometry, self.pose, rng_odom)
        self.pan_rad = 0.0
        self._distance_m = 0.0
        self._scale = ROBOT_HEIGHT_M / HUMANOID_HEIGHT_UNITS
        with _c_stdout_silenced():  # the humanoid's URDF makes the loader print 8 warnings
            self.body_id = p.loadURDF(
                str(pybullet_data.getDataPath() + "/" + HUMANOID_URDF),
                basePosition=[0, 0, 0],
                useFixedBase=True,
                globalScaling=self._scale,
                physicsClientId=self.client,
            )
        for link in range(-1, p.getNumJoints(self.body_id, physicsClientId=self.client)):
            p.setCollisionFilterGroupMask(self.body_id, link, ROBOT_COLLISION_GROUP, 0,
                                          physicsClientId=self.client)
        self._place_body()

    # -- state ----------------------------------------------------------------------------

    @property
    def odom_pose(self) -> Pose2:
        """Pose as dead-reckoned by the odometry."""
        return self.odometry.pose

    def state(self, moving: bool = False, waypoint_index: int = -1) -> RobotState:
        """A snapshot of the robot now."""
        return RobotState(self.clock.now_s, self.pose, self.odometry.pose, self.pan_rad,
                          moving, waypoint_index, self._distance_m)

    def set_pan(self, pan_rad: float) -> None:
        """Turn the head (instantaneous), clamped to +-pi; ValueError on NaN/inf."""
        if not math.isfinite(pan_rad):
            raise ValueError(f"pan_rad must be finite, got {pan_rad}")
        self.pan_rad = float(np.clip(pan_rad, -math.pi, math.pi))

    # -- path checking --------------------------------------------------------------------

    def pose_problem(self, xy: Sequence[float]) -> str | None:
        """None if the robot may stand at xy (inside the room, check radius clear), else why."""
        try:
            x, y = (float(v) for v in xy)
        except (TypeError, ValueError):
            return f"not an (x, y) point: {xy!r}"
        if not (math.isfinite(x) and math.isfinite(y)):
            return f"not finite: {xy!r}"
        if not geo.point_in_polygon((x, y), self.world.room_polygon_m):
            return f"({x:.3f}, {y:.3f}) is outside the room"
        for o in self.world.obstacles:
            if o.z_min_m < ROBOT_HEIGHT_M:
                c = geo.point_rect_distance_m((x, y), o.corners_m)
                if c < self.check_radius_m:
                    return f"({x:.3f}, {y:.3f}) is {c:.3f} m from {o.name}"
        return None

    def plan_check(self, path: Sequence[Sequence[float]]) -> str | None:
        """None if the robot can walk the path from its pose, else the reason it cannot."""
        try:
            pts = np.asarray(path, dtype=float)
        except (TypeError, ValueError):
            return f"path is not a list of (x, y) points: {path!r}"
        if pts.size == 0:
            return "path is empty"
        if pts.ndim != 2 or pts.shape[1] != 2:
            return f"path must have shape (N, 2), got {pts.shape}"
        if not np.all(np.isfinite(pts)):
            k = int(np.argmax(~np.all(np.isfinite(pts), axis=1)))
            return f"waypoint {k} is not finite: {pts[k].tolist()}"
        outline = self.world.room_polygon_m
        for k, q in enumerate(pts):
            if not geo.point_in_polygon((q[0], q[1]), outline):
                return f"waypoint {k} {q.round(3).tolist()} is outside the room"
        seq = np.vstack([np.asarray(self.pose[:2]), pts])
        n = len(outline)
        obstacles = [o for o in self.world.obstacles if o.z_min_m < ROBOT_HEIGHT_M]
        r = self.check_radius_m
        for k in range(len(pts)):
            a, b = (float(seq[k][0]), float(seq[k][1])), (float(seq[k + 1][0]),
                                                         float(seq[k + 1][1]))
            for e in range(n):
                if geo.segments_intersect(a, b, outline[e], outline[(e + 1) % n]):
                    return f"segment to waypoint {k} crosses the room outline"
            for o in obstacles:
                c = geo.segment_rect_distance_m(a, b, o.corners_m)
                if c < r:
                    here = geo.point_rect_distance_m(a, o.corners_m)
                    if not (k == 0 and here < r and c >= here - 1e-9 and
                            geo.point_rect_distance_m(b, o.corners_m) >= here):
                        return (f"segment to waypoint {k} {np.round(b, 3).tolist()} passes "
                                f"{c:.3f} m from {o.name} (needs {r:.3f} m)")
            hit = self._sweep_rays(a, b)
            if hit is not None:
                return f"segment to waypoint {k} {np.round(b, 3).tolist()} is blocked ({hit})"
        return None

    def _sweep_rays(self, a: tuple[float, float], b: tuple[float, float]) -> str | None:
        """Cast rays along the swept disc (3 lateral offsets x 4 heights); name a hit."""
        d = np.subtract(b, a)
        length = float(np.hypot(*d))
        if length < 1e-9:
            return None
        u = d / length
        nrm = np.array([-u[1], u[0]])
        starts, ends = [], []
        r = self.check_radius_m
        for off in (-0.9 * r, 0.0, 0.9 * r):
            ahead = 0.95 * math.sqrt(r * r - off * off)  # to the disc's edge at b, not beyond
            for z in (0.05, 0.3, 0.75, 1.2):
                s = np.asarray(a) + nrm * off
                e = np.asarray(b) + nrm * off + u * ahead
                starts.append([s[0], s[1], z])
                ends.append([e[0], e[1], z])
        hits = p.rayTestBatch(starts, ends, collisionFilterMask=SENSOR_RAY_MASK,
                              physicsClientId=self.client)
        for h in hits:
            if h[0] >= 0 and h[0] != self.world.floor_id:
                return f"body {h[0]} at {np.round(h[3], 2).tolist()}"
        return None

    # -- motion ---------------------------------------------------------------------------

    def step_along(self, path: Sequence[Sequence[float]], dt_s: float | None = None
                   ) -> Iterator[RobotState]:
        """Walk the path (turn, then walk, per waypoint) yielding a state per step.

        Raises PathRefused before any motion if :meth:`plan_check` refuses the path.
        """
        reason = self.plan_check(path)
        if reason is not None:
            raise PathRefused(reason)
        dt = self.dt_s if dt_s is None else float(dt_s)
        if not math.isfinite(dt) or dt <= 0:
            raise PathRefused(f"dt_s must be finite and > 0, got {dt_s}")
        pts = [(float(q[0]), float(q[1])) for q in path]
        return self._walk(pts, dt)

    def _walk(self, pts: list[tuple[float, float]], dt: float) -> Iterator[RobotState]:
        self._distance_m = 0.0
        for k, goal in enumerate(pts):
            x, y, _ = self.pose
            dist = math.hypot(goal[0] - x, goal[1] - y)
            if dist < 1e-9:
                continue
            yield from self._turn(math.atan2(goal[1] - y, goal[0] - x), dt, k)
            x0, y0, yaw = self.pose
            ux, uy = (goal[0] - x0) / dist, (goal[1] - y0) / dist
            s = 0.0
            v = self.spec.v_robot_m_s
            while s < dist - 1e-12:
                ds = min(v * dt, dist - s)
                s += ds
                new = (goal[0], goal[1], yaw) if s >= dist - 1e-12 else (x0 + ux * s, y0 + uy * s,
                                                                        yaw)
                self._move_to(new, ds / v, ds)
                yield self.state(True, k)
        yield self.state(False, len(pts) - 1)

    def rotate_to(self, yaw_rad: float, dt_s: float | None = None) -> Iterator[RobotState]:
        """Turn in place to yaw_rad at yaw_rate_rad_s, yielding a state per step."""
        if not math.isfinite(yaw_rad):
            raise PathRefused(f"yaw_rad must be finite, got {yaw_rad}")
        dt = self.dt_s if dt_s is None else float(dt_s)
        self._distance_m = 0.0
        yield from self._turn(float(yaw_rad), dt, 0)
        yield self.state(False, 0)

    def _turn(self, target_yaw: float, dt: float, k: int) -> Iterator[RobotState]:
        x, y, yaw = self.pose
        delta = geo.wrap_angle_rad(target_yaw - yaw)
        done = 0.0
        rate = self.spec.yaw_rate_rad_s
        while abs(delta) - done > 1e-9:
            step = min(rate * dt, abs(delta) - done)
            done += step
            new_yaw = geo.wrap_angle_rad(yaw + math.copysign(done, delta))
            self._move_to((x, y, new_yaw), step / rate, 0.0)
            yield self.state(True, k)

    def wait(self, duration_s: float, dt_s: float | None = None) -> Iterator[RobotState]:
        """Stand still for duration_s of sim time, yielding a state per step."""
        if not math.isfinite(duration_s) or duration_s < 0:
            raise ValueError(f"duration_s must be finite and >= 0, got {duration_s}")
        dt = self.dt_s if dt_s is None else float(dt_s)
        t = 0.0
        while t < duration_s - 1e-12:
            step = min(dt, duration_s - t)
            t += step
            self.clock.advance(step)
            yield self.state(False, -1)

    def _move_to(self, new_pose: Pose2, duration_s: float, ds_m: float) -> None:
        old = self.pose
        self.pose = new_pose
        self.odometry.update(old, new_pose)
        self._distance_m += ds_m
        self.clock.advance(duration_s)
        self._place_body()

    def _place_body(self) -> None:
        """Reset the humanoid's base (and a simple knee/elbow gait) to the current pose."""
        x, y, yaw = self.pose
        quat = p.getQuaternionFromEuler([math.pi / 2.0, 0.0, yaw])
        p.resetBasePositionAndOrientation(
            self.body_id, [x, y, HUMANOID_FOOT_UNITS * self._scale], quat,
            physicsClientId=self.client,
        )
        if self.gait:
            phase = 2.0 * math.pi * self.odometry.distance_m / _STRIDE_M
            knee = 0.7 * math.sin(phase)
            for j, angle in zip(_KNEES, (max(0.0, knee), max(0.0, -knee)), strict=True):
                p.resetJointState(self.body_id, j, -angle, physicsClientId=self.client)
            for j in _ELBOWS:
                p.resetJointState(self.body_id, j, 0.4, physicsClientId=self.client)

    # -- sensors --------------------------------------------------------------------------

    def scan(self, pose: Pose2 | None = None) -> np.ndarray:
        """LRF ranges (float32, REP 117) from the current pose or a given one."""
        return self.lrf.scan(self.pose if pose is None else pose, self._rng_lrf)

    def render_frame(self, pose: Pose2 | None = None, pan_rad: float | None = None,
                     tilt_rad: float | None = None, segmentation: bool = True) -> Frame:
        """A full camera frame (rgb, noisy depth, segmentation unless not asked, camera
        pose)."""
        return self.camera.render(self.pose if pose is None else pose,
                                  self.pan_rad if pan_rad is None else pan_rad, tilt_rad,
                                  self._rng_depth, segmentation)

    def render(self, pose: Pose2 | None = None, pan_rad: float | None = None,
               tilt_rad: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(rgb HxWx3 uint8, depth_m HxW float32) from the head camera (no segmentation)."""
        f = self.render_frame(pose, pan_rad, tilt_rad, segmentation=False)
        return f.rgb, f.depth_m

    def camera_info(self) -> CameraInfo:
        """The head camera's intrinsics."""
        return self.camera.info

    def camera_pose(self, pose: Pose2 | None = None, pan_rad: float | None = None,
                    tilt_rad: float | None = None) -> CameraPose:
        """Camera eye and optical axes in the map frame (for tf)."""
        return self.camera.pose(self.pose if pose is None else pose,
                                self.pan_rad if pan_rad is None else pan_rad, tilt_rad)
