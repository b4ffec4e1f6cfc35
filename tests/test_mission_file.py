"""Mission files: the schema (pydantic) names the key or file of every mistake in one line
(``eis mission check`` and ``eis up --mission`` exit 2), [planner] follows the planner core's
parameters, files round-trip, and no service process loads the simulator."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from services.mission.load import (
    MISSION_DIR,
    MissionError,
    load_mission,
    parse_mission,
    scenario_mission,
)
from services.mission.types import CORE_PLANNER_KEYS
from services.mission.write import write_mission
from services.planner.core.types import PlannerParams
from tests.toml_edit import with_key

ROOT = Path(__file__).resolve().parents[1]


def _fig10() -> dict:
    return tomllib.loads((MISSION_DIR / "paper_fig10.toml").read_text())


def _write(tmp_path: Path, data: dict) -> Path:
    """A copy of the paper's mission in tmp_path (its face folders made absolute)."""
    import tomli_w

    for c in data.get("catalog", {}).values():
        if isinstance(c.get("faces"), str):
            c["faces"] = str((MISSION_DIR / c["faces"]).resolve())
    path = tmp_path / "mission.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def _eis(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "services.cli", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize(("path", "value", "expected"), [
    (["catalog", "A", "value"], KeyError, "catalog.A.value: missing"),  # missing key
    (["robot", "v_robot_m_s"], "fast", "robot.v_robot_m_s: Input should be a valid number"),
    (["catalog", "B", "size_m"], [0.4, 0.4], "catalog.B.size_m[2]: missing"),
    (["planner", "t_verify_s"], True, "planner.t_verify_s: Input should be a valid number"),
    (["planner", "lead_knob"], 1.0, "planner.lead_knob: unknown key"),
    (["planner", "loss"], "L9", "planner.loss: Input should be 'none', 'soft' or 'hard'"),
    (["catalog", "A", "faces"], {"front": "no_such.png"}, "catalog.A.faces.front: no such file"),
    (["catalog", "A", "faces"], "no_such_folder", "catalog.A.faces: no such folder"),
    (["room", "outline_m"], [[0, 0], [0, 5], [7, 5]], "room.outline_m: must be counter"),
    (["sensors", "camera", "width_px"], 2.5, "sensors.camera.width_px: Input should be a "
                                             "valid integer"),
    (["sensors", "camera", "background_subsample"], 0, "sensors.camera.background_subsample: "
                                                       "Input should be greater than or equal "
                                                       "to 1"),
])
def test_bad_mission_files_are_one_line_naming_the_key(tmp_path, path, value, expected):
    file = _write(tmp_path, with_key(_fig10(), path, value))
    with pytest.raises(MissionError) as info:
        load_mission(file)
    assert str(info.value).startswith(f"{file}: {expected}"), str(info.value)
    out = _eis("mission", "check", str(file))
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip() == f"eis mission: {info.value}"  # one line
    if path[-1] in ("value", "faces", "lead_knob"):  # the launcher says the same, first
        up = _eis("up", "--mission", str(file), "--port", "0", "--quiet",
                  "--out", str(tmp_path / "run"))
        assert up.returncode == 2 and up.stderr.strip() == f"eis up: {info.value}"
        assert not (tmp_path / "run" / "recording.mcap").exists()  # nothing was started


def test_an_unknown_class_names_the_key(tmp_path: Path) -> None:
    """A scenario's object of a class the mission's catalog lacks, and a catalog class the
    appearance model lacks."""
    world = tomllib.loads((ROOT / "sim" / "scenarios" / "paper_fig10.toml").read_text())
    world["objects"][1]["class"] = "mug"
    world["mission"] = str(MISSION_DIR / "paper_fig10.toml")
    import tomli_w

    scenario = tmp_path / "room.toml"
    scenario.write_text(tomli_w.dumps(world))
    out = _eis("scenario", "show", str(scenario))
    assert out.returncode == 2
    assert "objects[1].class: unknown class 'mug'; the mission's catalog has ['A', 'B', 'C']" \
        in out.stderr and len(out.stderr.strip().splitlines()) == 1
    data = _fig10()
    data["catalog"]["D"] = dict(data["catalog"]["A"])
    file = _write(tmp_path, data)
    out = _eis("mission", "check", str(file))
    assert out.returncode == 2 and "appearance_model:" in out.stderr
    assert "no model for class 'D'" in out.stderr and "eis calibrate --mission" in out.stderr


def test_planner_table_takes_every_planner_core_parameter() -> None:
    """[planner] keys are derived from the planner core's dataclass: every field is a key
    (a new one too) and reaches the core; v_robot_m_s comes from [robot]."""
    fields = {f.name: f for f in dataclasses.fields(PlannerParams)}
    assert set(CORE_PLANNER_KEYS) == set(fields) - {"v_robot_m_s"}
    defaults = PlannerParams()
    values = {}
    for name in CORE_PLANNER_KEYS:
        d = getattr(defaults, name)
        values[name] = (not d if isinstance(d, bool) else d + 1 if isinstance(d, int | float)
                        else [0.5, 1.0] if isinstance(d, tuple) else 2.5)
    data = _fig10()
    data["planner"] = values
    data["catalog"] = {"A": {**data["catalog"]["A"],
                             "faces": str(MISSION_DIR / data["catalog"]["A"]["faces"])}}
    core = parse_mission(data).planner.core_params(0.62)
    for name, value in values.items():
        got = getattr(core, name)
        assert (list(got) if isinstance(got, tuple) else got) == value, name
    assert core.v_robot_m_s == 0.62
    data["planner"] = {"v_robot_m_s": 1.0}
    with pytest.raises(MissionError, match=r"^planner.v_robot_m_s: unknown key"):
        parse_mission(data)


def test_missions_round_trip_and_unknown_rooms(tmp_path: Path) -> None:
    for name in ("paper_fig10", "room_closet"):
        m = load_mission(name)
        assert load_mission(write_mission(m, tmp_path / f"{name}.toml")) == m
        assert scenario_mission(name) == m  # what a service's --scenario means
    data = _fig10()
    del data["room"]
    m = parse_mission(_relative_faces(data))
    assert m.room_outline_m is None
    r = m.sensors.lrf.range_max_m
    assert m.mapping_outline_m()[0] == (0.5 - r, 2.75 - r)  # the LRF's reach around the start


def _relative_faces(data: dict) -> dict:
    for c in data["catalog"].values():
        c["faces"] = str((MISSION_DIR / c["faces"]).resolve())
    return data


SERVICE_BUILD = """
import sys
from services.{name}.node import {call}
{call}({argv!r})
print(sorted(k for k in sys.modules if k == "sim" or k.startswith("sim.") or k == "pybullet"))
"""


@pytest.mark.parametrize(("name", "call", "argv"), [
    ("mapper", "build_handler", ["--mission", "paper_fig10"]),
    ("perception", "build_handler", ["--mission", "paper_fig10"]),
    ("planner", "build_handler", ["--mission", "paper_fig10", "--loss", "hard"]),
    ("planner", "build_handler", ["--scenario", "paper_fig10"]),  # old recordings' flag
    ("viewer", "parse_args", ["--mission", "paper_fig10"]),
    ("recorder", "parse_args", ["-o", "x.mcap"]),
    ("robot_io", "parse_args", ["--backend", "ros2"]),
])
def test_no_service_imports_the_simulator(name: str, call: str, argv: list[str]) -> None:
    """Building a service from its mission loads no ``sim`` module (robot_io's PyBullet
    backend aside; tests/robot_io/test_ros2_mission.py checks whole running processes)."""
    code = SERVICE_BUILD.format(name=name, call=call, argv=argv)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
