"""The robot behind robot_io: what every backend (PyBullet humanoid, ROS 2 robot) provides.

robot_io's node owns the bus, command validation order, status and watchdog; a backend owns
the robot: it checks whether a command can be executed, executes it as a stream of sensor
events stamped in its own time, and stops when asked. The node turns events into the
contract's messages, identically for every backend.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from services.bus.tf_buffer import Pose2D


@dataclass(frozen=True)
class Command:
    """A decoded ``/robot/command``."""

    command_id: int
    action: str
    path_xy_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    yaw_rad: float = math.nan
    pan_rad: tuple[float, ...] = ()
    target_id: str = ""
    planning_charge_s: float = 0.0


@dataclass(frozen=True)
class ScanEvent:
    """One LRF scan (beams counter-clockwise from ``angle_min_rad``)."""

    stamp_ns: int
    ranges_m: np.ndarray
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    scan_time_s: float


@dataclass(frozen=True)
class CameraEvent:
    """One camera frame: RGB, depth registered to it, and the pan it was taken at."""

    stamp_ns: int
    rgb: np.ndarray  # HxWx3 uint8
    depth_m: np.ndarray  # HxW float32, NaN where unknown
    pan_rad: float


@dataclass(frozen=True)
class PoseEvent:
    """The robot's pose: odometry (odom -> base_link) and the map -> odom correction."""

    stamp_ns: int
    odom_pose: Pose2D
    map_to_odom: Pose2D
    velocity_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    pan_rad: float = 0.0


SensorEvent = ScanEvent | CameraEvent | PoseEvent


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics and mounting of the head camera (published as CameraInfo and /tf)."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    height_m: float
    forward_m: float = 0.0  # eye ahead of the pan axis
    tilt_rad: float = 0.0  # up +, so the camera frame's pitch (nose down +) is -tilt


@dataclass(frozen=True)
class LaserMount:
    """Where the LRF sits on the body."""

    x_m: float
    height_m: float


class BackendError(RuntimeError):
    """The robot cannot go on (driver gone, topic silent); the node reports and stops."""


class Backend(ABC):
    """A robot that robot_io drives."""

    camera: CameraModel
    laser: LaserMount
    # a simulated robot's clock is paced by robot_io in realtime mode; a real robot's
    # clock is real time already
    simulated: bool = False

    @abstractmethod
    def now_ns(self) -> int:
        """The backend's clock (sim time, or the robot's time)."""

    @abstractmethod
    def advance(self, duration_s: float) -> Iterator[SensorEvent]:
        """Let ``duration_s`` pass without moving (lockstep planning charge); sensors run."""

    @abstractmethod
    def idle(self) -> Iterator[SensorEvent]:
        """Sensor events produced while no action runs (a real robot streams continuously;
        the lockstep simulator produces none). Called about every 0.1 s of wall time."""

    @abstractmethod
    def check(self, command: Command) -> str | None:
        """Why ``command`` cannot be executed (None if it can); must not move the robot."""

    @abstractmethod
    def execute(self, command: Command, interrupted: Callable[[], bool]) -> Iterator[SensorEvent]:
        """Execute ``command``, yielding sensor events; returns early once ``interrupted()``.

        Every scan or camera event is preceded by a pose event of the same stamp (and the
        camera's pan), so consumers find the sensor's pose on /tf at the sensor's stamp.
        """

    @abstractmethod
    def halt(self) -> Iterator[SensorEvent]:
        """Stop all motion at once (stop command, e-stop, watchdog)."""

    @abstractmethod
    def close(self) -> None:
        """Release the robot or the simulator."""
