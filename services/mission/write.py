"""Writing missions: a :class:`Mission` back to the TOML that :func:`load.parse_mission` reads.

:func:`mission_to_dict` gives the structure of ``services/mission/README.md`` with file paths
relative to the directory the file goes to (:func:`load.relative_path`), :func:`write_mission`
a file (tomli-w writes floats with ``repr``, so every float survives exactly). Round trip:
``load_mission(write_mission(m, p))`` equals ``m`` except for ``source``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import tomli_w

from services.mission.load import IMAGE_SUFFIXES, relative_path
from services.mission.types import FACE_NAMES, Mission


def mission_to_dict(m: Mission, base_dir: Path) -> dict[str, Any]:
    """The mission as the TOML structure of a mission file written into ``base_dir``."""
    r = m.robot
    p = m.planner
    planner: dict[str, Any] = {"t_limit_s": p.t_limit_s, "k_limit": p.k_limit, "loss": p.loss,
                               "max_recognisable_range_m": p.max_recognisable_range_m,
                               "inlier_threshold": p.inlier_threshold}
    if p.look_around_pan_rad is not None:
        planner["look_around_pan_rad"] = list(p.look_around_pan_rad)
    planner |= {"look_around_deg": p.look_around_deg, "unlooked_regions": p.unlooked_regions,
                "verify_still_images": p.verify_still_images}
    planner |= {k: (list(v) if isinstance(v, tuple) else v) for k, v in p.core.items()}
    out: dict[str, Any] = {"name": m.name}
    if m.description:
        out["description"] = m.description
    if m.appearance_model is not None:
        out["appearance_model"] = relative_path(m.appearance_model, base_dir)
    out["catalog"] = {
        name: {"value": c.value, "expected_number": c.expected_number,
               "size_m": list(c.size_m),
               "faces": _faces(c.faces, base_dir)}
        for name, c in m.catalog.items()}
    if m.room_outline_m is not None:
        out["room"] = {"outline_m": [list(q) for q in m.room_outline_m]}
    out["robot"] = {"start_m": list(r.start_m), "start_yaw_rad": r.start_yaw_rad,
                    "goal_m": list(r.goal_m), "v_robot_m_s": r.v_robot_m_s,
                    "yaw_rate_rad_s": r.yaw_rate_rad_s, "radius_m": r.radius_m,
                    "clearance_margin_m": r.clearance_margin_m, "capture_s": r.capture_s}
    out["sensors"] = {"lrf": asdict(m.sensors.lrf), "camera": asdict(m.sensors.camera),
                      "odometry": asdict(m.sensors.odometry)}
    out["planner"] = planner
    return out


def _faces(faces: Mapping[str, Path], base_dir: Path) -> str | dict[str, str]:
    """A class's faces: its folder when every file there is ``<face>.<ext>`` (and no other
    face file is there), else a table of files."""
    folders = {p.parent for p in faces.values()}
    if len(folders) == 1 and all(p.stem == f for f, p in faces.items()):
        folder = folders.pop()
        others = {q.stem for q in folder.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES
                  and q.stem in FACE_NAMES} - set(faces)
        if not others:
            return relative_path(folder, base_dir)
    return {f: relative_path(p, base_dir) for f, p in faces.items()}


def dump_mission(m: Mission, base_dir: Path, *, header: str = "") -> str:
    """The mission as TOML text; ``header`` lines are prepended as ``#`` comments."""
    return dump_toml(mission_to_dict(m, base_dir), header=header)


def dump_toml(data: dict[str, Any], *, header: str = "") -> str:
    """TOML text with short numeric arrays inline; ``header`` lines as ``#`` comments."""
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    return comment + _compact(tomli_w.dumps(data))


# tomli-w puts every array element on its own line; numbers (and arrays of number pairs)
# read better inline. Only numeric literals and inline arrays are joined, so no string
# (tomli-w escapes newlines in strings) can be touched.
_NUM = r"[-+0-9.eE_a-z]+"
_NUM_ARRAY = re.compile(rf"\[\n(?:[ ]+{_NUM},\n)+[ ]*\]")
_ARRAY_OF_INLINE = re.compile(r"\[\n(?:[ ]+\[[^\[\]\n]*\],\n)+[ ]*\]")


def _join_lines(m: re.Match[str]) -> str:
    items = [ln.strip().rstrip(",") for ln in m.group(0).splitlines()[1:-1]]
    return "[" + ", ".join(items) + "]"


def _compact(text: str) -> str:
    """Write short numeric arrays (and arrays of them, up to ~90 characters) on one line."""
    text = _NUM_ARRAY.sub(_join_lines, text)
    return _ARRAY_OF_INLINE.sub(
        lambda m: _join_lines(m) if len(_join_lines(m)) <= 90 else m.group(0), text)


def write_mission(m: Mission, path: str | Path, *, header: str = "") -> Path:
    """Write the mission to ``path`` (parent directories created); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(dump_mission(m, p.parent.resolve(), header=header), encoding="utf-8")
    return p
