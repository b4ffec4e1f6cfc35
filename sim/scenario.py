"""Scenario files (`sim/scenarios/*.toml`) read into frozen, validated dataclasses.

The format is specified in `sim/scenarios/README.md`. :func:`load_scenario` accepts a bare
name (resolved to `sim/scenarios/<name>.toml`) or a path, and raises :class:`ScenarioError`
naming the offending key (e.g. ``objects[1].position_m``) on any bad input: missing keys,
wrong types, NaN/inf, non-positive sizes, unknown classes, objects inside walls or floating
in the air, a start pose that is not free. :func:`parse_scenario` does the same for a dict.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from sim import geometry as geo
from sim.textures import CLASS_COLOURS

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class ScenarioError(ValueError):
    """A scenario file is missing a key, has a bad value or an impossible layout."""


@dataclass(frozen=True)
class Door:
    """A gap in the room outline, centred on an outline edge."""

    center_m: Vec2
    width_m: float


@dataclass(frozen=True)
class Room:
    """The room: inner wall polygon (CCW) and its walls."""

    outline_m: tuple[Vec2, ...]
    wall_height_m: float = 2.0
    wall_thickness_m: float = 0.1
    door: Door | None = None

    @property
    def area_m2(self) -> float:
        """Area inside the outline."""
        return geo.polygon_area_m2(self.outline_m)


@dataclass(frozen=True)
class Wall:
    """A straight wall segment (centre line), standing on the floor."""

    from_m: Vec2
    to_m: Vec2
    thickness_m: float = 0.1
    height_m: float = 2.0


@dataclass(frozen=True)
class Furniture:
    """Static furniture on the floor: ``kind`` "table" is built as a top on four legs (see
    :func:`sim.world.table_parts`), any other kind (shelf, cabinet) as a solid box."""

    kind: str
    center_m: Vec2
    size_m: Vec3
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class TargetObject:
    """A target object: a textured box of a class, base at height z_m."""

    id: str
    class_name: str
    position_m: Vec2
    z_m: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Distractor:
    """A box coloured like class `colour_of` with an unrelated texture (seed)."""

    id: str
    colour_of: str
    texture_seed: int
    position_m: Vec2
    z_m: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class RobotSpec:
    """The robot's start/goal pose, motion limits and the clearances both sides use.

    ``radius_m``: the footprint the planner keeps free around the robot (path inflation).
    ``clearance_margin_m``: how much of that the robot may lose before it refuses a path
    (robot_io refuses closer than ``radius_m - clearance_margin_m`` to anything it knows).
    The map misses what the LRF plane misses, and a planned path is cell-accurate: a table
    top overhangs its legs (all the LRF sees) by 0.055 m, a cell centre is up to half a cell
    diagonal (0.035 m at 0.05 m cells) from the true point: 0.1 m covers both.
    ``capture_s``: dwell for one scan + image of a look-around or observation.
    """

    start_m: Vec2
    start_yaw_rad: float
    goal_m: Vec2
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
class ClassPrior:
    """Prior knowledge about one object class (paper Table I) and its box size."""

    value: float
    expected_number: float
    size_m: Vec3


@dataclass(frozen=True)
class PlannerParams:
    """Planner parameters the paper leaves open; placeholders documented per scenario."""

    t_verify_s: float = 3.0
    t_map_s: float = 10.0
    k_area: float = 185.0
    k_limit: float = 0.01
    t_limit_s: float = 60.0
    max_recognisable_range_m: float = 3.0
    inlier_threshold: int = 12
    extra: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class KnownCandidate:
    """An object candidate known beforehand (offline order planning)."""

    id: str
    class_name: str
    position_m: Vec2


@dataclass(frozen=True)
class KnownRegion:
    """An unknown region known beforehand, with optional entry points."""

    id: str
    polygon_m: tuple[Vec2, ...]
    entry_points_m: tuple[Vec2, ...] = ()

    @property
    def area_m2(self) -> float:
        """Area of the region polygon."""
        return abs(geo.polygon_area_m2(self.polygon_m))


@dataclass(frozen=True)
class Known:
    """A known planning state: candidates and unknown regions."""

    candidates: tuple[KnownCandidate, ...] = ()
    regions: tuple[KnownRegion, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A whole scenario: world, robot, sensors, prior knowledge, planner parameters."""

    name: str
    description: str
    seed: int
    room: Room
    walls: tuple[Wall, ...]
    furniture: tuple[Furniture, ...]
    objects: tuple[TargetObject, ...]
    distractors: tuple[Distractor, ...]
    robot: RobotSpec
    sensors: Sensors
    classes: Mapping[str, ClassPrior]
    planner: PlannerParams
    known: Known | None = None
    source: str = ""

    def wall_segments(self) -> list[Wall]:
        """All walls as centre-line segments: the outline (split at the door) + partitions.

        Outline walls are pushed outward by half their thickness so that their inner face
        lies on the outline; their ends are extended to close the corners.
        """
        return outline_walls(self.room) + list(self.walls)

    def object_size_m(self, class_name: str) -> Vec3:
        """Box size of a class."""
        return self.classes[class_name].size_m


# ----------------------------------------------------------------------------------------
# derived geometry


def outline_walls(room: Room) -> list[Wall]:
    """The room outline as wall segments (centre lines), with the door gap cut out."""
    t = room.wall_thickness_m
    pts = [np.asarray(p, dtype=float) for p in room.outline_m]
    out: list[Wall] = []
    for i in range(len(pts)):
        a, b = pts[i], pts[(i + 1) % len(pts)]
        d = (b - a) / np.linalg.norm(b - a)
        normal_out = np.array([d[1], -d[0]])  # right of a CCW edge = outside
        a2 = a - d * t + normal_out * t / 2.0
        b2 = b + d * t + normal_out * t / 2.0
        pieces = [(a2, b2)]
        door = room.door
        if door is not None and _on_edge(door.center_m, a, b):
            c = np.asarray(door.center_m, dtype=float) + normal_out * t / 2.0
            gap_a, gap_b = c - d * door.width_m / 2.0, c + d * door.width_m / 2.0
            pieces = [(a2, gap_a), (gap_b, b2)]
        for p, q in pieces:
            if np.linalg.norm(q - p) > 1e-6:
                out.append(Wall(_v2(p), _v2(q), t, room.wall_height_m))
    return out


def _on_edge(pt: Vec2, a: np.ndarray, b: np.ndarray, tol_m: float = 1e-3) -> bool:
    return geo.point_segment_distance_m(pt, tuple(a), tuple(b)) <= tol_m


def _v2(p: np.ndarray) -> Vec2:
    return (float(p[0]), float(p[1]))


# ----------------------------------------------------------------------------------------
# loading and parsing


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A bare name maps to `sim/scenarios/<name>.toml`; anything else is a path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or len(p.parts) > 1:
        return p
    return SCENARIO_DIR / f"{name_or_path}.toml"


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in `sim/scenarios/`."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario by name or path (see `sim/scenarios/README.md`)."""
    path = resolve_scenario_path(name_or_path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path} (known: {list_scenarios()})")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from exc
    return parse_scenario(data, source=str(path))


def parse_scenario(data: Mapping[str, Any], source: str = "") -> Scenario:
    """Build and validate a Scenario from a parsed TOML dict."""
    if not isinstance(data, Mapping):
        raise ScenarioError("scenario: expected a table")
    name = _str(data, "name", "name")
    description = _str(data, "description", "description", default="")
    seed = _int(data, "seed", "seed", default=0)

    room = _parse_room(_table(data, "room", "room"))
    walls = tuple(
        _parse_wall(w, f"walls[{i}]") for i, w in enumerate(_array(data, "walls", "walls"))
    )
    furniture = tuple(
        _parse_furniture(f, f"furniture[{i}]")
        for i, f in enumerate(_array(data, "furniture", "furniture"))
    )
    classes = _parse_classes(_table(_table(data, "prior", "prior"), "classes", "prior.classes"))
    objects = tuple(
        _parse_object(o, f"objects[{i}]", classes)
        for i, o in enumerate(_array(data, "objects", "objects"))
    )
    distractors = tuple(
        _parse_distractor(d, f"distractors[{i}]", i, classes)
        for i, d in enumerate(_array(data, "distractors", "distractors"))
    )
    robot = _parse_robot(_table(data, "robot", "robot"))
    sensors = _parse_sensors(_table(data, "sensors", "sensors", default={}))
    planner = _parse_planner(_table(data, "planner", "planner", default={}))
    known = None
    if "known" in data:
        known = _parse_known(_table(data, "known", "known"), classes)

    ids = [o.id for o in objects] + [d.id for d in distractors]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:
        raise ScenarioError(f"objects/distractors: duplicate id(s) {sorted(dup)}")

    scenario = Scenario(
        name=name,
        description=description,
        seed=seed,
        room=room,
        walls=walls,
        furniture=furniture,
        objects=objects,
        distractors=distractors,
        robot=robot,
        sensors=sensors,
        classes=MappingProxyType(dict(classes)),
        planner=planner,
        known=known,
        source=source,
    )
    validate_layout(scenario)
    return scenario


# ----------------------------------------------------------------------------------------
# typed getters


def _table(d: Mapping[str, Any], key: str, path: str, default: Any = None) -> Mapping[str, Any]:
    if key not in d:
        if default is not None:
            return default
        raise ScenarioError(f"{path}: missing table")
    v = d[key]
    if not isinstance(v, Mapping):
        raise ScenarioError(f"{path}: expected a table, got {type(v).__name__}")
    return v


def _array(d: Mapping[str, Any], key: str, path: str) -> list[Mapping[str, Any]]:
    v = d.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, Mapping) for x in v):
        raise ScenarioError(f"{path}: expected an array of tables ([[{key}]])")
    return v


def _str(d: Mapping[str, Any], key: str, path: str, default: str | None = None) -> str:
    if key not in d:
        if default is None:
            raise ScenarioError(f"{path}: missing")
        return default
    v = d[key]
    if not isinstance(v, str) or (default is None and not v):
        raise ScenarioError(f"{path}: expected a non-empty string, got {v!r}")
    return v


def _float(
    d: Mapping[str, Any],
    key: str,
    path: str,
    default: float | None = None,
    *,
    positive: bool = False,
    non_negative: bool = False,
) -> float:
    if key not in d:
        if default is None:
            raise ScenarioError(f"{path}: missing")
        return float(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{path}: expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ScenarioError(f"{path}: must be finite, got {v}")
    if positive and v <= 0.0:
        raise ScenarioError(f"{path}: must be > 0, got {v}")
    if non_negative and v < 0.0:
        raise ScenarioError(f"{path}: must be >= 0, got {v}")
    return v


def _int(d: Mapping[str, Any], key: str, path: str, default: int | None = None) -> int:
    if key not in d:
        if default is None:
            raise ScenarioError(f"{path}: missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise ScenarioError(f"{path}: expected an integer, got {v!r}")
    return v


def _vec(v: Any, n: int, path: str, *, positive: bool = False) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        raise ScenarioError(f"{path}: expected a list of {n} numbers, got {v!r}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ScenarioError(f"{path}[{i}]: expected a finite number, got {x!r}")
        if positive and x <= 0:
            raise ScenarioError(f"{path}[{i}]: must be > 0, got {x!r}")
        out.append(float(x))
    return tuple(out)


def _vec_key(d: Mapping[str, Any], key: str, n: int, path: str, **kw: Any) -> tuple[float, ...]:
    if key not in d:
        raise ScenarioError(f"{path}: missing")
    return _vec(d[key], n, path, **kw)


def _poly(v: Any, path: str, min_points: int = 3) -> tuple[Vec2, ...]:
    if not isinstance(v, list) or len(v) < min_points:
        raise ScenarioError(f"{path}: expected a list of >= {min_points} [x, y] points")
    return tuple(_vec(p, 2, f"{path}[{i}]") for i, p in enumerate(v))  # type: ignore[misc]


# ----------------------------------------------------------------------------------------
# sections


def _parse_room(d: Mapping[str, Any]) -> Room:
    outline = _poly(d.get("outline_m"), "room.outline_m")
    area = geo.polygon_area_m2(outline)
    if area <= 0:
        raise ScenarioError(f"room.outline_m: must be counter-clockwise with area > 0 ({area})")
    door = None
    if "door" in d:
        dd = _table(d, "door", "room.door")
        center = _vec_key(dd, "center_m", 2, "room.door.center_m")
        width = _float(dd, "width_m", "room.door.width_m", positive=True)
        edges = [(outline[i], outline[(i + 1) % len(outline)]) for i in range(len(outline))]
        on = [e for e in edges if geo.point_segment_distance_m(center, *e) <= 1e-3]
        if not on:
            raise ScenarioError("room.door.center_m: must lie on an edge of room.outline_m")
        a, b = on[0]
        half = width / 2.0
        if math.dist(a, center) < half or math.dist(b, center) < half:
            raise ScenarioError("room.door.width_m: the door does not fit on its outline edge")
        door = Door(center, width)  # type: ignore[arg-type]
    return Room(
        outline_m=outline,
        wall_height_m=_float(d, "wall_height_m", "room.wall_height_m", 2.0, positive=True),
        wall_thickness_m=_float(
            d, "wall_thickness_m", "room.wall_thickness_m", 0.1, positive=True
        ),
        door=door,
    )


def _parse_wall(d: Mapping[str, Any], path: str) -> Wall:
    a = _vec_key(d, "from_m", 2, f"{path}.from_m")
    b = _vec_key(d, "to_m", 2, f"{path}.to_m")
    if math.dist(a, b) < 1e-3:
        raise ScenarioError(f"{path}: from_m and to_m coincide")
    return Wall(
        a,  # type: ignore[arg-type]
        b,  # type: ignore[arg-type]
        _float(d, "thickness_m", f"{path}.thickness_m", 0.1, positive=True),
        _float(d, "height_m", f"{path}.height_m", 2.0, positive=True),
    )


def _parse_furniture(d: Mapping[str, Any], path: str) -> Furniture:
    return Furniture(
        kind=_str(d, "kind", f"{path}.kind", default="box"),
        center_m=_vec_key(d, "center_m", 2, f"{path}.center_m"),  # type: ignore[arg-type]
        size_m=_vec_key(d, "size_m", 3, f"{path}.size_m", positive=True),  # type: ignore[arg-type]
        yaw_rad=_float(d, "yaw_rad", f"{path}.yaw_rad", 0.0),
    )


def _parse_classes(d: Mapping[str, Any]) -> dict[str, ClassPrior]:
    if not d:
        raise ScenarioError("prior.classes: at least one class is required")
    out = {}
    for name, c in d.items():
        path = f"prior.classes.{name}"
        if name not in CLASS_COLOURS:
            raise ScenarioError(f"{path}: no colour/texture for class {name!r}; "
                                f"known: {sorted(CLASS_COLOURS)}")
        if not isinstance(c, Mapping):
            raise ScenarioError(f"{path}: expected a table")
        out[name] = ClassPrior(
            value=_float(c, "value", f"{path}.value", non_negative=True),
            expected_number=_float(c, "expected_number", f"{path}.expected_number",
                                   non_negative=True),
            size_m=_vec_key(c, "size_m", 3, f"{path}.size_m", positive=True),  # type: ignore[arg-type]
        )
    return out


def _class_key(d: Mapping[str, Any], key: str, path: str, classes: Mapping[str, Any]) -> str:
    c = _str(d, key, path)
    if c not in classes:
        raise ScenarioError(f"{path}: unknown class {c!r}; [prior.classes] has {sorted(classes)}")
    return c


def _parse_object(d: Mapping[str, Any], path: str, classes: Mapping[str, Any]) -> TargetObject:
    return TargetObject(
        id=_str(d, "id", f"{path}.id"),
        class_name=_class_key(d, "class", f"{path}.class", classes),
        position_m=_vec_key(d, "position_m", 2, f"{path}.position_m"),  # type: ignore[arg-type]
        z_m=_float(d, "z_m", f"{path}.z_m", 0.0, non_negative=True),
        yaw_rad=_float(d, "yaw_rad", f"{path}.yaw_rad", 0.0),
    )


def _parse_distractor(
    d: Mapping[str, Any], path: str, index: int, classes: Mapping[str, Any]
) -> Distractor:
    return Distractor(
        id=_str(d, "id", f"{path}.id", default=f"distractor{index}"),
        colour_of=_class_key(d, "colour_of", f"{path}.colour_of", classes),
        texture_seed=_int(d, "texture_seed", f"{path}.texture_seed"),
        position_m=_vec_key(d, "position_m", 2, f"{path}.position_m"),  # type: ignore[arg-type]
        z_m=_float(d, "z_m", f"{path}.z_m", 0.0, non_negative=True),
        yaw_rad=_float(d, "yaw_rad", f"{path}.yaw_rad", 0.0),
    )


def _parse_robot(d: Mapping[str, Any]) -> RobotSpec:
    start = _vec_key(d, "start_m", 2, "robot.start_m")
    goal = _vec(d["goal_m"], 2, "robot.goal_m") if "goal_m" in d else start
    return RobotSpec(
        start_m=start,  # type: ignore[arg-type]
        start_yaw_rad=_float(d, "start_yaw_rad", "robot.start_yaw_rad", 0.0),
        goal_m=goal,  # type: ignore[arg-type]
        v_robot_m_s=_float(d, "v_robot_m_s", "robot.v_robot_m_s", 0.25, positive=True),
        yaw_rate_rad_s=_float(d, "yaw_rate_rad_s", "robot.yaw_rate_rad_s", 0.5, positive=True),
        radius_m=_float(d, "radius_m", "robot.radius_m", 0.3, positive=True),
        clearance_margin_m=_float(d, "clearance_margin_m", "robot.clearance_margin_m", 0.1,
                                  non_negative=True),
        capture_s=_float(d, "capture_s", "robot.capture_s", 0.5, positive=True),
    )


def _parse_sensors(d: Mapping[str, Any]) -> Sensors:
    lrf_d = _table(d, "lrf", "sensors.lrf", default={})
    p = "sensors.lrf"
    lrf = LrfSpec(
        height_m=_float(lrf_d, "height_m", f"{p}.height_m", 0.3, positive=True),
        fov_deg=_float(lrf_d, "fov_deg", f"{p}.fov_deg", 270.0, positive=True),
        step_deg=_float(lrf_d, "step_deg", f"{p}.step_deg", 0.25, positive=True),
        range_min_m=_float(lrf_d, "range_min_m", f"{p}.range_min_m", 0.1, non_negative=True),
        range_max_m=_float(lrf_d, "range_max_m", f"{p}.range_max_m", 10.0, positive=True),
        noise_sigma_m=_float(lrf_d, "noise_sigma_m", f"{p}.noise_sigma_m", 0.01,
                             non_negative=True),
        rate_hz=_float(lrf_d, "rate_hz", f"{p}.rate_hz", 10.0, positive=True),
    )
    if lrf.fov_deg > 360.0:
        raise ScenarioError(f"{p}.fov_deg: must be <= 360, got {lrf.fov_deg}")
    if lrf.range_min_m >= lrf.range_max_m:
        raise ScenarioError(f"{p}.range_min_m: must be < range_max_m")
    if lrf.n_beams > 20000:
        raise ScenarioError(f"{p}.step_deg: too many beams ({lrf.n_beams})")
    cam_d = _table(d, "camera", "sensors.camera", default={})
    p = "sensors.camera"
    cam = CameraSpec(
        height_m=_float(cam_d, "height_m", f"{p}.height_m", 1.4, positive=True),
        width_px=_int(cam_d, "width_px", f"{p}.width_px", 640),
        height_px=_int(cam_d, "height_px", f"{p}.height_px", 480),
        hfov_deg=_float(cam_d, "hfov_deg", f"{p}.hfov_deg", 60.0, positive=True),
        rate_walking_hz=_float(cam_d, "rate_walking_hz", f"{p}.rate_walking_hz", 1.0,
                               positive=True),
        depth_noise_k=_float(cam_d, "depth_noise_k", f"{p}.depth_noise_k", 0.005,
                             non_negative=True),
        tilt_deg=_float(cam_d, "tilt_deg", f"{p}.tilt_deg", -15.0),
        supersample=_int(cam_d, "supersample", f"{p}.supersample", 1),
    )
    if not 1 <= cam.supersample <= 4:
        raise ScenarioError(f"{p}.supersample: must be 1..4")
    if not -80.0 <= cam.tilt_deg <= 80.0:
        raise ScenarioError(f"{p}.tilt_deg: must be in -80..80")
    for key in ("width_px", "height_px"):
        if not 16 <= getattr(cam, key) <= 4096:
            raise ScenarioError(f"{p}.{key}: must be in 16..4096")
    if cam.hfov_deg >= 170.0:
        raise ScenarioError(f"{p}.hfov_deg: must be < 170")
    odo_d = _table(d, "odometry", "sensors.odometry", default={})
    odo = OdometrySpec(
        drift_sigma_per_m=_float(odo_d, "drift_sigma_per_m", "sensors.odometry.drift_sigma_per_m",
                                 0.0, non_negative=True)
    )
    return Sensors(lrf=lrf, camera=cam, odometry=odo)


_PLANNER_FLOATS = ("t_verify_s", "t_map_s", "k_area", "k_limit", "t_limit_s",
                   "max_recognisable_range_m")


def _parse_planner(d: Mapping[str, Any]) -> PlannerParams:
    defaults = PlannerParams()
    kw: dict[str, Any] = {}
    for key in _PLANNER_FLOATS:
        kw[key] = _float(d, key, f"planner.{key}", getattr(defaults, key), non_negative=True)
    kw["inlier_threshold"] = _int(d, "inlier_threshold", "planner.inlier_threshold",
                                  defaults.inlier_threshold)
    extra = {}
    for k, v in d.items():
        if k in kw:
            continue
        if isinstance(v, float) and not math.isfinite(v):
            raise ScenarioError(f"planner.{k}: must be finite, got {v}")
        extra[k] = v
    return PlannerParams(**kw, extra=MappingProxyType(extra))


def _parse_known(d: Mapping[str, Any], classes: Mapping[str, Any]) -> Known:
    cands = []
    for i, c in enumerate(_array(d, "candidates", "known.candidates")):
        p = f"known.candidates[{i}]"
        cands.append(KnownCandidate(
            id=_str(c, "id", f"{p}.id"),
            class_name=_class_key(c, "class", f"{p}.class", classes),
            position_m=_vec_key(c, "position_m", 2, f"{p}.position_m"),  # type: ignore[arg-type]
        ))
    regions = []
    for i, r in enumerate(_array(d, "regions", "known.regions")):
        p = f"known.regions[{i}]"
        poly = _poly(r.get("polygon_m"), f"{p}.polygon_m")
        if abs(geo.polygon_area_m2(poly)) < 1e-6:
            raise ScenarioError(f"{p}.polygon_m: zero area")
        entries: tuple[Vec2, ...] = ()
        if "entry_points_m" in r:
            entries = _poly(r["entry_points_m"], f"{p}.entry_points_m", min_points=1)
        regions.append(KnownRegion(_str(r, "id", f"{p}.id"), poly, entries))
    ids = [c.id for c in cands] + [r.id for r in regions]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:
        raise ScenarioError(f"known: duplicate id(s) {sorted(dup)}")
    return Known(tuple(cands), tuple(regions))


# ----------------------------------------------------------------------------------------
# layout validation

_SUPPORT_TOL_M = 0.02


def validate_layout(s: Scenario) -> None:
    """Raise ScenarioError if the layout is physically impossible.

    Checks: partitions and furniture inside the room; boxes not overlapping walls; boxes
    above the floor resting on a piece of furniture whose top is at z_m; start and goal
    inside the room with the robot's radius clear of walls, furniture and boxes; known
    candidates, regions and entry points inside the room.
    """
    outline = s.room.outline_m
    walls = s.wall_segments()

    def inside(pt: Vec2) -> bool:
        return geo.point_in_polygon(pt, outline)

    def wall_clearance(pt: Vec2) -> float:
        return min(
            geo.point_segment_distance_m(pt, w.from_m, w.to_m) - w.thickness_m / 2.0 for w in walls
        )

    for i, w in enumerate(s.walls):
        for key, p in (("from_m", w.from_m), ("to_m", w.to_m)):
            if not inside(p) and _dist_to_outline(p, outline) > w.thickness_m:
                raise ScenarioError(f"walls[{i}].{key}: outside the room")

    furn_rects = []
    for i, f in enumerate(s.furniture):
        corners = geo.rect_corners(f.center_m, f.size_m[:2], f.yaw_rad)
        if not all(inside(tuple(c)) for c in corners):
            raise ScenarioError(f"furniture[{i}].center_m: the footprint leaves the room")
        for j, w in enumerate(s.walls):
            if geo.segment_rect_distance_m(w.from_m, w.to_m, corners) < w.thickness_m / 2.0:
                raise ScenarioError(f"furniture[{i}].center_m: overlaps walls[{j}]")
        furn_rects.append(corners)

    boxes: list[tuple[str, np.ndarray]] = []
    items = [(f"objects[{i}]", o.class_name, o) for i, o in enumerate(s.objects)]
    items += [(f"distractors[{i}]", d.colour_of, d) for i, d in enumerate(s.distractors)]
    for path, cls, o in items:
        size = s.classes[cls].size_m
        corners = geo.rect_corners(o.position_m, size[:2], o.yaw_rad)
        if not inside(o.position_m):
            raise ScenarioError(f"{path}.position_m: outside the room")
        for j, w in enumerate(walls):
            if geo.segment_rect_distance_m(w.from_m, w.to_m, corners) < w.thickness_m / 2.0:
                raise ScenarioError(f"{path}.position_m: the box overlaps a wall (wall #{j})")
        if o.z_m > _SUPPORT_TOL_M:
            tops = [
                k for k, f in enumerate(s.furniture)
                if abs(f.size_m[2] - o.z_m) <= _SUPPORT_TOL_M
                and geo.point_in_polygon(o.position_m, [tuple(c) for c in furn_rects[k]])
            ]
            if not tops:
                raise ScenarioError(f"{path}.z_m: {o.z_m} m but no furniture top at that "
                                    "height under the box")
        else:
            for k, fr in enumerate(furn_rects):
                if any(geo.point_in_polygon(tuple(c), [tuple(x) for x in fr]) for c in corners):
                    raise ScenarioError(f"{path}.position_m: on the floor inside furniture[{k}]")
        for other_path, oc in boxes:
            if any(geo.point_in_polygon(tuple(c), [tuple(x) for x in oc]) for c in corners) or any(
                geo.point_in_polygon(tuple(c), [tuple(x) for x in corners]) for c in oc
            ):
                if abs(o.z_m - _z_of(s, other_path)) < 1e-6:
                    raise ScenarioError(f"{path}.position_m: overlaps {other_path}")
        boxes.append((path, corners))

    r = s.robot.radius_m
    for key, p in (("start_m", s.robot.start_m), ("goal_m", s.robot.goal_m)):
        if not inside(p):
            raise ScenarioError(f"robot.{key}: outside the room")
        if wall_clearance(p) < r:
            raise ScenarioError(f"robot.{key}: within robot.radius_m of a wall")
        for k, fr in enumerate(furn_rects):
            if geo.point_rect_distance_m(p, fr) < r:
                raise ScenarioError(f"robot.{key}: within robot.radius_m of furniture[{k}]")
        for bp, bc in boxes:
            if geo.point_rect_distance_m(p, bc) < r:
                raise ScenarioError(f"robot.{key}: within robot.radius_m of {bp}")

    if s.known is not None:
        for i, c in enumerate(s.known.candidates):
            if not inside(c.position_m):
                raise ScenarioError(f"known.candidates[{i}].position_m: outside the room")
        for i, reg in enumerate(s.known.regions):
            for j, p in enumerate(reg.polygon_m):
                if not inside(p) and _dist_to_outline(p, outline) > 1e-3:
                    raise ScenarioError(f"known.regions[{i}].polygon_m[{j}]: outside the room")
            for j, p in enumerate(reg.entry_points_m):
                if not inside(p):
                    raise ScenarioError(f"known.regions[{i}].entry_points_m[{j}]: outside the room")


def _z_of(s: Scenario, path: str) -> float:
    kind, idx = path.split("[")
    i = int(idx.rstrip("]"))
    return s.objects[i].z_m if kind == "objects" else s.distractors[i].z_m


def _dist_to_outline(p: Vec2, outline: tuple[Vec2, ...]) -> float:
    n = len(outline)
    return min(geo.point_segment_distance_m(p, outline[i], outline[(i + 1) % n]) for i in range(n))
