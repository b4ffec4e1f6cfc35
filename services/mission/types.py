"""What the robot is told: the mission as frozen dataclasses (read by ``load.py``).

Services (mapper, perception, planner) and the simulator both use these; the simulator also
has a world (``sim.scenario``), which services never see.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

from services.planner.core.types import PlannerParams as CorePlannerParams

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]

#: Face names of a catalog object in the order of the perception core's surfaces
#: (``services.perception.core.boxgeom``: ``+x, -x, +y, -y, +z, -z`` of the object's frame):
#: the front faces along the object's yaw (+x), left is the object's own left (+y).
FACE_NAMES: tuple[str, ...] = ("front", "back", "left", "right", "top", "bottom")

#: [planner] keys that are fields of the planner core's parameters (``v_robot_m_s`` comes
#: from [robot]); derived from the dataclass so that a new core parameter is a valid key.
CORE_PLANNER_KEYS: tuple[str, ...] = tuple(
    f.name for f in fields(CorePlannerParams) if f.name != "v_robot_m_s")
_CORE_DEFAULTS = CorePlannerParams()


@dataclass(frozen=True)
class RobotSpec:
    """The robot's start/goal pose in the map frame, motion limits and clearances.

    ``radius_m``: the footprint the planner keeps free around the robot (path inflation).
    ``clearance_margin_m``: how much of that the robot may lose before it refuses a path
    (robot_io refuses closer than ``radius_m - clearance_margin_m`` to anything it knows).
    The map misses what the LRF plane misses, and a planned path is cell-accurate: a table
    top overhangs its legs (all the LRF sees) by 0.055 m, a cell centre is up to half a cell
    diagonal (0.035 m at 0.05 m cells) from the true point: 0.1 m covers both.
    ``capture_s``: dwell for one scan + image of a look-around or observation.
    """

    start_m: Vec2 = (0.0, 0.0)
    start_yaw_rad: float = 0.0
    goal_m: Vec2 = (0.0, 0.0)
    v_robot_m_s: float = 0.25
    yaw_rate_rad_s: float = 0.5
    radius_m: float = 0.3
    clearance_margin_m: float = 0.1
    capture_s: float = 0.5

    @property
    def refuse_radius_m(self) -> float:
        """Closer than this to an obstacle, the robot refuses to go."""
        return max(0.05, self.radius_m - self.clearance_margin_m)


@dataclass(frozen=True)
class LrfSpec:
    """A planar laser range finder centred on the robot."""

    height_m: float = 0.3
    fov_deg: float = 270.0
    step_deg: float = 0.25
    range_min_m: float = 0.1
    range_max_m: float = 10.0
    noise_sigma_m: float = 0.01
    rate_hz: float = 10.0

    @property
    def n_beams(self) -> int:
        """Number of beams: fov/step + 1 (both ends included)."""
        return int(round(self.fov_deg / self.step_deg)) + 1


@dataclass(frozen=True)
class CameraSpec:
    """The head camera (pinhole, square pixels)."""

    height_m: float = 1.4
    width_px: int = 640
    height_px: int = 480
    hfov_deg: float = 60.0
    rate_walking_hz: float = 1.0
    depth_noise_k: float = 0.005
    tilt_deg: float = -15.0
    supersample: int = 1
    background_subsample: int = 2


@dataclass(frozen=True)
class OdometrySpec:
    """Odometry drift model: random-walk sigma per metre travelled (0 = perfect)."""

    drift_sigma_per_m: float = 0.0


@dataclass(frozen=True)
class Sensors:
    """All sensors of the robot."""

    lrf: LrfSpec = field(default_factory=LrfSpec)
    camera: CameraSpec = field(default_factory=CameraSpec)
    odometry: OdometrySpec = field(default_factory=OdometrySpec)


@dataclass(frozen=True)
class CatalogClass:
    """One object class of the catalog: value and expected number (paper Table I), the box
    size and its reference image files by face name (``FACE_NAMES``; a face without a photo
    is featureless: never matched, plain grey in the simulator)."""

    value: float
    expected_number: float
    size_m: Vec3
    faces: Mapping[str, Path] = field(default_factory=lambda: MappingProxyType({}))


#: The name the simulator and the older code used for a class's prior.
ClassPrior = CatalogClass


@dataclass(frozen=True)
class PlannerParams:
    """The [planner] table: the mission's deadline and recognition settings, plus any
    parameter of the planner core (``core``: the keys given, as given)."""

    t_limit_s: float = 60.0
    k_limit: float = 0.01
    loss: str = "none"
    max_recognisable_range_m: float = 3.0
    inlier_threshold: int = 12
    look_around_pan_rad: tuple[float, ...] | None = None
    look_around_deg: float = 180.0
    unlooked_regions: bool = True
    # perception also SIFT-matches every image the camera took standing still (the capture
    # of an observation or a look-around), not only the images of verify actions
    verify_still_images: bool = True
    core: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def _core(self, name: str) -> Any:
        return self.core.get(name, getattr(_CORE_DEFAULTS, name))

    @property
    def t_verify_s(self) -> float:
        """Dwell per verification image (the planner core's ``t_verify_s``)."""
        return float(self._core("t_verify_s"))

    @property
    def t_map_s(self) -> float:
        """The planner core's ``t_map_s``."""
        return float(self._core("t_map_s"))

    @property
    def k_area(self) -> float:
        """Eq. (9)'s value per unknown square metre."""
        return float(self._core("k_area"))

    def core_params(self, v_robot_m_s: float) -> CorePlannerParams:
        """The planner core's parameters: every key given, the core's defaults otherwise."""
        return CorePlannerParams(v_robot_m_s=v_robot_m_s, **dict(self.core))


@dataclass(frozen=True)
class Mission:
    """A whole mission: catalog, room prior (None: unknown room), robot, sensors, planner,
    appearance model (None: the shipped one); ``source`` is the file it was read from."""

    name: str
    catalog: Mapping[str, CatalogClass]
    robot: RobotSpec = field(default_factory=RobotSpec)
    sensors: Sensors = field(default_factory=Sensors)
    planner: PlannerParams = field(default_factory=PlannerParams)
    room_outline_m: tuple[Vec2, ...] | None = None
    appearance_model: Path | None = None
    description: str = ""
    source: str = field(default="", compare=False)

    @property
    def classes(self) -> Mapping[str, CatalogClass]:
        """The catalog (the name the planner's prior has)."""
        return self.catalog

    def mapping_outline_m(self) -> tuple[Vec2, ...]:
        """The polygon the mapper maps inside: the room prior, or for an unknown room the
        square of half-side ``sensors.lrf.range_max_m`` around the start (what the LRF can
        reach from there)."""
        if self.room_outline_m is not None:
            return self.room_outline_m
        (x, y), r = self.robot.start_m, self.sensors.lrf.range_max_m
        return ((x - r, y - r), (x + r, y - r), (x + r, y + r), (x - r, y + r))
