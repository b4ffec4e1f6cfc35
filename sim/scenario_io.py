"""Writing scenarios: a :class:`sim.scenario.Scenario` back to the TOML of `sim/scenarios/`.

:func:`scenario_to_dict` gives the structure of `sim/scenarios/README.md` with the mission as
an inline table (what :func:`sim.scenario.parse_scenario` reads in memory);
:func:`write_scenario` writes two files, as the shipped scenarios are: the world
``DIR/NAME.toml`` whose ``mission`` key names ``DIR/missions/NAME.toml``, the mission
(:func:`services.mission.write.write_mission`; tomli-w writes floats with ``repr``, so every
float survives exactly). Round trip: ``load_scenario(write_scenario(s, p))`` equals ``s``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from services.mission.write import dump_toml, mission_to_dict, write_mission
from sim.scenario import Known, Scenario


def world_to_dict(s: Scenario) -> dict[str, Any]:
    """The scenario's world tables (everything but the mission)."""
    room: dict[str, Any] = {"outline_m": [list(p) for p in s.room.outline_m],
                            "wall_height_m": s.room.wall_height_m,
                            "wall_thickness_m": s.room.wall_thickness_m}
    if s.room.door is not None:
        room["door"] = {"center_m": list(s.room.door.center_m), "width_m": s.room.door.width_m}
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
    }
    if s.known is not None:
        out["known"] = _known_dict(s.known)
    return out


def scenario_to_dict(s: Scenario, base_dir: Path | None = None) -> dict[str, Any]:
    """The scenario as one dict, its mission inline (paths relative to ``base_dir``, default
    `sim/scenarios/`, where :func:`parse_scenario` resolves them)."""
    from sim.scenario import SCENARIO_DIR

    return {**world_to_dict(s), "mission": mission_to_dict(s.mission, base_dir or SCENARIO_DIR)}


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


def mission_path_for(path: str | Path) -> Path:
    """Where :func:`write_scenario` puts the mission of the scenario file ``path``."""
    p = Path(path)
    return p.parent / "missions" / p.name


def dump_scenario(s: Scenario, *, header: str = "", mission_ref: str = "") -> str:
    """The world as TOML text (``mission = mission_ref``, default ``missions/NAME.toml``);
    ``header`` lines are prepended as ``#`` comments."""
    world = world_to_dict(s)
    ref = mission_ref or f"missions/{s.name}.toml"
    data = {k: world[k] for k in ("name", "description", "seed")} | {"mission": ref} | world
    return dump_toml(data, header=header)


def write_scenario(s: Scenario, path: str | Path, *, header: str = "") -> Path:
    """Write the world to ``path`` and its mission to :func:`mission_path_for` (parent
    directories created); returns the scenario's path."""
    p = Path(path)
    mission = mission_path_for(p)
    write_mission(s.mission, mission,
                  header=f"What the robot is told in scenario {s.name} ({p.name}).")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(dump_scenario(s, header=header, mission_ref=f"missions/{mission.name}"),
                 encoding="utf-8")
    return p
