"""``eis bench rooms --kill-random``: which service a run kills and when is a function of the
room's seed alone (its own RNG, never the global one), the kill point is read from eis up's
progress lines, restarts are counted from the run's log, and the rows and the kills table
say what happened."""

from __future__ import annotations

import math
import random
from pathlib import Path

from services.bench import report
from services.bench.run import (
    KILL_MAX_ACTION,
    KILLABLE,
    KillPlan,
    KillReport,
    count_restarts,
    kill_moment,
    kill_plan,
)


def test_the_plan_is_a_function_of_the_seed_alone() -> None:
    state = random.getstate()
    plans = [kill_plan(seed) for seed in range(1000, 1100)]
    assert random.getstate() == state  # the global RNG is untouched
    assert plans == [kill_plan(seed) for seed in range(1000, 1100)]
    assert {p.service for p in plans} == set(KILLABLE)
    assert {p.action for p in plans} == set(range(1, KILL_MAX_ACTION + 1))


def test_the_kill_point_is_the_planned_command_or_the_way_home() -> None:
    plan = KillPlan("recorder", 3)
    assert kill_moment(plan, "[mission] robot: move #2 running\n") == ""
    assert kill_moment(plan, "[mission] robot: verify #3 accepted\n") == ""
    assert kill_moment(plan, "[mission] robot: verify #3 running\n") == "verify #3"
    assert kill_moment(plan, "[mission] robot: move #4 running\n") == "move #4"
    assert kill_moment(plan, "[mission] plan #2: obj:A-1 -> region:R1  V=1.0\n") == ""
    assert kill_moment(plan, "[mission] plan #2: (go home)  V=0.0 t=5.7s\n") == (
        "go-home plan #2")
    assert kill_moment(plan, "[planner] robot: move #9 running\n") == ""  # not eis up's


def test_restarts_are_counted_from_the_log(tmp_path: Path) -> None:
    log = tmp_path / "bench.log"
    log.write_text("WARNING up up: recorder exited (code -9): restart 1 of 3 in 0.5 s, ...\n"
                   "[planner] INFO planner: something\n"
                   "WARNING up up: planner exited (code 1): restart 1 of 3 in 0.5 s, ...\n")
    assert count_restarts(log) == 2
    assert count_restarts(tmp_path / "missing.log") == 0


def test_the_kills_table_names_each_run() -> None:
    base = {"planner": "eis", "status": "ok", "verified": 3, "total_time_s": 58.25}
    rows = [{**base, "room": "room_s1000", "loss": "hard",
             **KillReport("mapper", "move #2", 1, 1.5).columns()},
            {**base, "room": "room_s1000", "loss": "none", **KillReport().columns()},
            {**base, "room": "room_s1000", "loss": "hard", "planner": "oracle"}]
    text = report.format_kills(rows)
    lines = text.splitlines()
    assert len(lines) == 3 and "serving after s" in lines[0]
    assert lines[1].split()[3:7] == ["mapper", "move", "#2", "1"] and "1.5" in lines[1]
    assert lines[2].split()[3:6] == ["-", "-", "0"] and "58.2" in lines[2]
    assert math.isnan(KillReport().serving_after_s)
