"""The PyBullet backend: the simulated humanoid of ``sim/`` behind robot_io.

Actions (all in sim time, at the scenario's v_robot and yaw rate, steps of ``dt_s``):

- ``move``: walk the path (turn towards each waypoint, then walk), then turn to ``yaw_rad``
  if it is finite. Refused before any motion if the path is not walkable.
- ``look_around``: turn in place to each heading ``current + pan_rad[i]``; at each, dwell
  ``capture_s`` (the scenario's ``robot.capture_s``) and take a scan and an image.
- ``observe``: turn to ``yaw_rad`` (if finite), then for each head pan in ``pan_rad``
  (default straight ahead) dwell ``capture_s``, take a scan and an image.
- ``verify``: turn to ``yaw_rad`` (if finite), dwell ``t_verify_s`` (the scenario's), take an
  image at each head pan (default straight ahead).

Sensors also run while walking: the LRF at its rate, the camera at ``rate_walking_hz``.
Every scan or image is preceded by a pose event of the same stamp. Localisation is perfect
(map -> odom corrects the odometry's drift to the true pose): the paper's robot is localised,
and the mapper and perception are tested against the simulator's ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import replace

import numpy as np

from services.bus.stamps import seconds_to_ns
from services.bus.tf_buffer import Pose2D
from services.mission.load import load_mission
from services.robot_io.backend import (
    Backend,
    CameraEvent,
    CameraModel,
    Command,
    LaserMount,
    PoseEvent,
    ScanEvent,
    SensorEvent,
)
from sim.robot import PathRefused, RobotState, SimRobot
from sim.scenario import Scenario, load_scenario, tell_mission
from sim.sensors import CAMERA_FORWARD_M
from sim.world import World

MAX_PAN_RAD = math.pi


def _pose(p: tuple[float, float, float]) -> Pose2D:
    return Pose2D(float(p[0]), float(p[1]), float(p[2]))


def _inverse_compose(true_pose: Pose2D, odom_pose: Pose2D) -> Pose2D:
    """map -> odom such that (map -> odom) * (odom -> base) = the true pose."""
    dyaw = true_pose.yaw_rad - odom_pose.yaw_rad
    c, s = math.cos(dyaw), math.sin(dyaw)
    return Pose2D(
        true_pose.x_m - (c * odom_pose.x_m - s * odom_pose.y_m),
        true_pose.y_m - (s * odom_pose.x_m + c * odom_pose.y_m),
        math.atan2(s, c),
    )


class PyBulletBackend(Backend):
    """robot_io over a :class:`sim.robot.SimRobot` (see the module docstring)."""

    simulated = True

    def __init__(
        self, scenario: Scenario, seed: int, *, texture_px: int = 256,
        capture_s: float | None = None,
    ) -> None:
        self.scenario = scenario
        self.world = World(scenario, texture_px=texture_px)
        self.robot = SimRobot(self.world, np.random.default_rng(seed))
        self.robot.lrf.static_world = True  # only the robot moves in this backend's world
        # the robot's declared dwell per scan + image (robot.capture_s), which the planner's
        # time model uses too
        self.capture_s = scenario.robot.capture_s if capture_s is None else float(capture_s)
        lrf, cam_spec = scenario.sensors.lrf, scenario.sensors.camera
        info = self.robot.camera_info()
        self.camera = CameraModel(
            info.width_px,
            info.height_px,
            info.fx,
            info.fy,
            info.cx,
            info.cy,
            cam_spec.height_m,
            CAMERA_FORWARD_M,
            math.radians(cam_spec.tilt_deg),
        )
        self.laser = LaserMount(0.0, lrf.height_m)
        self._scan_period_s = 1.0 / lrf.rate_hz
        self._image_period_s = 1.0 / cam_spec.rate_walking_hz if cam_spec.rate_walking_hz else 0
        self._next_scan_s = 0.0
        self._next_image_s = 0.0
        self._last_t_s = -1.0
        self._last_scan_t_s = -1.0

    @classmethod
    def from_scenario(cls, name_or_path: str, seed: int | None = None, *,
                      lrf_hz: float | None = None,
                      camera_walking_hz: float | None = None,
                      mission: str | None = None) -> PyBulletBackend:
        """A backend for a scenario (seed defaults to the scenario's); ``mission`` (a file or
        shipped name) replaces the scenario's (the simulator builds the robot and catalog it
        describes); the sensor rates can be overridden (e.g. lower rates for small golden
        recordings)."""
        scenario = load_scenario(name_or_path)
        if mission is not None:
            scenario = tell_mission(scenario, load_mission(mission))
        sensors = scenario.sensors
        if lrf_hz is not None:
            if not (math.isfinite(lrf_hz) and lrf_hz > 0):
                raise ValueError(f"lrf_hz must be positive, got {lrf_hz}")
            sensors = replace(sensors, lrf=replace(sensors.lrf, rate_hz=lrf_hz))
        if camera_walking_hz is not None:
            if not (math.isfinite(camera_walking_hz) and camera_walking_hz >= 0):
                raise ValueError(f"camera_walking_hz must be >= 0, got {camera_walking_hz}")
            sensors = replace(sensors, camera=replace(sensors.camera,
                                                      rate_walking_hz=camera_walking_hz))
        scenario = scenario.with_mission(sensors=sensors)
        return cls(scenario, scenario.seed if seed is None else seed)

    # -- time and events ---------------------------------------------------------------
    def now_ns(self) -> int:
        return seconds_to_ns(self.robot.clock.now_s)

    def _pose_event(self, state: RobotState) -> PoseEvent:
        true_pose, odom = _pose(state.pose), _pose(state.odom_pose)
        return PoseEvent(
            seconds_to_ns(state.t_s),
            odom,
            _inverse_compose(true_pose, odom),
            velocity_m_s=self.scenario.robot.v_robot_m_s if state.moving else 0.0,
            pan_rad=state.pan_rad,
        )

    def _scan(self, stamp_ns: int) -> ScanEvent:
        """The LRF's scan now; the next one is due a scan period later."""
        t = self.robot.state().t_s
        self._next_scan_s = t + self._scan_period_s
        self._last_scan_t_s = t
        lrf = self.robot.lrf
        return ScanEvent(
            stamp_ns,
            self.robot.scan(),
            lrf.angle_min_rad,
            lrf.angle_increment_rad,
            lrf.spec.range_min_m,
            lrf.spec.range_max_m,
            self._scan_period_s,
        )

    def _image(self, stamp_ns: int) -> CameraEvent:
        rgb, depth = self.robot.render()
        depth = np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)
        return CameraEvent(stamp_ns, rgb, depth, self.robot.pan_rad)

    def _step_events(self, state: RobotState, capture: bool = False) -> Iterator[SensorEvent]:
        """Pose every step; a scan / image when due (or when capturing)."""
        t = state.t_s
        if t == self._last_t_s and not capture:
            return
        self._last_t_s = t
        pose_ev = self._pose_event(state)
        yield pose_ev
        if capture or t >= self._next_scan_s - 1e-9:
            yield self._scan(pose_ev.stamp_ns)
        walking_image = state.moving and self._image_period_s and t >= self._next_image_s - 1e-9
        if capture or walking_image:
            yield self._image(pose_ev.stamp_ns)
            self._next_image_s = t + (self._image_period_s or 0.0)

    def _run(
        self, states: Iterator[RobotState], interrupted: Callable[[], bool]
    ) -> Iterator[SensorEvent]:
        for state in states:
            yield from self._step_events(state)
            if interrupted():
                return

    def _dwell_and_capture(
        self, duration_s: float, interrupted: Callable[[], bool], image_only: bool = False
    ) -> Iterator[SensorEvent]:
        yield from self._run(self.robot.wait(duration_s), interrupted)
        state = self.robot.state()
        stamp_ns = seconds_to_ns(state.t_s)
        if state.t_s != self._last_t_s:  # the dwell's last step already sent this pose
            self._last_t_s = state.t_s
            yield self._pose_event(state)
        # one scan per instant: the LRF's own scan of the dwell's last step is the capture's
        # (a second one of the same stamp made the mapper publish two different maps that
        # both claimed every scan up to it, and the planner used either)
        if not image_only and state.t_s != self._last_scan_t_s:
            yield self._scan(stamp_ns)
        yield self._image(stamp_ns)
        # the camera's next frame on the move is a walking period after this one, as after
        # a walking frame: the first step of the next pan or move used to render a second
        # frame of the same view 0.1 s later, above the declared walking rate
        self._next_image_s = state.t_s + self._image_period_s

    # -- Backend -----------------------------------------------------------------------
    def advance(self, duration_s: float) -> Iterator[SensorEvent]:
        if duration_s <= 0:
            yield self._pose_event(self.robot.state())
            return
        yield from self._run(self.robot.wait(duration_s), lambda: False)

    def idle(self) -> Iterator[SensorEvent]:
        return iter(())

    def check(self, command: Command) -> str | None:
        if not (math.isnan(command.yaw_rad) or math.isfinite(command.yaw_rad)):
            return f"yaw_rad must be finite or NaN, got {command.yaw_rad}"
        pans = np.asarray(command.pan_rad, dtype=float)
        if pans.size and not (np.all(np.isfinite(pans)) and np.all(np.abs(pans) <= MAX_PAN_RAD)):
            return f"pan_rad must be finite and within +-pi, got {pans.tolist()}"
        if not (math.isfinite(command.planning_charge_s) and command.planning_charge_s >= 0):
            return f"planning_charge_s must be finite and >= 0, got {command.planning_charge_s}"
        if command.action == "move":
            return self.robot.plan_check(command.path_xy_m)
        if command.action == "look_around" and pans.size == 0:
            return "look_around needs at least one heading in pan_rad"
        return None

    def execute(self, command: Command, interrupted: Callable[[], bool]) -> Iterator[SensorEvent]:
        robot = self.robot
        try:
            if command.action == "move":
                yield from self._run(robot.step_along(command.path_xy_m), interrupted)
            elif command.action == "look_around":
                start_yaw = robot.pose[2]
                for pan in command.pan_rad:
                    yield from self._run(robot.rotate_to(start_yaw + pan), interrupted)
                    if interrupted():
                        return
                    yield from self._dwell_and_capture(self.capture_s, interrupted)
                return
            if command.action in ("move", "observe", "verify") and math.isfinite(command.yaw_rad):
                yield from self._run(robot.rotate_to(command.yaw_rad), interrupted)
            if command.action in ("observe", "verify"):
                verify = command.action == "verify"
                dwell = self.scenario.planner.t_verify_s if verify else self.capture_s
                for pan in command.pan_rad or (0.0,):
                    if interrupted():
                        return
                    robot.set_pan(pan)
                    yield from self._dwell_and_capture(dwell, interrupted, image_only=verify)
                robot.set_pan(0.0)
        except PathRefused as exc:  # checked before, so only a changed world gets here
            raise ValueError(exc.reason) from exc

    def halt(self) -> Iterator[SensorEvent]:
        """The kinematic robot stops when its generator stops: report where it stands."""
        yield self._pose_event(self.robot.state())

    def close(self) -> None:
        self.world.close()
