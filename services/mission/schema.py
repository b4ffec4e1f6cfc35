"""The mission file's schema (pydantic): types, ranges and unknown keys, checked by key.

The format is documented in ``services/mission/README.md``. Every table forbids unknown
keys; numbers are strict (``"1"`` and ``true`` are not numbers) and finite. The [planner]
table accepts the mission's own keys (below) and every field of the planner core's
``PlannerParams`` (derived from the dataclass, so a new core parameter is a valid key at
once). :func:`error_line` turns a pydantic error into the one line the tools print.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, fields
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, model_validator

from services.mission.types import CORE_PLANNER_KEYS, FACE_NAMES
from services.planner.core.types import PlannerParams as CorePlannerParams

STRICT = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)

Finite = float
Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]
Vec2 = tuple[float, float]
PositiveVec3 = tuple[Positive, Positive, Positive]
ClassName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")]
NonEmpty = Annotated[str, Field(min_length=1)]


class Table(BaseModel):
    """A TOML table: strict types, no unknown keys, finite numbers."""

    model_config = STRICT


def ccw_outline_problem(points: Sequence[Sequence[float]]) -> str | None:
    """Why a polygon cannot be a room outline (fewer than 3 points, clockwise), or None."""
    if len(points) < 3:
        return "expected a list of >= 3 [x, y] points"
    x = [float(p[0]) for p in points]
    y = [float(p[1]) for p in points]
    n = len(points)
    area = 0.5 * sum(x[i] * y[(i + 1) % n] - x[(i + 1) % n] * y[i] for i in range(n))
    if not area > 0:
        return f"must be counter-clockwise with area > 0 ({area})"
    return None


class Faces(Table):
    """Reference image files per face (paths relative to the mission file)."""

    front: NonEmpty | None = None
    back: NonEmpty | None = None
    left: NonEmpty | None = None
    right: NonEmpty | None = None
    top: NonEmpty | None = None
    bottom: NonEmpty | None = None

    @model_validator(mode="after")
    def _one_at_least(self) -> Faces:
        if not any(getattr(self, f) for f in FACE_NAMES):
            raise ValueError(f"at least one face image is required ({', '.join(FACE_NAMES)})")
        return self


class CatalogEntry(Table):
    """One object class: value, expected number, box size, face images (a table of files by
    face, or a folder holding ``<face>.png`` / ``.jpg`` files)."""

    value: NonNegative
    expected_number: NonNegative
    size_m: PositiveVec3
    faces: Faces | NonEmpty


class RoomPrior(Table):
    """The room prior: its inner outline in the map frame (counter-clockwise)."""

    outline_m: tuple[Vec2, ...]

    @model_validator(mode="after")
    def _ccw(self) -> RoomPrior:
        problem = ccw_outline_problem(self.outline_m)
        if problem:
            raise ValueError(f"outline_m: {problem}")
        return self


class Robot(Table):
    """Start and home in the map frame, motion limits, clearances, capture dwell."""

    start_m: Vec2 = (0.0, 0.0)
    start_yaw_rad: Finite = 0.0
    goal_m: Vec2 | None = None
    v_robot_m_s: Positive = 0.25
    yaw_rate_rad_s: Positive = 0.5
    radius_m: Positive = 0.3
    clearance_margin_m: NonNegative = 0.1
    capture_s: Positive = 0.5


class Lrf(Table):
    """The laser range finder (mounting height, field of view, ranges; the simulator's noise
    and rate)."""

    height_m: Positive = 0.3
    fov_deg: Annotated[float, Field(gt=0.0, le=360.0)] = 270.0
    step_deg: Positive = 0.25
    range_min_m: NonNegative = 0.1
    range_max_m: Positive = 10.0
    noise_sigma_m: NonNegative = 0.01
    rate_hz: Positive = 10.0

    @model_validator(mode="after")
    def _consistent(self) -> Lrf:
        if self.range_min_m >= self.range_max_m:
            raise ValueError("range_min_m: must be < range_max_m")
        if round(self.fov_deg / self.step_deg) + 1 > 20000:
            raise ValueError("step_deg: too many beams")
        return self


class Camera(Table):
    """The head camera (mounting height and tilt, optics; the simulator's rate and noise)."""

    height_m: Positive = 1.4
    width_px: Annotated[int, Field(ge=16, le=4096)] = 640
    height_px: Annotated[int, Field(ge=16, le=4096)] = 480
    hfov_deg: Annotated[float, Field(gt=0.0, lt=170.0)] = 60.0
    rate_walking_hz: Positive = 1.0
    depth_noise_k: NonNegative = 0.005
    tilt_deg: Annotated[float, Field(ge=-80.0, le=80.0)] = -15.0
    supersample: Annotated[int, Field(ge=1, le=4)] = 1
    background_subsample: Annotated[int, Field(ge=1, le=8)] = 2


class Odometry(Table):
    """The simulator's odometry drift."""

    drift_sigma_per_m: NonNegative = 0.0


class SensorTables(Table):
    """[sensors.lrf], [sensors.camera], [sensors.odometry]."""

    lrf: Lrf = Lrf()
    camera: Camera = Camera()
    odometry: Odometry = Odometry()


class PlannerMissionKeys(Table):
    """The [planner] keys the mission itself defines (the rest are the core's)."""

    t_limit_s: NonNegative = 60.0
    k_limit: NonNegative = 0.01
    loss: Literal["none", "soft", "hard"] = "none"
    max_recognisable_range_m: NonNegative = 3.0
    inlier_threshold: Annotated[int, Field(ge=0)] = 12
    look_around_pan_rad: tuple[float, ...] | None = None
    look_around_deg: Positive = 180.0
    unlooked_regions: bool = True
    verify_still_images: bool = True


def _core_field(name: str, hint: Any, default: Any) -> tuple[Any, Any]:
    """A core parameter as a pydantic field: its type, >= 0 for numbers (times, counts and
    distances all are), its default."""
    if hint in (float, int):
        hint = Annotated[hint, Field(ge=0)]
    return (hint, default)


def _core_fields() -> dict[str, Any]:
    hints = typing.get_type_hints(CorePlannerParams)
    out = {}
    for f in fields(CorePlannerParams):
        if f.name not in CORE_PLANNER_KEYS:
            continue
        default = f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]
        out[f.name] = _core_field(f.name, hints[f.name], default)
    return out


PlannerTable = create_model("PlannerTable", __base__=PlannerMissionKeys, **_core_fields())


class MissionFile(Table):
    """A whole mission file."""

    name: str = ""
    description: str = ""
    appearance_model: NonEmpty | None = None
    catalog: Annotated[dict[ClassName, CatalogEntry], Field(min_length=1)]
    room: RoomPrior | None = None
    robot: Robot = Robot()
    sensors: SensorTables = SensorTables()
    planner: PlannerTable = PlannerTable()  # type: ignore[valid-type]


def as_tuples(value: Any) -> Any:
    """TOML arrays as tuples (the schema's sequences are tuples: frozen, strict)."""
    if isinstance(value, Mapping):
        return {k: as_tuples(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return tuple(as_tuples(v) for v in value)
    return value


def loc_text(loc: Sequence[str | int], prefix: str = "") -> str:
    """``('objects', 1, 'position_m')`` -> ``objects[1].position_m``."""
    out = prefix
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part:
            out += f".{part}" if out else str(part)
    return out


_UNION_TAGS = {"none", "str", "int", "constrained-str", "Faces", "RoomPrior", "DoorTable",
               "KnownTable"}


def _is_tag(part: str) -> bool:
    """A pydantic union-member or validator tag in an error location (not a TOML key)."""
    return part in _UNION_TAGS or part.startswith(("function-", "tuple[", "dict[", "list["))


_MESSAGES = {"missing": "missing", "extra_forbidden": "unknown key"}


def error_line(exc: ValidationError, prefix: str = "") -> str:
    """The first error of a validation as ``key: what is wrong`` (one line)."""
    err = exc.errors(include_url=False)[0]
    # a union (``goal_m: Vec2 | None``) reports under the member type's tag: drop the tags
    loc = [p for p in err["loc"] if not (isinstance(p, str) and _is_tag(p))]
    msg = _MESSAGES.get(err["type"], err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    key = loc_text(loc, prefix)
    if ": " in msg and err["type"] == "value_error" and not msg.startswith(" "):
        head, _, tail = msg.partition(": ")
        if " " not in head:  # a model validator naming its own key ("outline_m: ...")
            key, msg = loc_text([*loc, head], prefix), tail
    got = err.get("input")
    if err["type"] not in ("missing", "value_error", "extra_forbidden") and \
            not isinstance(got, Mapping | tuple) and got is not None:
        msg += f", got {got!r}"
    return f"{key}: {msg}" if key else msg
