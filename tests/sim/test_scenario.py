"""Scenario loading, validation errors naming the key, and the shipped layouts' properties."""

from __future__ import annotations

import math
import tomllib

import pytest

from sim.scenario import (
    SCENARIO_DIR,
    ScenarioError,
    list_scenarios,
    load_scenario,
    parse_scenario,
    resolve_scenario_path,
)
from sim.scenario_io import scenario_to_dict
from tests.toml_edit import with_key


def _raw(name: str = "paper_fig10") -> dict:
    """The scenario file as a dict, its mission inline (paths relative to sim/scenarios)."""
    d = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
    d["mission"] = scenario_to_dict(load_scenario(name))["mission"]
    return d


def test_all_shipped_scenarios_load():
    names = list_scenarios()
    assert {"paper_fig10", "distractors", "paper_fig7a", "paper_fig7b"} <= set(names)
    for n in names:
        s = load_scenario(n)
        assert s.name == n
        assert load_scenario(SCENARIO_DIR / f"{n}.toml") == s  # by path too


def test_name_resolution_and_missing_file(tmp_path):
    assert resolve_scenario_path("paper_fig10") == SCENARIO_DIR / "paper_fig10.toml"
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario("no_such_scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(bad)


def test_fig10_matches_the_paper(fig10):
    s = fig10
    xs = [p[0] for p in s.room.outline_m]
    ys = [p[1] for p in s.room.outline_m]
    assert (max(xs) - min(xs), max(ys) - min(ys)) == (7.0, 5.5)
    start = s.robot.start_m
    assert s.robot.goal_m == start and start == (0.5, 2.75)
    assert s.room.door is not None and s.room.door.center_m == (0.0, 2.75)  # short side middle
    assert s.robot.start_yaw_rad == 0.0  # facing into the room
    assert len(s.objects) == 3 and not s.distractors
    by_id = {o.id: o for o in s.objects}
    assert {o.class_name for o in s.objects} == {"A", "B", "C"}
    assert (s.classes["A"].value, s.classes["B"].value, s.classes["C"].value) == (100, 50, 10)
    assert [s.classes[c].expected_number for c in "ABC"] == [1.0, 2.0, 1.0]
    # B on the robot's left (+y), A and C on its right (-y), A-C within 1 m
    assert by_id["B"].position_m[1] > start[1]
    assert by_id["A"].position_m[1] < start[1] and by_id["C"].position_m[1] < start[1]
    assert math.dist(by_id["A"].position_m, by_id["C"].position_m) <= 1.0
    for o in s.objects:
        assert 2.5 <= math.dist(o.position_m, start) <= 5.5
        assert o.z_m == 0.7  # on a table
        assert all(0.3 <= v <= 0.4 for v in s.classes[o.class_name].size_m)
    assert s.planner.t_limit_s == 60.0
    # k_area makes eq. (9) give Table III's 950 for the region the mapper measures at the
    # first plan (the closet plus the corridor hidden from the door: 6.705 m^2, see the
    # scenario's header)
    expected = sum(s.classes[c].expected_number * s.classes[c].value for c in "ABC")
    assert s.planner.k_area * 6.705 + expected == pytest.approx(950.0, abs=0.01)


def test_distractors_one_per_class(fig10):
    s = load_scenario("distractors")
    assert len(s.objects) == 3 and len(s.distractors) == 3
    assert sorted(d.colour_of for d in s.distractors) == ["A", "B", "C"]
    assert s.objects == fig10.objects and s.walls == fig10.walls


def test_fig7_known_sections():
    a = load_scenario("paper_fig7a")
    assert a.known is not None and not a.known.regions and len(a.known.candidates) == 2
    start = a.robot.start_m
    c = {k.id: k for k in a.known.candidates}
    assert math.dist(c["B"].position_m, start) < math.dist(c["A"].position_m, start)
    b = load_scenario("paper_fig7b")
    assert b.known is not None and len(b.known.candidates) == 4 and len(b.known.regions) == 2
    assert all(r.area_m2 > 1.0 and r.entry_points_m for r in b.known.regions)


def _mutated(path: list, value, name: str = "paper_fig10") -> dict:
    return with_key(_raw(name), path, value)


@pytest.mark.parametrize(
    ("path", "value", "key"),
    [
        (["name"], KeyError, "name"),
        (["room"], KeyError, "room"),
        (["room", "outline_m"], [[0, 0], [7, 0]], "room.outline_m"),
        (["room", "outline_m"], [[0, 0], [0, 5.5], [7, 5.5], [7, 0]], "room.outline_m"),  # CW
        (["room", "wall_height_m"], float("nan"), "room.wall_height_m"),
        (["room", "door"], {"center_m": [3.0, 3.0], "width_m": 1.0}, "room.door.center_m"),
        (["objects", 0, "class"], "Q", "objects[0].class"),
        (["objects", 0, "position_m"], [float("inf"), 1.0], "objects[0].position_m[0]"),
        (["objects", 0, "position_m"], [4.1, 4.0], "objects[0].position_m"),  # inside a wall
        (["objects", 0, "position_m"], [9.0, 4.0], "objects[0].position_m"),  # outside
        (["objects", 0, "z_m"], 1.2, "objects[0].z_m"),  # floating
        (["objects", 0, "z_m"], -1.0, "objects[0].z_m"),
        (["mission", "robot", "start_m"], [4.1, 4.0], "mission.robot.start_m"),  # in a wall
        (["mission", "robot", "start_m"], [3.9, 0.7], "mission.robot.start_m"),  # in a table
        (["mission", "robot", "v_robot_m_s"], 0.0, "mission.robot.v_robot_m_s"),
        (["mission", "robot", "v_robot_m_s"], "fast", "mission.robot.v_robot_m_s"),
        (["mission", "sensors", "lrf", "range_min_m"], 20.0, "mission.sensors.lrf.range_min_m"),
        (["mission", "sensors", "camera", "width_px"], 2.5, "mission.sensors.camera.width_px"),
        (["mission", "catalog", "A", "size_m"], [0.4, 0.0, 0.4], "mission.catalog.A.size_m[1]"),
        (["walls", 0, "to_m"], [4.1, 3.1], "walls[0]"),  # zero length
        (["furniture", 0, "center_m"], [6.9, 4.9], "furniture[0].center_m"),
        (["mission", "planner", "k_area"], float("inf"), "mission.planner.k_area"),
        (["mission", "planner", "lead_knob"], 1.0, "mission.planner.lead_knob"),  # unknown key
        (["mission", "catalog", "A", "faces"], "no/such/folder", "mission.catalog.A.faces"),
        (["walls", 0, "colour"], "red", "walls[0].colour"),  # unknown key
    ],
)
def test_bad_values_name_the_key(path, value, key):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_mutated(path, value))
    assert str(info.value).startswith(key), str(info.value)


def test_duplicate_ids_and_bad_known():
    d = _raw()
    d["objects"][1]["id"] = d["objects"][0]["id"]
    with pytest.raises(ScenarioError, match="duplicate"):
        parse_scenario(d)
    d = _raw("paper_fig7b")
    d["known"]["regions"][0]["polygon_m"] = [[0, 0], [1, 1], [2, 2]]
    with pytest.raises(ScenarioError, match=r"known.regions\[0\].polygon_m"):
        parse_scenario(d)
    d = _raw("paper_fig7b")
    d["known"]["candidates"][0]["position_m"] = [-1.0, 2.0]
    with pytest.raises(ScenarioError, match=r"known.candidates\[0\].position_m"):
        parse_scenario(d)
    with pytest.raises(ScenarioError):
        parse_scenario([1, 2])  # type: ignore[arg-type]


def test_readme_example_is_a_valid_scenario():
    import re

    text = (SCENARIO_DIR / "README.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S)
    assert block is not None
    s = parse_scenario(tomllib.loads(block.group(1)))
    assert s.sensors.lrf.n_beams == 1081 and s.known is not None


@pytest.mark.parametrize("name", ["paper_fig7a", "paper_fig7b"])
def test_fig7_world_matches_known_candidates(name):
    s = load_scenario(name)
    world = {(o.id, o.class_name): o.position_m for o in s.objects}
    known = {(c.id, c.class_name): c.position_m for c in s.known.candidates}
    assert world == known
