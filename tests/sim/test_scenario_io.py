"""Scenario files round-trip exactly; generated rooms are valid, deterministic and varied."""

from __future__ import annotations

import ast
import dataclasses
import math
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from sim.random_room import (
    HUMANOID,
    SEALED_MAX_M2,
    START_VIEW_HALF_RAD,
    approach_problems,
    generate_room,
    outside_start_view,
    sealed_area_m2,
)
from sim.scenario import (
    RobotSpec,
    Scenario,
    ScenarioError,
    list_scenarios,
    load_scenario,
    parse_scenario,
)
from sim.scenario_io import dump_scenario, scenario_to_dict, write_scenario

N_SEEDS = 40
ROOT = Path(__file__).resolve().parents[2]
FEATURES = re.compile(r"\((\d+) boxes on the floor, (\d+) in closets\), (\d+) partitions, "
                      r"(\d+) closets")


@pytest.fixture(scope="module")
def rooms() -> list[Scenario]:
    """Generated rooms of seeds 0..N_SEEDS-1 (drawn once for the module)."""
    return [generate_room(seed) for seed in range(N_SEEDS)]


def _features(s: Scenario) -> dict[str, int]:
    m = FEATURES.search(s.description)
    assert m, s.description
    return dict(zip(("floor", "in_closet", "partitions", "closets"), map(int, m.groups()),
                    strict=True))


def _round_trip(s: Scenario, tmp_path) -> Scenario:
    return load_scenario(write_scenario(s, tmp_path / f"{s.name}.toml"))


@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_scenarios_round_trip(name, tmp_path):
    s = load_scenario(name)
    back = _round_trip(s, tmp_path)
    assert dataclasses.replace(back, source="") == dataclasses.replace(s, source="")
    assert back.known == s.known and back.planner == s.planner and back.mission == s.mission


def test_generated_rooms_round_trip(rooms, tmp_path):
    for s in rooms[:20]:
        assert dataclasses.replace(_round_trip(s, tmp_path), source="") == s


def test_round_trip_keeps_core_planner_keys_known_and_odd_floats(tmp_path):
    data = scenario_to_dict(load_scenario("paper_fig7b"))
    mission = data["mission"]
    mission["planner"] |= {"eps_s": 0.1 + 0.2, "ring_fractions": [0.3, 0.6, 1.0],
                           "max_nodes": 500}
    mission["robot"]["v_robot_m_s"] = 1.0 / 3.0
    mission["sensors"]["camera"]["supersample"] = 2
    s = parse_scenario(data)
    back = _round_trip(s, tmp_path)
    assert dataclasses.replace(back, source="") == s
    assert back.planner.core["eps_s"] == 0.1 + 0.2
    assert back.planner.core_params(1.0).ring_fractions == (0.3, 0.6, 1.0)
    assert back.robot.v_robot_m_s == 1.0 / 3.0
    assert (tmp_path / "missions" / f"{s.name}.toml").is_file()  # world + mission file


def test_dump_writes_header_comments_and_inline_points():
    text = dump_scenario(generate_room(2), header="line one\nline two")
    assert text.startswith("# line one\n# line two\n")
    assert re.search(r"outline_m = \[\[0\.0, 0\.0\], \[", text)


def test_generated_rooms_are_valid(rooms):
    for s in rooms[:10]:  # the generator checks every room; re-check a few from outside
        assert approach_problems(s) == [], s.name
        assert sealed_area_m2(s) <= SEALED_MAX_M2, s.name
        assert parse_scenario(scenario_to_dict(s)) == dataclasses.replace(s, source="")


def test_deterministic_per_seed_and_arguments(rooms):
    assert generate_room(5) == rooms[5]
    assert generate_room(5) != generate_room(6)
    kw = {"n_objects": 4, "n_distractors": 2, "n_partitions": 1, "size_m": (6.0, 5.0)}
    assert generate_room(9, **kw) == generate_room(9, **kw)
    assert rooms[7].name == "room_s7" and generate_room(7, name="x").name == "x"


@pytest.mark.parametrize("n_obj, n_dis, n_par", [(3, 0, 0), (6, 3, 3), (1, 2, 2), (5, 1, 1)])
def test_requested_counts_are_respected(n_obj, n_dis, n_par):
    s = generate_room(11, n_objects=n_obj, n_distractors=n_dis, n_partitions=n_par,
                      size_m=(8.0, 7.0))
    f = _features(s)
    assert len(s.objects) == n_obj and len(s.distractors) == n_dis
    assert f["partitions"] + f["closets"] == n_par
    assert (len(s.walls) == 0) == (n_par == 0)
    assert s.room.outline_m[2] == (8.0, 7.0)


def test_prior_counts_and_humanoid_profile(rooms):
    for s in rooms:
        counts = Counter(o.class_name for o in s.objects)
        assert set(s.classes) == {"A", "B", "C"}
        for name, c in s.classes.items():
            assert c.expected_number == counts.get(name, 0)
        expected = sum(c.expected_number * c.value for c in s.classes.values())
        assert s.planner.k_area == pytest.approx(expected / s.room.area_m2, abs=1e-4)
        assert s.planner.k_limit == pytest.approx(100.0 / (60.0 / 6.0) ** 2)
        assert (s.robot.v_robot_m_s, s.robot.yaw_rate_rad_s, s.robot.radius_m) == (0.4, 0.8, 0.3)
        assert (s.planner.t_verify_s, s.planner.t_map_s, s.planner.t_limit_s) == (1.0, 2.0, 60.0)
        assert s.planner.max_recognisable_range_m == 2.5 and s.planner.inlier_threshold == 12
        assert s.robot.start_yaw_rad == 0.0 and s.robot.start_m[0] == 0.5
        assert s.room.door is not None and s.room.door.center_m[0] == 0.0


def _constant(module_path: str, name: str) -> object:
    """A module-level constant read from source (no import of the Zenoh/ROS stack)."""
    tree = ast.parse((ROOT / module_path).read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == name
                                                for t in node.targets):
            return ast.literal_eval(node.value)
    raise KeyError(name)


def test_profile_follows_the_executive_and_backend():
    observe_pans = _constant("services/planner/executive.py", "OBSERVE_PAN_RAD")
    look_pans = _constant("services/planner/executive.py", "LOOK_AROUND_PAN_RAD")
    capture_s = RobotSpec((0.0, 0.0), 0.0, (0.0, 0.0)).capture_s  # what robot_io dwells
    turn_s = 0.4 / HUMANOID.yaw_rate_rad_s
    assert HUMANOID.t_map_s == pytest.approx(len(observe_pans) * capture_s + turn_s)
    assert HUMANOID.t_verify_s == pytest.approx(capture_s + turn_s)
    half_fov = math.radians(load_scenario("paper_fig10").sensors.camera.hfov_deg) / 2
    assert START_VIEW_HALF_RAD == pytest.approx(max(look_pans) + half_fov)


def test_generator_covers_what_real_rooms_have(rooms):
    sides = [side for s in rooms for side in s.room.outline_m[2]]
    assert min(sides) < 5.0 and max(sides) > 9.0 and all(4.0 <= v <= 10.0 for v in sides)
    feats = [_features(s) for s in rooms]
    assert {f["partitions"] + f["closets"] for f in feats} == {0, 1, 2, 3}
    assert any(f["closets"] for f in feats) and any(f["partitions"] for f in feats)
    assert sum(f["in_closet"] for f in feats) >= 3
    assert {len(s.objects) for s in rooms} == {3, 4, 5, 6}
    assert {len(s.distractors) for s in rooms} == {0, 1, 2, 3}
    boxes = [(s, b) for s in rooms for b in list(s.objects) + list(s.distractors)]
    assert sum(b.z_m == 0.0 for _, b in boxes) >= 10
    assert sum(b.z_m == 0.7 for _, b in boxes) >= 10
    assert sum(outside_start_view(s, b.position_m) for s, b in boxes) >= 10
    assert any(max(Counter(o.class_name for o in s.objects).values()) > 1 for s in rooms)


def test_bad_arguments():
    for kw in ({"n_objects": -1}, {"n_distractors": 13}, {"n_partitions": 5},
               {"size_m": (2.0, 5.0)}, {"size_m": (math.nan, 5.0)},
               {"n_objects": 8, "n_distractors": 8}):
        with pytest.raises(ValueError):
            generate_room(1, **kw)
    for seed in (-1, 1.5, True):
        with pytest.raises(ValueError):
            generate_room(seed)  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="no valid layout"):
        generate_room(1, n_objects=10, n_distractors=0, size_m=(4.0, 4.0))


def test_generated_room_builds_in_the_simulator(rooms):
    from sim.robot import SimRobot
    from sim.world import World

    s = next(r for r in rooms if _features(r)["closets"] and _features(r)["floor"])
    with World(s) as w:
        robot = SimRobot(w, np.random.default_rng(0))
        assert robot.pose_problem(s.robot.start_m) is None
        assert np.all(robot.scan() > 0.3)
        assert not w.solid_tables
