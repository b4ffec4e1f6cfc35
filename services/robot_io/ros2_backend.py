"""The ``ros2`` backend of robot_io: a real robot's ROS 2 drivers over Zenoh, no ROS install.

``eis service robot_io --backend ros2`` reads the robot's sensors from Zenoh (rmw_zenoh keys,
or zenoh-bridge-ros2dds' plain topic keys), republishes them under our contract through the
node (``/scan``, ``/odom``, ``/tf``, ``/clock``, ``/camera/*``), and executes our actions by
publishing ``geometry_msgs/msg/Twist`` (or ``TwistStamped``) on the robot's cmd_vel.

Configuration: ``EIS_ROS2_*`` environment variables, all optional (``ros2_config.ENV_DOC``
lists them with defaults): robot topics (scan, odom, tf, image or compressed image, camera
info, depth, cmd_vel), key format, the robot's domain id and namespace, cmd_vel type hash,
frames, mounting, limits, timeouts. The robot's topic names usually collide with ours
(``/scan``, ``/odom``, ``/tf``): with rmw_zenoh keys, put the robot on its own domain
(``EIS_ROS2_DOMAIN=1`` with ``ROS_DOMAIN_ID=1`` on the robot, our contract stays on robot_io's
``--domain-id``, 0 by default) or under a namespace (``EIS_ROS2_NAMESPACE=/robot0``); robot_io
refuses to start on a colliding configuration. Bridge keys (``scan``) never collide with ours
(``0/scan/...``).

Time: stamps are the robot's own header stamps; :meth:`Ros2Backend.now_ns` is the newest one
seen (the ``realtime`` clock of the contract). Events are re-sorted by stamp over
``EIS_ROS2_REORDER_S`` and every scan or camera frame is preceded by a pose event at its stamp
(odometry interpolated), see ``ros2_intake``.

Actions: ``move`` follows the path (the robot's position first) with pure pursuit on
odometry (``path_follower``) under velocity and acceleration limits, until within
``EIS_ROS2_GOAL_TOL_M`` of the goal and stopped, then turns to ``yaw_rad`` if given.
``look_around`` / ``observe`` / ``verify`` turn the body in place (the camera is fixed on the
body, so pan = heading - reference heading; the reported pan is 0) to ``yaw_rad`` + each pan
angle, wait until stopped and take the first camera frame stamped after that; scans stream
throughout, also while idle. ``halt`` (stop, e-stop, node watchdog) publishes
``EIS_ROS2_HALT_REPEATS`` zero twists.

Failures (the robot is stopped with zero twists and ``BackendError`` carries the reason into
a FAILED ``/robot/status``; the same conditions make ``check`` refuse new commands):
odometry silent for ``EIS_ROS2_SENSOR_TIMEOUT_S`` or the scan (image, when one is needed) for
``EIS_ROS2_SILENCE_S``; stale, out-of-order or jumping stamps; an odometry jump beyond
``EIS_ROS2_MAX_ODOM_JUMP_M``; nothing subscribing to our cmd_vel key any more (Zenoh matching
status); a move not done within three times its expected duration plus 10 s. While idle, each
new failure is reported once (command id 0, action ``idle``).

Clock modes: both work. Under ``--clock realtime`` the node paces events to wall time from the
first one; this backend emits the newest pose first, so later events never look early and
the pacer never holds the control loop (checked by a test). The robot's time is real time, so
a lockstep planning charge (``advance``) is waited out with the robot standing still.

Exercised (tests/robot_io/test_ros2_*.py, against ``python -m tests.ros2_emulator`` as a
separate process, through the real robot_io and mapper processes): rmw_zenoh keys with Jazzy
type hashes (from rosbags' Jazzy typestore), with ``TypeHashNotSupported`` (what rmw_zenoh on
Humble puts in its keys, per public implementations; set explicitly, and found from
liveliness tokens), with a foreign RIHS01 hash (found from liveliness tokens); sensors without
attachments; zenoh-bridge-ros2dds keys under a namespace; the robot on its own domain id, and
on ours under a namespace; ``--clock realtime`` and lockstep. ``TwistStamped``, CompressedImage,
16UC1 depth and the pose from /tf only are unit-tested, not driven end to end.

Not verified without a real robot: interoperation with the real rmw_zenoh_cpp and
zenoh-bridge-ros2dds (key and liveliness-token layouts of each release, the attachment's exact
serialisation), the real type hashes of the robot's messages on Humble/Iron/Jazzy/Rolling, QoS
matching (transient-local, best-effort sensor topics), latency, jitter and loss on Wi-Fi (a
camera slower than ``EIS_ROS2_MAX_AGE_S`` makes every frame stale), clock synchronisation
between robot computers, a robot whose odometry starts at zero (``EIS_ROS2_MAP_TO_ODOM`` or a
map -> odom on its /tf), the robot's own cmd_vel timeout (the emulator stops after 0.5 s
without commands, as most drivers do; if robot_io itself dies, only that timeout stops the
robot).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import queue
import re
import time
from collections.abc import Callable, Iterator, Mapping

import numpy as np

from services.bus import schema
from services.bus.cli_args import bus_config
from services.bus.tf_buffer import Pose2D
from services.bus.zenoh_bus import gid_for
from services.robot_io import ros2_convert as conv
from services.robot_io.backend import (
    Backend,
    BackendError,
    CameraEvent,
    Command,
    LaserMount,
    PoseEvent,
    SensorEvent,
)
from services.robot_io.path_follower import (
    PurePursuit,
    Twist2D,
    TwistLimiter,
    turn_command,
)
from services.robot_io.ros2_config import Ros2Config, env_table
from services.robot_io.ros2_intake import RawSample, Ros2Intake, finite_pose
from services.robot_io.ros2_link import Ros2Link

log = logging.getLogger("robot_io.ros2")

MOTION_ACTIONS = ("move", "look_around", "observe", "verify")
CAMERA_ACTIONS = ("look_around", "observe", "verify")
MAX_PATH_REACH_M = 200.0  # a waypoint further than this from the robot is a bad command
STOPPED_V_M_S, STOPPED_W_RAD_S = 0.02, 0.05
SETTLE_MAX_S = 0.5  # after commanding zero, wait at most this long for odometry to say stopped
HALT_GAP_S = 0.02
WAIT_SLICE_S = 0.01
REPEAT_REPORT_S = 5.0  # while idle, the same kind of fault is reported at most this often


class Ros2Backend(Backend):
    """A ROS 2 robot over Zenoh (see the module docstring)."""

    def __init__(
        self,
        config: Ros2Config,
        link_factory: Callable[[Ros2Config, Callable[[RawSample], None]], Ros2Link] = Ros2Link,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._clock = clock
        self._queue: queue.SimpleQueue[RawSample] = queue.SimpleQueue()
        own = {gid_for("robot_io", t.name) for t in schema.TOPICS}
        self.intake = Ros2Intake(config, own, clock())
        self.laser = LaserMount(config.laser_x_m, config.laser_z_m)
        self.camera = conv.default_camera(
            640,
            480,
            math.radians(60.0),
            config.camera_z_m,
            config.camera_x_m,
            config.camera_tilt_rad,
        )
        self._limiter = TwistLimiter(config.limits)
        self._reported: set[str] = set()
        self._fault_reported: dict[str, float] = {}
        self._moving = False
        self._poses_emitted = 0
        self.link = link_factory(config, self._queue.put)

    @classmethod
    def from_env(
        cls, args: argparse.Namespace, env: Mapping[str, str] | None = None
    ) -> Ros2Backend:
        """The backend configured by ``EIS_ROS2_*`` (robot side) and robot_io's bus flags."""
        bus = bus_config(args)
        config = Ros2Config.from_env(os.environ if env is None else env, bus.connect, bus.domain_id)
        log.info(
            "robot on %s, %s keys, domain %d, namespace %r, streams %s, cmd_vel %s (%s, hash %s)",
            ",".join(config.connect),
            config.key_format,
            config.domain,
            config.namespace,
            {s: config.robot_topic(s) for s in config.streams},
            config.robot_topic("cmd_vel"),
            config.cmd_vel_type,
            config.type_hash,
        )
        log.debug("environment:\n%s", env_table())
        return cls(config)

    # --- plumbing ----------------------------------------------------------------------
    def now_ns(self) -> int:
        return self.intake.now_ns

    def _pull(self) -> None:
        """Hand every queued sample to the intake."""
        while True:
            try:
                raw = self._queue.get_nowait()
            except queue.Empty:
                return
            self.intake.push(raw)

    def _events(self, first: bool = False) -> Iterator[SensorEvent]:
        """Pull samples and yield the events they release (camera model updated first);
        ``first``: only the newest pose."""
        self._pull()
        events = self.intake.release_newest_pose() if first else self.intake.release(self._clock())
        for ev in events:
            if isinstance(ev, CameraEvent):
                h, w = ev.rgb.shape[:2]
                cam = self.intake.camera_for(w, h)
                self.camera = cam or conv.scale_camera(self.camera, w, h)
            elif isinstance(ev, PoseEvent):
                self._poses_emitted += 1
            yield ev

    def _pose_stream(self) -> str:
        return "odom" if "odom" in self.config.streams else "tf"

    def _conditions(self, need_image: bool = False) -> dict[str, str]:
        """Persistent reasons why the robot cannot move now (kind -> sentence)."""
        c, now = self.config, self._clock()
        out: dict[str, str] = {}
        silence = self.intake.silence
        pose_stream = self._pose_stream()
        if not self.intake.has_pose:
            out["no_pose"] = f"no odometry from the robot yet ({c.subscribe_key(pose_stream)})"
        elif (s := silence.silent_s(pose_stream, now)) > c.sensor_timeout_s:
            out["pose_silent"] = f"odometry silent for {s:.1f} s (limit {c.sensor_timeout_s:.1f} s)"
        if "scan" in c.streams and (s := silence.silent_s("scan", now)) > c.silence_s:
            out["scan_silent"] = f"scan silent for {s:.1f} s (limit {c.silence_s:.1f} s)"
        if need_image and (s := silence.silent_s("image", now)) > c.silence_s:
            out["image_silent"] = f"camera silent for {s:.1f} s (limit {c.silence_s:.1f} s)"
        if c.require_subscriber and not self.link.matching:
            out["no_subscriber"] = (
                f"nothing subscribes to our cmd_vel key {self.link.key} (robot driver gone, "
                "or it expects another type hash: EIS_ROS2_TYPE_HASH)"
            )
        return out

    def _send(self, target: Twist2D, dt_s: float) -> Twist2D:
        """Publish ``target`` as limited by speed and acceleration limits."""
        out = self._limiter.apply(target, min(max(dt_s, 0.0), 0.2))
        self.link.publish_twist(out.v_m_s, out.w_rad_s, self.now_ns())
        if not out.is_zero:
            self._moving = True
        return out

    def _stop_now(self) -> None:
        """Zero twists, a few times (a lost sample must not leave the robot driving)."""
        self._limiter.reset()
        for i in range(self.config.halt_repeats):
            if i:
                time.sleep(HALT_GAP_S)
            self.link.publish_twist(0.0, 0.0, self.now_ns())
        self._moving = False

    def _tick(
        self, interrupted: Callable[[], bool], need_image: bool = False
    ) -> Iterator[SensorEvent]:
        """One control period's housekeeping: events out, failures raised.

        Returns (as the generator's value) whether the node asked to stop.
        """
        yield from self._events()
        self._pull()  # what arrived while the node published our events
        faults = self.intake.take_faults()
        conds = self._conditions(need_image)
        if faults or conds:
            self._reported |= conds.keys()
            raise BackendError("; ".join([*faults, *conds.values()]))
        return interrupted()

    def _wait_until(self, t_s: float, interrupted: Callable[[], bool]) -> bool:
        """Sleep until ``t_s`` in slices, so a stop (watchdog, e-stop) is seen within one
        slice rather than one control period. True if interrupted."""
        while (left := t_s - self._clock()) > 0:
            time.sleep(min(left, WAIT_SLICE_S))
            if interrupted():
                return True
        return False

    def _pose(self) -> Pose2D:
        pose = self.intake.map_pose()
        if not finite_pose(pose):
            raise BackendError("no valid robot pose")
        return pose  # type: ignore[return-value]

    def _stopped(self) -> bool:
        v, w = self.intake.velocity
        return abs(v) < STOPPED_V_M_S and abs(w) < STOPPED_W_RAD_S

    # --- Backend -----------------------------------------------------------------------
    def advance(self, duration_s: float) -> Iterator[SensorEvent]:
        """Stream sensors for ``duration_s`` of wall time; at start, wait (up to
        ``EIS_ROS2_STARTUP_S``) for the first pose and a cmd_vel subscriber. Never raises:
        problems are reported by the next ``idle`` or ``execute``."""
        c = self.config
        t0 = self._clock()
        end = t0 + max(duration_s, 0.0)
        give_up = t0 + (c.startup_s if self._poses_emitted == 0 else 0.0)
        while True:
            # the first event out is the newest pose, at once: under robot_io's realtime pacer
            # it fixes the origin, and later events (held for the reorder window) never look
            # early, so the pacer never blocks this backend's control loop
            yield from self._events(first=self._poses_emitted == 0)
            now = self._clock()
            self.link.refresh()
            ready = self._poses_emitted > 0 and (not c.require_subscriber or self.link.matching)
            if now >= end and (ready or now >= give_up):
                break
            time.sleep(0.02)
        if self._poses_emitted == 0:
            log.warning("no pose from the robot after %.1f s; commands wait for it", now - t0)

    def idle(self) -> Iterator[SensorEvent]:
        """Stream sensors; report each new failure once (the robot is not moving)."""
        self.link.refresh()
        yield from self._events()
        self._pull()
        faults = self.intake.take_faults()
        conds = self._conditions()
        for kind in [k for k in self._reported if k not in conds]:
            self._reported.discard(kind)
            log.info("robot recovered: %s", kind)
        new = [msg for kind, msg in conds.items() if kind not in self._reported]
        self._reported |= conds.keys()
        faults = self._unreported(faults)
        if faults or new:
            if self._moving:
                self._stop_now()
            raise BackendError("; ".join([*faults, *new]))

    def _unreported(self, faults: list[str]) -> list[str]:
        """Faults not reported in the last ``REPEAT_REPORT_S`` (a camera whose every frame is
        stale must not flood /robot/status while idle); counts and logs stay complete."""
        now = self._clock()
        out = []
        for fault in faults:
            kind = re.sub(r"[-+]?\d[\d.]*", "#", fault)
            if now - self._fault_reported.get(kind, -math.inf) >= REPEAT_REPORT_S:
                self._fault_reported[kind] = now
                out.append(fault)
        return out

    def check(self, command: Command) -> str | None:
        """Why ``command`` cannot run now: malformed, or the robot is not ready."""
        if command.action not in MOTION_ACTIONS:
            return f"the ros2 backend does not execute {command.action!r}"
        path = np.asarray(command.path_xy_m, dtype=float)
        if command.action == "move":
            if path.ndim != 2 or path.shape[1:] != (2,) or len(path) == 0:
                return f"move needs a path of (x, y) points, got shape {path.shape}"
            if not np.all(np.isfinite(path)):
                return "move path has non-finite points"
        if math.isinf(command.yaw_rad):
            return "yaw_rad must be finite or NaN"
        if not all(math.isfinite(p) for p in command.pan_rad):
            return "pan_rad has non-finite angles"
        if command.action in CAMERA_ACTIONS and "image" not in self.config.streams:
            return f"{command.action} needs a camera: set EIS_ROS2_IMAGE"
        self.link.refresh()
        if self.config.require_subscriber and not self.link.matching:
            self.link.wait_matching(0.5)
        self._pull()
        faults = self.intake.take_faults()
        if faults:  # found since the last idle report: refuse rather than start and fail
            return "robot failure: " + "; ".join(faults)
        conds = self._conditions(need_image=command.action in CAMERA_ACTIONS)
        if conds:
            return "robot not ready: " + "; ".join(conds.values())
        pose = self.intake.map_pose()
        if not finite_pose(pose):
            return "no valid robot pose"
        if command.action == "move":
            assert pose is not None
            reach = float(np.max(np.hypot(path[:, 0] - pose.x_m, path[:, 1] - pose.y_m)))
            if reach > MAX_PATH_REACH_M:
                return f"move path reaches {reach:.0f} m from the robot (limit {MAX_PATH_REACH_M})"
        return None

    def execute(self, command: Command, interrupted: Callable[[], bool]) -> Iterator[SensorEvent]:
        """Run one action (see the module docstring); zero twists on any failure."""
        self._limiter.reset()
        try:
            if command.action == "move":
                yield from self._move(command, interrupted)
            else:
                yield from self._look(command, interrupted)
        except BackendError:
            self._stop_now()
            raise
        except ValueError as exc:  # a non-finite pose or command reached the controller
            self._stop_now()
            raise BackendError(f"controller: {exc}") from exc

    def halt(self) -> Iterator[SensorEvent]:
        """Zero twists now (a few times), then the sensors."""
        self._stop_now()
        yield from self._events()

    def close(self) -> None:
        try:
            if self._moving:
                self._stop_now()
        finally:
            self.link.close()

    # --- actions -----------------------------------------------------------------------
    def _control_loop(
        self,
        interrupted: Callable[[], bool],
        step: Callable[[Pose2D], tuple[Twist2D, bool]],
        budget_s: float,
        what: str,
    ) -> Iterator[SensorEvent]:
        """Publish ``step(pose)`` at the control rate until it says done and the robot has
        stopped there. Returns True if interrupted."""
        period = 1.0 / self.config.control_hz
        t0 = last = next_t = self._clock()
        zero_since: float | None = None
        while True:
            if (yield from self._tick(interrupted)):
                return True
            now = self._clock()
            if now - t0 > budget_s:
                p = self._pose()
                raise BackendError(
                    f"{what} not done within {budget_s:.0f} s (robot at {p.x_m:.2f}, "
                    f"{p.y_m:.2f}, {p.yaw_rad:.2f})"
                )
            target, done = step(self._pose())
            out = self._send(target, now - last)
            last = now
            if done and out.is_zero:
                zero_since = now if zero_since is None else zero_since
                if self._stopped() or now - zero_since > SETTLE_MAX_S:
                    _, still = step(self._pose())
                    if still:
                        self._moving = False
                        return False
            else:
                zero_since = None
            next_t += period
            if self._clock() > next_t:
                next_t = self._clock()
            if self._wait_until(next_t, interrupted):
                return True

    def _turn_to(self, yaw_rad: float, interrupted: Callable[[], bool]) -> Iterator[SensorEvent]:
        c = self.config

        def step(pose: Pose2D) -> tuple[Twist2D, bool]:
            return turn_command(pose.yaw_rad, yaw_rad, c.follower, c.limits)

        budget = 3 * (math.pi / c.limits.w_max_rad_s) + 10.0
        return (yield from self._control_loop(interrupted, step, budget, f"turn to {yaw_rad:.2f}"))

    def _move(self, command: Command, interrupted: Callable[[], bool]) -> Iterator[SensorEvent]:
        c = self.config
        pose = self._pose()
        path = np.vstack([[pose.x_m, pose.y_m], np.asarray(command.path_xy_m, dtype=float)])
        follower = PurePursuit(path, c.follower, c.limits)
        budget = 3 * (follower.length_m / c.limits.v_max_m_s + math.pi / c.limits.w_max_rad_s)
        goal = f"move to ({follower.goal[0]:.2f}, {follower.goal[1]:.2f})"
        if (yield from self._control_loop(interrupted, follower.command, budget + 10.0, goal)):
            return
        if math.isfinite(command.yaw_rad):
            yield from self._turn_to(command.yaw_rad, interrupted)

    def _look(self, command: Command, interrupted: Callable[[], bool]) -> Iterator[SensorEvent]:
        ref = command.yaw_rad if math.isfinite(command.yaw_rad) else self._pose().yaw_rad
        for pan in command.pan_rad or (0.0,):
            if (yield from self._turn_to(ref + pan, interrupted)):
                return
            if (yield from self._grab_frame(interrupted)):
                return

    def _grab_frame(self, interrupted: Callable[[], bool]) -> Iterator[SensorEvent]:
        """Wait for a frame stamped after the robot stopped; emit it. True if interrupted."""
        c = self.config
        after_ns = self.now_ns()
        deadline = self._clock() + c.image_timeout_s
        period = 1.0 / c.control_hz
        while self.intake.grab_frame(after_ns, self._clock()) is None:
            if (yield from self._tick(interrupted, need_image=True)):
                return True
            if self._clock() > deadline:
                raise BackendError(
                    f"no camera frame on {c.robot_topic('image')} within "
                    f"{c.image_timeout_s:.1f} s of stopping"
                )
            if self._wait_until(self._clock() + period / 2, interrupted):
                return True
        while self.intake.pending("camera"):
            if (yield from self._tick(interrupted, need_image=True)):
                return True
            if self._wait_until(self._clock() + period / 4, interrupted):
                return True
        return False
