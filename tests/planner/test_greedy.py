"""The greedy baseline (``--planner greedy``) as a message handler, fed hand-made messages.

The map is paper_fig10's ground truth with the closet unknown (its doorway is the one
frontier). The greedy verifies the nearest known candidate first, then goes to the frontier
and observes it, blacklists a frontier once observed or refused, goes home when a deadline
leaves only the way home, and ends with the executive's summary.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from services.bus import codec, schema
from services.planner.executive import MAX_VERIFY_ATTEMPTS
from services.planner.greedy import REASON_DEADLINE, REASON_DONE, GreedyExecutive
from services.planner.node import build_handler
from sim.scenario import load_scenario
from sim.scenario_io import write_scenario
from tests.planner.test_executive import (
    START,
    S,
    candidates,
    commands,
    grid_at,
    grid_msg,  # noqa: F401  (fixture)
    regions,
    status,
)

B_XY = (2.8, 4.9)
ALL_VERIFIED = {"states": {"A-1": 1, "C-1": 1, "B-1": 1}}
CLOSET = (4.15, 5.95, 3.15, 5.5)  # x0, x1, y0, y1: the closet and its doorway, unknown


@pytest.fixture(scope="module")
def closet_unknown(grid_msg):  # noqa: F811
    msg = codec.decode(codec.encode(grid_msg), schema.MAP.type)
    info = msg.info
    data = np.asarray(msg.data, np.int8).reshape(info.height, info.width).copy()
    xs = info.origin.position.x + (np.arange(info.width) + 0.5) * info.resolution
    ys = info.origin.position.y + (np.arange(info.height) + 0.5) * info.resolution
    x0, x1, y0, y1 = CLOSET
    inside = ((xs[None, :] > x0) & (xs[None, :] < x1)
              & (ys[:, None] > y0) & (ys[:, None] < y1))
    data[inside & (data == 0)] = -1  # walls stay walls
    msg.data = data.ravel()
    return msg


TIMED_SCENARIO: list[str] = []  # the file timed_scenario writes, for greedy()


@pytest.fixture(scope="module", autouse=True)
def timed_scenario(tmp_path_factory: pytest.TempPathFactory) -> str:
    """paper_fig10 with the timing these tests' numbers were worked out for (a 6 s
    verification dwell, 0.5 s per observation image), whatever paper_fig10 is tuned to;
    written under pytest's temporary directory, which pytest prunes."""
    sc = load_scenario("paper_fig10")
    sc = sc.with_mission(
        planner=dataclasses.replace(sc.planner, core={**sc.planner.core, "t_verify_s": 6.0}),
        robot=dataclasses.replace(sc.robot, capture_s=0.5))
    path = str(write_scenario(sc, tmp_path_factory.mktemp("greedy") / "fig10_timed.toml"))
    TIMED_SCENARIO[:] = [path]
    return path


def greedy(*flags: str) -> GreedyExecutive:
    ex = build_handler(["--scenario", TIMED_SCENARIO[0], "--planner", "greedy", *flags])
    assert isinstance(ex, GreedyExecutive)
    return ex


def consistent(ex, grid, t_ns: int, **cands) -> list:
    outs = list(ex.handle(grid_at(grid, t_ns)))
    outs += ex.handle(regions(t_ns))
    outs += ex.handle(candidates(t_ns, **cands))
    return outs


def plans(outs) -> list:
    return [o.msg for o in outs if o.topic is schema.PLAN]


def summary(outs) -> dict:
    docs = [json.loads(o.msg.json) for o in outs if o.topic is schema.SUMMARY]
    assert len(docs) == 1
    return docs[0]


def end_of(cmd) -> tuple[float, float]:
    return (cmd.path_x_m[-1], cmd.path_y_m[-1])


def after_look_around(ex, grid, **cands) -> list:
    assert [c.action for c in commands(ex.start())] == ["look_around"]
    ex.handle(status(1, 2, 5 * S, START))
    return consistent(ex, grid, 5 * S, **cands)


def test_verifies_the_nearest_candidate_first(closet_unknown) -> None:
    ex = greedy("--loss", "none")
    outs = after_look_around(ex, closet_unknown)
    (plan,) = plans(outs)
    assert [g.id for g in plan.groups] == ["obj:B-1"]  # B is nearest (3.1 m; A 4.0 m)
    assert plan.groups[0].t_mov_s > 0 and plan.groups[0].t_obs_s == pytest.approx(6.0)
    move = commands(outs)[0]
    assert move.action == "move" and move.planning_charge_s > 0
    assert math.dist(end_of(move), B_XY) == pytest.approx(1.2, abs=0.2)  # the outer circle
    at = end_of(move)
    outs = list(ex.handle(status(ex.in_flight_id, 2, 10 * S, at)))
    outs += consistent(ex, closet_unknown, 10 * S)
    (verify,) = commands(outs)
    assert verify.action == "verify" and verify.target_id == "B-1"
    assert abs(math.remainder(verify.yaw_rad - math.atan2(B_XY[1] - at[1], B_XY[0] - at[0]),
                              2 * math.pi)) < 0.05
    assert not plans(outs)  # the same decision, no new plan


def test_then_a_frontier_then_home_with_a_summary(closet_unknown) -> None:
    ex = greedy("--loss", "none")
    outs = after_look_around(ex, closet_unknown, **ALL_VERIFIED)
    (plan,) = plans(outs)
    (group,) = plan.groups
    assert group.kind == "frontier" and plan.next_action == "observe_frontier"
    move = commands(outs)[0]
    target = end_of(move)
    assert 5.8 < target[0] < 6.4 and 4.2 < target[1] < 5.5  # the closet's doorway
    outs = list(ex.handle(status(ex.in_flight_id, 2, 20 * S, target)))
    outs += consistent(ex, closet_unknown, 20 * S, **ALL_VERIFIED)
    (observe,) = commands(outs)
    assert observe.action == "observe" and abs(observe.yaw_rad) > 2.0  # faces the closet (-x)
    # the map did not change: the frontier is blacklisted, nothing is left: home
    outs = list(ex.handle(status(ex.in_flight_id, 2, 23 * S, target)))
    outs += consistent(ex, closet_unknown, 23 * S, **ALL_VERIFIED)
    (plan,) = plans(outs)
    assert not plan.groups and plan.next_action == "go_home"
    (home,) = commands(outs)
    assert home.action == "move" and math.dist(end_of(home), START) < 0.1
    outs = list(ex.handle(status(ex.in_flight_id, 2, 40 * S, START)))
    outs += consistent(ex, closet_unknown, 40 * S, **ALL_VERIFIED)
    doc = summary(outs)
    assert doc["stop_reason"] == REASON_DONE
    assert [s["action"] for s in doc["steps"]] == ["look_around", "move", "observe", "move"]
    assert doc["total_time_s"] == pytest.approx(35.0)
    assert [p["next_action"] for p in doc["plans"]] == ["observe_frontier", "go_home"]
    assert {"verified", "candidates", "map", "unknown_area_m2", "plans", "path_m"} <= set(doc)
    assert ex.finished


def test_a_refused_frontier_is_not_tried_again(closet_unknown) -> None:
    ex = greedy("--loss", "none")
    outs = after_look_around(ex, closet_unknown, **ALL_VERIFIED)
    assert plans(outs)[0].groups[0].kind == "frontier"
    outs = list(ex.handle(status(ex.in_flight_id, 3, 8 * S, START, reason="refused")))
    outs += consistent(ex, closet_unknown, 8 * S, **ALL_VERIFIED)
    (plan,) = plans(outs)
    assert plan.next_action == "go_home"  # its only frontier is blacklisted
    doc = summary(outs)  # already home: the summary at once
    assert doc["stop_reason"] == REASON_DONE


@pytest.mark.parametrize("loss", ["soft", "hard"])
def test_goes_home_when_the_deadline_leaves_only_the_way_home(closet_unknown, loss) -> None:
    ex = greedy("--loss", loss, "--t-limit", "33")
    outs = after_look_around(ex, closet_unknown)
    move = commands(outs)[0]
    assert plans(outs)[0].groups[0].id == "obj:B-1"  # fits: 0.5 + 3.4 + 6 + home 3.4 < 33 s
    at = end_of(move)
    # the move took far longer than planned: at 25 s, verifying B (6 s) and walking home
    # (~3 s; both x2 under the hard loss's learnt margin) no longer fit
    outs = list(ex.handle(status(ex.in_flight_id, 2, 30 * S, at, duration_s=25.0)))
    outs += consistent(ex, closet_unknown, 30 * S)
    (plan,) = plans(outs)
    assert plan.next_action == "go_home" and not plan.groups
    (home,) = commands(outs)
    assert home.action == "move" and math.dist(end_of(home), START) < 0.1
    outs = list(ex.handle(status(ex.in_flight_id, 2, 36 * S, START)))
    outs += consistent(ex, closet_unknown, 36 * S)
    doc = summary(outs)
    assert doc["stop_reason"] == REASON_DEADLINE and doc["total_time_s"] <= 33.0
    assert [s["action"] for s in doc["steps"]] == ["look_around", "move", "move"]
    assert sorted(c["class"] for c in doc["candidates"]) == ["A", "B", "C"]


def test_no_action_is_sent_past_the_deadline(closet_unknown) -> None:
    ex = greedy("--loss", "hard", "--t-limit", "12")
    outs = after_look_around(ex, closet_unknown)  # B: 5 + 0.5 + ~3.4 + 6 + ~3.4 s > 12 s
    (plan,) = plans(outs)
    assert not plan.groups and plan.next_action == "go_home"
    assert summary(outs)["stop_reason"] == REASON_DEADLINE  # at home already


def test_a_candidate_is_given_up_after_max_attempts_from_new_viewpoints(closet_unknown) -> None:
    ex = greedy("--loss", "none")
    only_b = {"positions": {"B-1": B_XY}}
    outs = after_look_around(ex, closet_unknown, **only_b)
    t, seen = 6, []
    for _ in range(MAX_VERIFY_ATTEMPTS):
        cmds = commands(outs)
        at = end_of(cmds[0]) if cmds[0].action == "move" else ex.robot_xy
        if cmds[0].action == "move":
            outs = list(ex.handle(status(ex.in_flight_id, 2, t * S, at)))
            outs += consistent(ex, closet_unknown, t * S, **only_b)
            t += 1
        assert [c.action for c in commands(outs)] == ["verify"]
        seen.append(at)
        outs = list(ex.handle(status(ex.in_flight_id, 2, t * S, at)))  # still a candidate
        outs += consistent(ex, closet_unknown, t * S, **only_b)
        t += 1
    assert min(math.dist(a, b) for i, a in enumerate(seen) for b in seen[i + 1:]) > 0.3
    assert "B-1" in ex.excluded
    assert plans(outs)[-1].groups[0].kind == "frontier"  # given up: exploring instead


def test_a_candidate_seen_on_the_way_home_is_taken_up(closet_unknown) -> None:
    ex = greedy("--loss", "none")
    outs = after_look_around(ex, closet_unknown, **ALL_VERIFIED)
    target = end_of(commands(outs)[0])
    for t in (20, 23):  # the frontier's move and observation
        outs = list(ex.handle(status(ex.in_flight_id, 2, t * S, target)))
        outs += consistent(ex, closet_unknown, t * S, **ALL_VERIFIED)
    assert [c.action for c in commands(outs)] == ["move"] and ex.finishing == REASON_DONE
    # at home, perception reports a new candidate seen on the way: verify it, do not stop
    outs = list(ex.handle(status(ex.in_flight_id, 2, 40 * S, START)))
    outs += consistent(ex, closet_unknown, 40 * S, states={"A-1": 1, "C-1": 1})
    assert not [o for o in outs if o.topic is schema.SUMMARY] and not ex.finishing
    assert [g.id for g in plans(outs)[0].groups] == ["obj:B-1"]
