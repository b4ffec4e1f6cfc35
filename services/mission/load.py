"""Reading mission files: :func:`load_mission` (a path or a shipped name) -> :class:`Mission`.

Errors are one :class:`MissionError` line naming the file and the key (``catalog.A.size_m[1]:
Input should be greater than 0``) or the missing file. :func:`parse_mission` does the same
for a parsed TOML dict (paths relative to ``base_dir``). :func:`check_mission` also reads
every reference image and the appearance model (what a service needs before it starts);
:func:`reference_images` gives the images in the perception core's face order.
"""

from __future__ import annotations

import argparse
import os
import tomllib
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from pydantic import ValidationError

from services.mission.schema import MissionFile, as_tuples, error_line
from services.mission.types import (
    CORE_PLANNER_KEYS,
    FACE_NAMES,
    CameraSpec,
    CatalogClass,
    LrfSpec,
    Mission,
    OdometrySpec,
    PlannerParams,
    RobotSpec,
    Sensors,
)

#: The simulator's scenarios (world files) and the missions they tell the robot: data files
#: only (read here, never imported).
SCENARIO_DIR = Path(__file__).resolve().parents[2] / "sim" / "scenarios"
MISSION_DIR = SCENARIO_DIR / "missions"
#: How a face without a photo looks: featureless (no SIFT keypoints, no saturated colour).
BLANK_GREY = 128
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


class MissionError(ValueError):
    """A mission file is missing a key, has a bad value or names a file that is not there."""


def resolve_shipped(name_or_path: str | Path, folder: Path) -> Path:
    """A bare name is the shipped ``folder/<name>.toml``; anything else is a path (missions
    and scenarios are named alike)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or len(p.parts) > 1:
        return p
    return folder / f"{name_or_path}.toml"


def list_shipped(folder: Path) -> list[str]:
    """Names of the TOML files shipped in ``folder``."""
    return sorted(p.stem for p in folder.glob("*.toml"))


def resolve_mission_path(name_or_path: str | Path) -> Path:
    """A bare name is a shipped mission (``sim/scenarios/missions/<name>.toml``); anything
    else is a path."""
    return resolve_shipped(name_or_path, MISSION_DIR)


def list_missions() -> list[str]:
    """Names of the shipped missions."""
    return list_shipped(MISSION_DIR)


def mission_arg(path: str | Path) -> str:
    """How to name a mission file on a service's command line: a shipped mission by its name
    (recordings then replay from any checkout), any other by its absolute path."""
    p = Path(path).resolve()
    if p.parent == MISSION_DIR.resolve() and p.suffix == ".toml":
        return p.stem
    return str(p)


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """A TOML file as a dict, or a MissionError naming the file."""
    if not path.is_file():
        raise MissionError(f"{what} file not found: {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MissionError(f"{path}: invalid TOML: {exc}") from exc


def load_mission(name_or_path: str | Path) -> Mission:
    """Read and validate a mission by shipped name or path (errors: one MissionError line)."""
    path = resolve_mission_path(name_or_path)
    if not path.is_file():
        raise MissionError(f"mission file not found: {path} (shipped: {list_missions()})")
    data = read_toml(path, "mission")
    try:
        return parse_mission(data, source=str(path), base_dir=path.parent)
    except MissionError as exc:
        raise MissionError(f"{path}: {exc}") from None


def parse_mission(data: Mapping[str, Any], source: str = "",
                  base_dir: str | Path | None = None, *, key_prefix: str = "") -> Mission:
    """Build and validate a Mission from a parsed TOML dict; file paths are relative to
    ``base_dir`` (default: the working directory). ``key_prefix`` goes before every key in
    errors (a scenario's ``mission.``)."""
    if not isinstance(data, Mapping):
        raise MissionError(f"{key_prefix.rstrip('.') or 'mission'}: expected a table")
    try:
        m = MissionFile.model_validate(as_tuples(data))
    except ValidationError as exc:
        raise MissionError(error_line(exc, key_prefix.rstrip("."))) from None
    base = Path(base_dir) if base_dir is not None else Path.cwd()

    def existing(rel: str, key: str) -> Path:
        p = Path(rel).expanduser()
        p = (p if p.is_absolute() else base / p).resolve()
        if not p.is_file():
            raise MissionError(f"{key_prefix}{key}: no such file {p}")
        return p

    def folder_faces(rel: str, key: str) -> dict[str, Path]:
        d = Path(rel).expanduser()
        d = (d if d.is_absolute() else base / d).resolve()
        if not d.is_dir():
            raise MissionError(f"{key_prefix}{key}: no such folder {d}")
        found = {f: q for f in FACE_NAMES for q in sorted(d.glob(f"{f}.*"))
                 if q.suffix.lower() in IMAGE_SUFFIXES}
        if not found:
            raise MissionError(f"{key_prefix}{key}: no face images ({', '.join(FACE_NAMES)}"
                               f" .png/.jpg) in {d}")
        return found

    catalog = {}
    for name, c in m.catalog.items():
        key = f"catalog.{name}.faces"
        faces = folder_faces(c.faces, key) if isinstance(c.faces, str) else {
            f: existing(getattr(c.faces, f), f"{key}.{f}")
            for f in FACE_NAMES if getattr(c.faces, f)}
        catalog[name] = CatalogClass(float(c.value), float(c.expected_number),
                                     tuple(float(v) for v in c.size_m),  # type: ignore[arg-type]
                                     MappingProxyType(faces))
    r = m.robot
    start = (float(r.start_m[0]), float(r.start_m[1]))
    robot = RobotSpec(start, float(r.start_yaw_rad),
                      start if r.goal_m is None else (float(r.goal_m[0]), float(r.goal_m[1])),
                      float(r.v_robot_m_s), float(r.yaw_rate_rad_s), float(r.radius_m),
                      float(r.clearance_margin_m), float(r.capture_s))
    s = m.sensors
    sensors = Sensors(LrfSpec(**_floats(s.lrf.model_dump())),
                      CameraSpec(**_floats(s.camera.model_dump(), ("width_px", "height_px",
                                                                   "supersample",
                                                                   "background_subsample"))),
                      OdometrySpec(**_floats(s.odometry.model_dump())))
    given = m.planner.model_fields_set
    pd = m.planner.model_dump()
    core = {k: pd[k] for k in CORE_PLANNER_KEYS if k in given}
    planner = PlannerParams(
        t_limit_s=float(pd["t_limit_s"]), k_limit=float(pd["k_limit"]), loss=pd["loss"],
        max_recognisable_range_m=float(pd["max_recognisable_range_m"]),
        inlier_threshold=int(pd["inlier_threshold"]),
        look_around_pan_rad=None if pd["look_around_pan_rad"] is None
        else tuple(float(x) for x in pd["look_around_pan_rad"]),
        look_around_deg=float(pd["look_around_deg"]),
        unlooked_regions=bool(pd["unlooked_regions"]),
        verify_still_images=bool(pd["verify_still_images"]), core=MappingProxyType(core))
    outline = None if m.room is None else tuple(
        (float(x), float(y)) for x, y in m.room.outline_m)
    model = None if m.appearance_model is None else \
        existing(m.appearance_model, "appearance_model")
    name = m.name or (Path(source).stem if source else "mission")
    return Mission(name, MappingProxyType(catalog), robot, sensors, planner, outline, model,
                   m.description, source)


def _floats(d: dict[str, Any], ints: tuple[str, ...] = ()) -> dict[str, Any]:
    return {k: (int(v) if k in ints else float(v)) for k, v in d.items()}


# ----------------------------------------------------------------------------------------
# images and the appearance model


@lru_cache(maxsize=128)
def _read_rgb(path: str, mtime_ns: int) -> np.ndarray:
    import cv2

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise MissionError(f"cannot read image {path}")
    out = np.ascontiguousarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    out.flags.writeable = False
    return out


def read_image(path: str | Path) -> np.ndarray:
    """An image file as HxWx3 uint8 RGB (read-only, cached), or a MissionError naming it."""
    p = Path(path)
    try:
        mtime = p.stat().st_mtime_ns
    except OSError:
        raise MissionError(f"no such image file {p}") from None
    return _read_rgb(str(p), mtime)


def class_faces(entry: CatalogClass) -> list[np.ndarray]:
    """A class's six face images in face order; a face without a photo is uniform grey of
    the first photo's size (featureless: no SIFT keypoints, no saturated colour)."""
    images = {f: read_image(p) for f, p in entry.faces.items()}
    shape = next(iter(images.values())).shape
    return [images[f] if f in images else np.full(shape, BLANK_GREY, np.uint8)
            for f in FACE_NAMES]


def reference_images(mission: Mission) -> dict[str, list[np.ndarray]]:
    """Every catalog class's six reference images (the perception core's object models)."""
    return {name: class_faces(c) for name, c in mission.catalog.items()}


def appearance_model(mission: Mission) -> Any:
    """The mission's appearance model (the shipped one if it names none), checked to cover
    every catalog class: else a MissionError saying how to calibrate one."""
    from services.perception.core.appearance import DEFAULT_MODEL_PATH, AppearanceModel

    path = mission.appearance_model or DEFAULT_MODEL_PATH
    try:
        model = AppearanceModel.load(path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise MissionError(f"appearance_model: cannot read {path}: {exc}") from None
    missing = sorted(set(mission.catalog) - set(model.classes))
    if missing:
        raise MissionError(
            f"appearance_model: {path} has no model for class {missing[0]!r} of the catalog "
            f"(build one: eis calibrate --mission {mission.source or 'FILE'})")
    return model


def check_mission(mission: Mission) -> Mission:
    """Read every reference image and the appearance model (MissionError on the first
    problem); returns the mission."""
    for name, entry in mission.catalog.items():
        for face, path in entry.faces.items():
            try:
                read_image(path)
            except MissionError as exc:
                raise MissionError(f"catalog.{name}.faces.{face}: {exc}") from None
    appearance_model(mission)
    return mission


# ----------------------------------------------------------------------------------------
# command lines of the services


def scenario_mission(name_or_path: str | Path) -> Mission:
    """The mission a scenario tells its robot (its ``mission`` key: a file, or an inline
    table), read without the simulator: what ``eis up --scenario`` passes the services, and
    what a service's ``--scenario`` (recordings made before ``--mission``) means."""
    p = Path(name_or_path)
    if not (p.suffix == ".toml" or p.exists() or len(p.parts) > 1):
        p = SCENARIO_DIR / f"{name_or_path}.toml"
    data = read_toml(p, "scenario")
    ref = data.get("mission")
    if isinstance(ref, Mapping):
        try:
            return parse_mission(ref, source="", base_dir=p.parent, key_prefix="mission.")
        except MissionError as exc:
            raise MissionError(f"{p}: {exc}") from None
    if not isinstance(ref, str) or not ref:
        raise MissionError(f"{p}: mission: expected the path of the scenario's mission file")
    q = Path(ref)
    return load_mission(q if q.is_absolute() else p.parent / q)


def add_mission_args(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--mission FILE|NAME`` (and ``--scenario``, what recordings made before it say)."""
    parser.add_argument("--mission", default=None,
                        help="mission file (or a shipped mission's name): what the robot is "
                             f"told{'' if default is None else f' (default {default})'}")
    parser.add_argument("--scenario", default=None,
                        help="a simulator scenario: use its mission (as recordings made before "
                             "--mission do)")
    parser.set_defaults(_mission_default=default)


def mission_from_args(args: argparse.Namespace) -> Mission:
    """The mission the flags name (``--mission``, else ``--scenario``'s, else the default)."""
    if args.mission is not None:
        return load_mission(args.mission)
    if args.scenario is not None:
        return scenario_mission(args.scenario)
    if getattr(args, "_mission_default", None) is None:
        raise MissionError("--mission: required")
    return load_mission(args._mission_default)


def relative_path(path: Path, base_dir: Path) -> str:
    """``path`` as a mission file writes it: relative to ``base_dir`` when that is short (at
    most two ``..``), else absolute."""
    rel = os.path.relpath(path, base_dir)
    return rel if rel.count("..") <= 2 else str(path)
