"""The executive's deadline promise and its second look at home.

- Under the hard loss no action is sent whose estimated end plus the estimated way home (the
  declared motion model, turns included) is not before t_limit, even when the plan (here
  made optimistic on purpose) says it fits.
- A candidate first seen on the way home is planned, not left in the summary.
"""

from __future__ import annotations

import dataclasses
import json

from services.bus import schema
from services.planner.node import build_handler
from tests.planner.test_executive import (
    START,
    S,
    candidates,
    commands,
    consistent,
    grid_at,
    regions,
    status,
)
from tests.planner.test_executive import grid_msg as grid_msg  # noqa: F401 (fixture)


def _optimistic(ex, factor: float = 10.0) -> None:
    """Make the planner believe the robot is ``factor`` times faster than it is."""
    p = ex.mission.params
    ex.mission = dataclasses.replace(
        ex.mission, params=dataclasses.replace(p, v_robot_m_s=p.v_robot_m_s * factor,
                                               t_verify_s=p.t_verify_s / factor))


def test_hard_deadline_refuses_an_action_that_would_end_past_t_limit(grid_msg) -> None:
    # 8 s: 5 s have gone, and no viewpoint (>= 1.2 m from its object, every object >= 2.5 m
    # from home) can be walked to and back in the 3 s left; the 10x optimistic plan thinks
    # one fits
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "hard", "--t-limit", "8"])
    _optimistic(ex)
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": None})
    plans = [o.msg for o in outs if o.topic is schema.PLAN]
    assert plans[0].groups  # the optimistic plan wanted a group ...
    assert not any(c.action in ("move", "verify") and c.path_x_m for c in commands(outs))
    # ... but every group was refused by the deadline check and the robot (home) is done
    summary = [o.msg for o in outs if o.topic is schema.SUMMARY]
    assert len(summary) == 1
    doc = json.loads(summary[0].json)
    assert doc["verified"] == [] and doc["total_time_s"] < 8.0
    wanted = {m for p in plans for g in p.groups for m in g.id.split(":", 1)[1].split("+")}
    assert wanted and wanted <= set(doc["excluded"])  # every group it wanted was refused
    assert doc["stop_reason"].startswith("deadline:")  # not "nothing left worth observing"


def test_hard_deadline_sends_what_fits(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "hard", "--t-limit", "60"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": None})
    move = commands(outs)[0]
    assert move.action == "move" and len(move.path_x_m) >= 1
    step = ex.in_flight
    assert step.estimate_s > 0 and ex.queue and ex.queue[0].action == "verify"


def test_a_candidate_first_seen_on_the_way_home_is_planned(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    away = (2.0, 2.75)
    ex.handle(status(1, 2, 5 * S, away))  # the look-around ended away from home
    done = {"A-1": 1, "B-1": 1, "C-1": 1}  # all verified: nothing left
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": None},
                      candidates={"states": done})
    home = commands(outs)
    assert [c.action for c in home] == ["move"] and ex.finishing  # nothing: go home
    cid = home[0].command_id
    outs = list(ex.handle(status(cid, 2, 9 * S, START)))
    outs += ex.handle(grid_at(grid_msg, 9 * S))
    outs += ex.handle(regions(9 * S, entries=None))
    seen = {"A-1": (3.9, 0.7), "C-1": (4.8, 0.8), "B-1": (2.8, 4.9), "B-2": (1.5, 4.6)}
    outs += ex.handle(candidates(9 * S, states=done, positions=seen))  # B-2 on the way
    assert not [o for o in outs if o.topic is schema.SUMMARY]
    plans = [o.msg for o in outs if o.topic is schema.PLAN]
    assert plans and [g.id for g in plans[-1].groups] == ["obj:B-2"]
    assert commands(outs)[0].action == "move" and not ex.finishing


def test_a_candidate_given_up_is_named_in_the_stop_reason(grid_msg) -> None:
    # A-1 and C-1 verified, B-1 still a candidate but given up (every attempt failed): the
    # summary must not say plainly "nothing left worth observing" while B-1 is unverified
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    ex.excluded.add("B-1")
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": None},
                      candidates={"states": {"A-1": 1, "C-1": 1}})
    summary = [o.msg for o in outs if o.topic is schema.SUMMARY]
    assert len(summary) == 1
    reason = json.loads(summary[0].json)["stop_reason"]
    assert reason == "nothing left worth observing (given up: B-1)"
