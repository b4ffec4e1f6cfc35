"""Writing scenarios: a :class:`sim.scenario.Scenario` back to the TOML of `sim/scenarios/`.

:func:`scenario_to_dict` gives the structure of `sim/scenarios/README.md`, :func:`dump_scenario`
its TOML text (tomli-w, which writes floats with ``repr``, so every float survives exactly),
:func:`write_scenario` a file. Round trip: ``load_scenario(write_scenario(s, p))`` equals ``s``
except for ``source`` (the path it was read from).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import tomli_w

from sim.scenario import Known, PlannerParams, Scenario


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The scenario as the TOML structure that :func:`sim.scenario.parse_scenario` reads."""
    room: dict[str, Any] = {"outline_m": [list(p) for p in s.room.outline_m],
                            "wall_height_m": s.room.wall_height_m,
                            "wall_thickness_m": s.room.wall_thickness_m}
    if s.room.door is not None:
        room["door"] = {"center_m": list(s.room.door.center_m), "width_m": s.room.door.width_m}
    r = s.robot
    out: dict[str, Any] = {
        "name": s.name,
        "description": s.description,
        "seed": s.seed,
        "room": room,
        "walls": [{"from_m": list(w.from_m), "to_m": list(w.to_m),
                   "thickness_m": w.thickness_m, "height_m": w.height_m} for w in s.walls],
        "furniture": [{"kind": f.kind, "center_m": list(f.center_m), "size_m": list(f.size_m),
                       "yaw_rad": f.yaw_rad} for f in s.furniture],
        "objects": [{"id": o.id, "class": o.class_name, "position_m": list(o.position_m),
                     "z_m": o.z_m, "yaw_rad": o.yaw_rad} for o in s.objects],
        "distractors": [{"id": d.id, "colour_of": d.colour_of, "texture_seed": d.texture_seed,
                         "position_m": list(d.position_m), "z_m": d.z_m, "yaw_rad": d.yaw_rad}
                        for d in s.distractors],
        "robot": {"start_m": list(r.start_m), "start_yaw_rad": r.start_yaw_rad,
                  "goal_m": list(r.goal_m), "v_robot_m_s": r.v_robot_m_s,
                  "yaw_rate_rad_s": r.yaw_rate_rad_s, "radius_m": r.radius_m,
                  "clearance_margin_m": r.clearance_margin_m, "capture_s": r.capture_s},
        "sensors": {"lrf": asdict(s.sensors.lrf), "camera": asdict(s.sensors.camera),
                    "odometry": asdict(s.sensors.odometry)},
        "prior": {"classes": {name: {"value": c.value, "expected_number": c.expected_number,
                                     "size_m": list(c.size_m)}
                              for name, c in s.classes.items()}},
        "planner": _planner_dict(s.planner),
    }
    if s.known is not None:
        out["known"] = _known_dict(s.known)
    return out


def _planner_dict(p: PlannerParams) -> dict[str, Any]:
    """Named planner keys, then the extra ones as they were read."""
    out: dict[str, Any] = {"t_verify_s": p.t_verify_s, "t_map_s": p.t_map_s,
                           "k_area": p.k_area, "k_limit": p.k_limit, "t_limit_s": p.t_limit_s,
                           "max_recognisable_range_m": p.max_recognisable_range_m,
                           "inlier_threshold": p.inlier_threshold}
    out.update({k: _plain(v) for k, v in p.extra.items()})
    return out


def _known_dict(k: Known) -> dict[str, Any]:
    regions = []
    for reg in k.regions:
        d: dict[str, Any] = {"id": reg.id, "polygon_m": [list(p) for p in reg.polygon_m]}
        if reg.entry_points_m:
            d["entry_points_m"] = [list(p) for p in reg.entry_points_m]
        regions.append(d)
    return {"candidates": [{"id": c.id, "class": c.class_name, "position_m": list(c.position_m)}
                           for c in k.candidates],
            "regions": regions}


def _plain(v: Any) -> Any:
    """Mappings (e.g. read-only proxies) and tuples as the dicts and lists tomli-w writes."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def dump_scenario(s: Scenario, *, header: str = "") -> str:
    """The scenario as TOML text; ``header`` lines are prepended as ``#`` comments."""
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    return comment + _compact(tomli_w.dumps(scenario_to_dict(s)))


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


def write_scenario(s: Scenario, path: str | Path, *, header: str = "") -> Path:
    """Write the scenario to ``path`` (parent directories created); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(dump_scenario(s, header=header), encoding="utf-8")
    return p
