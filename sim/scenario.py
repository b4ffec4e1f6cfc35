"""Scenario files (`sim/scenarios/*.toml`): a world the simulator builds + a mission file.

The format is specified in `sim/scenarios/README.md`. A scenario's world (room, walls,
furniture, target objects, distractors; `[known]` for offline planning) is the truth the
simulator builds; its ``mission`` key names the mission file (`services/mission/README.md`)
that tells the robot what it knows: catalog, room prior, robot, planner. Services read only
the mission; the simulator textures the objects with the catalog's reference images.

:func:`load_scenario` accepts a bare name (resolved to `sim/scenarios/<name>.toml`) or a path
and raises :class:`ScenarioError` naming the offending key (``objects[1].position_m``,
``mission.catalog.A.size_m[1]``) on any bad input: the schema (pydantic, as the mission's)
checks types, ranges and unknown keys; :func:`validate_layout` the geometry (objects inside
walls or floating in the air, a start pose that is not free). :func:`parse_scenario` does the
same for a dict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, ValidationError, model_validator

from services.mission.load import (
    MissionError,
    list_shipped,
    load_mission,
    parse_mission,
    read_toml,
    resolve_shipped,
)
from services.mission.schema import (
    ClassName,
    Finite,
    NonEmpty,
    NonNegative,
    Positive,
    PositiveVec3,
    Table,
    Vec2,
    as_tuples,
    ccw_outline_problem,
    error_line,
)
from services.mission.types import (  # noqa: F401  (re-exported: the simulator's names)
    CameraSpec,
    CatalogClass,
    ClassPrior,
    LrfSpec,
    Mission,
    OdometrySpec,
    PlannerParams,
    RobotSpec,
    Sensors,
)
from sim import geometry as geo

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"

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
    """A whole scenario: the world the simulator builds and the mission the robot is told
    (``robot``, ``sensors``, ``classes`` and ``planner`` are the mission's)."""

    name: str
    description: str
    seed: int
    room: Room
    walls: tuple[Wall, ...]
    furniture: tuple[Furniture, ...]
    objects: tuple[TargetObject, ...]
    distractors: tuple[Distractor, ...]
    mission: Mission
    known: Known | None = None
    source: str = field(default="", compare=False)

    @property
    def robot(self) -> RobotSpec:
        """The robot (the mission's: the simulator builds the robot it describes)."""
        return self.mission.robot

    @property
    def sensors(self) -> Sensors:
        """The robot's sensors (the mission's)."""
        return self.mission.sensors

    @property
    def classes(self) -> Mapping[str, CatalogClass]:
        """The mission's catalog: value, expected number, size and images per class."""
        return self.mission.catalog

    @property
    def planner(self) -> PlannerParams:
        """The mission's [planner] table."""
        return self.mission.planner

    def with_mission(self, **changes: Any) -> Scenario:
        """The same world with the mission's fields ``changes`` replaced (robot=, sensors=,
        planner=, catalog=)."""
        return replace(self, mission=replace(self.mission, **changes))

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
# the world's schema (pydantic: types, ranges, unknown keys; geometry is validate_layout's)


class DoorTable(Table):
    center_m: Vec2
    width_m: Positive


class RoomTable(Table):
    outline_m: tuple[Vec2, ...]
    wall_height_m: Positive = 2.0
    wall_thickness_m: Positive = 0.1
    door: DoorTable | None = None

    @model_validator(mode="after")
    def _ccw(self) -> RoomTable:
        problem = ccw_outline_problem(self.outline_m)
        if problem:
            raise ValueError(f"outline_m: {problem}")
        return self


class WallTable(Table):
    from_m: Vec2
    to_m: Vec2
    thickness_m: Positive = 0.1
    height_m: Positive = 2.0


class FurnitureTable(Table):
    kind: NonEmpty = "box"
    center_m: Vec2
    size_m: PositiveVec3
    yaw_rad: Finite = 0.0


class ObjectTable(Table):
    id: NonEmpty
    class_: ClassName = Field(alias="class")
    position_m: Vec2
    z_m: NonNegative = 0.0
    yaw_rad: Finite = 0.0


class DistractorTable(Table):
    id: NonEmpty | None = None
    colour_of: ClassName
    texture_seed: int
    position_m: Vec2
    z_m: NonNegative = 0.0
    yaw_rad: Finite = 0.0


class KnownCandidateTable(Table):
    id: NonEmpty
    class_: ClassName = Field(alias="class")
    position_m: Vec2


class KnownRegionTable(Table):
    id: NonEmpty
    polygon_m: Annotated[tuple[Vec2, ...], Field(min_length=3)]
    entry_points_m: Annotated[tuple[Vec2, ...], Field(min_length=1)] | None = None


class KnownTable(Table):
    candidates: tuple[KnownCandidateTable, ...] = ()
    regions: tuple[KnownRegionTable, ...] = ()


class ScenarioFile(Table):
    """A scenario file: the world, and its mission (a file path, or an inline table)."""

    name: NonEmpty
    description: str = ""
    seed: int = 0
    mission: NonEmpty | dict[str, Any]
    room: RoomTable
    walls: tuple[WallTable, ...] = ()
    furniture: tuple[FurnitureTable, ...] = ()
    objects: tuple[ObjectTable, ...] = ()
    distractors: tuple[DistractorTable, ...] = ()
    known: KnownTable | None = None


# ----------------------------------------------------------------------------------------
# loading and parsing


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A bare name maps to `sim/scenarios/<name>.toml`; anything else is a path."""
    return resolve_shipped(name_or_path, SCENARIO_DIR)


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in `sim/scenarios/`."""
    return list_shipped(SCENARIO_DIR)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario by name or path (see `sim/scenarios/README.md`)."""
    path = resolve_scenario_path(name_or_path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path} (known: {list_scenarios()})")
    try:
        data = read_toml(path, "scenario")
    except MissionError as exc:
        raise ScenarioError(str(exc)) from None
    return parse_scenario(data, source=str(path), base_dir=path.parent)


def parse_scenario(data: Mapping[str, Any], source: str = "",
                   base_dir: str | Path | None = None, *,
                   mission: Mission | None = None) -> Scenario:
    """Build and validate a Scenario from a parsed TOML dict. Its ``mission`` is a file path
    (relative to ``base_dir``, default `sim/scenarios/`) or an inline table; ``mission=``
    gives the Mission object instead (the dict's key is then optional)."""
    if not isinstance(data, Mapping):
        raise ScenarioError("scenario: expected a table")
    if mission is not None and "mission" not in data:
        data = {**data, "mission": "given"}
    try:
        f = ScenarioFile.model_validate(as_tuples(data), by_alias=True)
    except ValidationError as exc:
        raise ScenarioError(error_line(exc)) from None
    base = Path(base_dir) if base_dir is not None else SCENARIO_DIR
    if mission is None:
        mission = _mission_of(data["mission"], base)

    room = _room(f.room)
    walls = tuple(Wall(w.from_m, w.to_m, float(w.thickness_m), float(w.height_m))
                  for w in f.walls)
    for i, w in enumerate(walls):
        if math.dist(w.from_m, w.to_m) < 1e-3:
            raise ScenarioError(f"walls[{i}]: from_m and to_m coincide")
    catalog = mission.catalog

    def class_of(name: str, key: str) -> str:
        if name not in catalog:
            raise ScenarioError(f"{key}: unknown class {name!r}; the mission's catalog has "
                                f"{sorted(catalog)}")
        return name

    objects = tuple(TargetObject(o.id, class_of(o.class_, f"objects[{i}].class"),
                                 _v(o.position_m), float(o.z_m), float(o.yaw_rad))
                    for i, o in enumerate(f.objects))
    distractors = tuple(
        Distractor(d.id or f"distractor{i}", class_of(d.colour_of, f"distractors[{i}].colour_of"),
                   int(d.texture_seed), _v(d.position_m), float(d.z_m), float(d.yaw_rad))
        for i, d in enumerate(f.distractors))
    ids = [o.id for o in objects] + [d.id for d in distractors]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:
        raise ScenarioError(f"objects/distractors: duplicate id(s) {sorted(dup)}")
    known = None if f.known is None else _known(f.known, class_of)
    scenario = Scenario(
        name=f.name, description=f.description, seed=int(f.seed), room=room, walls=walls,
        furniture=tuple(Furniture(x.kind, _v(x.center_m), tuple(float(v) for v in x.size_m),
                                  float(x.yaw_rad)) for x in f.furniture),  # type: ignore[arg-type]
        objects=objects, distractors=distractors, mission=mission, known=known, source=source)
    validate_layout(scenario)
    return scenario


def tell_mission(s: Scenario, mission: Mission) -> Scenario:
    """The same world with another mission told to its robot (``eis up --mission``),
    checked as a scenario is: every box's class in the catalog, the start pose free."""
    classes = [(f"objects[{i}].class", o.class_name) for i, o in enumerate(s.objects)]
    classes += [(f"distractors[{i}].colour_of", d.colour_of) for i, d in enumerate(s.distractors)]
    for key, name in classes:
        if name not in mission.catalog:
            raise ScenarioError(f"{key}: unknown class {name!r}; the mission's catalog has "
                                f"{sorted(mission.catalog)}")
    out = replace(s, mission=mission)
    validate_layout(out)
    return out


def _mission_of(ref: str | Mapping[str, Any], base: Path) -> Mission:
    """The scenario's mission: a file (relative to the scenario's folder) or a table."""
    try:
        if isinstance(ref, str):
            p = Path(ref)
            return load_mission(p if p.is_absolute() else base / p)
        return parse_mission(ref, base_dir=base, key_prefix="mission.")
    except MissionError as exc:
        raise ScenarioError(f"mission: {exc}" if isinstance(ref, str) else str(exc)) from None


def _v(p: tuple[float, ...]) -> Vec2:
    return (float(p[0]), float(p[1]))


def _room(r: RoomTable) -> Room:
    outline = tuple(_v(p) for p in r.outline_m)
    door = None
    if r.door is not None:
        center, width = _v(r.door.center_m), float(r.door.width_m)
        edges = [(outline[i], outline[(i + 1) % len(outline)]) for i in range(len(outline))]
        on = [e for e in edges if geo.point_segment_distance_m(center, *e) <= 1e-3]
        if not on:
            raise ScenarioError("room.door.center_m: must lie on an edge of room.outline_m")
        a, b = on[0]
        if math.dist(a, center) < width / 2.0 or math.dist(b, center) < width / 2.0:
            raise ScenarioError("room.door.width_m: the door does not fit on its outline edge")
        door = Door(center, width)
    return Room(outline, float(r.wall_height_m), float(r.wall_thickness_m), door)


def _known(k: KnownTable, class_of: Any) -> Known:
    cands = tuple(KnownCandidate(c.id, class_of(c.class_, f"known.candidates[{i}].class"),
                                 _v(c.position_m)) for i, c in enumerate(k.candidates))
    regions = []
    for i, r in enumerate(k.regions):
        poly = tuple(_v(p) for p in r.polygon_m)
        if abs(geo.polygon_area_m2(poly)) < 1e-6:
            raise ScenarioError(f"known.regions[{i}].polygon_m: zero area")
        regions.append(KnownRegion(r.id, poly, tuple(_v(p) for p in r.entry_points_m or ())))
    ids = [c.id for c in cands] + [r.id for r in regions]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:
        raise ScenarioError(f"known: duplicate id(s) {sorted(dup)}")
    return Known(cands, tuple(regions))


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
            raise ScenarioError(f"mission.robot.{key}: outside the room")
        if wall_clearance(p) < r:
            raise ScenarioError(f"mission.robot.{key}: within robot.radius_m of a wall")
        for k, fr in enumerate(furn_rects):
            if geo.point_rect_distance_m(p, fr) < r:
                raise ScenarioError(
                    f"mission.robot.{key}: within robot.radius_m of furniture[{k}]")
        for bp, bc in boxes:
            if geo.point_rect_distance_m(p, bc) < r:
                raise ScenarioError(f"mission.robot.{key}: within robot.radius_m of {bp}")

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
