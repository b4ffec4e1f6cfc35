"""Missions on three committed generated rooms (rooms nobody tuned the planner for).

``room_behind_start`` has an object outside the start look-around's view, a partition and a
distractor; ``room_floor_boxes`` two boxes on the floor (one behind the start) and a
distractor; ``room_closet`` two objects inside a closet. Each runs the whole stack in
lockstep: under L1 every true object is verified (scored as ``eis bench rooms`` does), with
no false verification and no ghost; under L3 the mission ends before t_limit.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from services.bench.metrics import score_summary
from sim.random_room import outside_start_view
from sim.scenario import load_scenario
from tests.mission.conftest import T_LIMIT_S, run_mission

ROOMS = ("room_behind_start", "room_floor_boxes", "room_closet")


def test_the_rooms_hold_what_they_are_for() -> None:
    behind = load_scenario("room_behind_start")
    assert any(outside_start_view(behind, o.position_m) for o in behind.objects)
    floor = load_scenario("room_floor_boxes")
    assert sum(o.z_m == 0.0 for o in floor.objects) >= 2
    closet = load_scenario("room_closet")
    assert len(closet.walls) >= 3


@pytest.mark.parametrize("room", ROOMS)
def test_no_deadline_verifies_every_object(room: str, tmp_path: Path) -> None:
    sc = load_scenario(room)
    summary = run_mission(tmp_path, "none", "--scenario", room, timeout_s=600)
    s = score_summary(summary, sc, "none", T_LIMIT_S)
    assert s["verified"] == s["true_objects"], summary["verified"]
    assert s["false_verifications"] == 0 and s["ghosts"] == 0, summary["candidates"]


@pytest.mark.parametrize("room", ROOMS)
def test_hard_deadline_ends_before_t_limit(room: str, tmp_path: Path) -> None:
    sc = load_scenario(room)
    summary = run_mission(tmp_path, "hard", "--scenario", room, timeout_s=600)
    s = score_summary(summary, sc, "hard", T_LIMIT_S)
    assert summary["total_time_s"] < T_LIMIT_S
    assert s["false_verifications"] == 0 and s["ghosts"] == 0
    assert s["verified"] >= 1
