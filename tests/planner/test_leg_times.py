"""Honest leg times: taut paths, the turns a leg costs, and the soft deadline's guard.

- Walk paths are pulled taut along their whole length, not only at the grid path's corners,
  so a leg around one corner turns once; they stay on cells the robot may stand on; a last
  segment shorter than a cell's diagonal is not walked (two turns in place for centimetres).
- What a leg costs beyond field distance / v is a quarter turn (its first turn, heading
  unknown) plus what is learned from the moves the executive sends (the motion model on the
  path walked minus its first turn and the field's time), and it prices every leg of the
  next plan.
- Under the soft deadline the executive does not start a group whose estimated end plus
  the way home (motion model, turns included) adds more loss than the group is worth.
- Under the hard deadline the way home must fit after every first part of the queued steps,
  with a home reserve of one quarter turn; the planner plans against the same t_limit.
- The order search has the node's wall-clock cap live, and none in a replay.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from services.bus import schema
from services.mapper.core.grid_map import GridGeometry
from services.planner import world_model
from services.planner.node import build_handler
from services.planner.world_model import pull_taut
from tests.planner.test_executive import START, S, commands, consistent, status
from tests.planner.test_executive import grid_msg as grid_msg  # noqa: F401 (fixture)

RES_M = 0.05


def _corridor() -> tuple[np.ndarray, GridGeometry]:
    """An L: free x in 0..4, y in 0..1 and x in 3..4, y in 0..4 (a 1 m wide corridor)."""
    n = 80
    geo = GridGeometry(0.0, 0.0, RES_M, n, n)
    xs = (np.arange(n) + 0.5) * RES_M
    gx, gy = np.meshgrid(xs, xs)
    ok = ((gx > 0.2) & (gx < 3.8) & (gy > 0.2) & (gy < 0.8)) | \
        ((gx > 3.2) & (gx < 3.8) & (gy > 0.2) & (gy < 3.8))
    return ok, geo


def _on_cells(start, path: np.ndarray, ok: np.ndarray, geo: GridGeometry) -> bool:
    seq = np.vstack([np.asarray([start], float), path])
    samples = np.concatenate([np.linspace(p, q, 200) for p, q in
                              zip(seq[:-1], seq[1:], strict=True)])
    ix, iy, inside = geo.world_to_cell(samples)
    return bool(np.all(inside) and np.all(ok[iy, ix]))


def test_a_path_around_one_corner_turns_once() -> None:
    ok, geo = _corridor()
    start = (0.5, 0.5)
    # a grid path that stair-steps at its corners (what an 8/16-connected search returns)
    corners = np.array([[2.9, 0.5], [3.1, 0.7], [3.3, 0.7], [3.5, 0.9], [3.5, 3.5]])
    path = pull_taut(start, corners, ok, geo)
    assert _on_cells(start, path, ok, geo)
    assert len(path) == 2, path  # one waypoint at the corner, then the end
    assert np.allclose(path[-1], [3.5, 3.5])


def test_sight_lines_tested_coarse_first_give_every_sample_s_verdict() -> None:
    """_clear_from rejects on a subset of the samples first; the verdicts must be those of
    testing all of them (random walls, anchors and targets, skip radius on and off)."""
    rng = np.random.default_rng(11)
    geo = GridGeometry(0.0, 0.0, RES_M, 120, 100)
    for trial in range(40):
        ok = rng.uniform(size=(100, 120)) > 0.02 * (trial % 5)
        for _ in range(3):  # walls of a few cells
            x0, y0 = rng.integers(0, 110), rng.integers(0, 90)
            ok[y0:y0 + rng.integers(1, 10), x0:x0 + rng.integers(1, 10)] = False
        a = rng.uniform([0.0, 0.0], [6.0, 5.0])
        targets = rng.uniform([-0.5, -0.5], [6.5, 5.5], size=(int(rng.integers(1, 60)), 2))
        for skip_m in (0.0, 1.5 * RES_M):
            d = np.linalg.norm(targets - a[None, :], axis=1)
            n = max(int(np.ceil(d.max() / (0.25 * RES_M))), 1)
            every = world_model._samples_clear(a, targets, d, np.linspace(0.0, 1.0, n + 1),
                                               ok, geo, skip_m)
            got = world_model._clear_from(a, targets, ok, geo, 0.25 * RES_M, skip_m)
            assert got.tolist() == every.tolist()


def test_a_last_segment_shorter_than_a_cell_diagonal_is_not_walked() -> None:
    ok, geo = _corridor()
    start = (0.525, 0.425)  # cell centres of row 8 (y 0.40..0.45)
    p, q = [3.025, 0.425], [3.025, 0.475]  # q one cell up, in row 9
    assert len(pull_taut(start, np.array([p, q]), ok, geo)) == 1  # open: straight to q
    blocked = ok.copy()
    blocked[9, 20:58] = False  # row 9 closed from x 1.0 to 2.9: q only via p
    path = pull_taut(start, np.array([p, q]), blocked, geo)
    assert np.allclose(path, [p]), path  # the 5 cm step to q (two turns) not walked
    assert _on_cells(start, path, blocked, geo)


def test_the_leg_turn_is_learned_from_the_moves_sent(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "soft"])
    ex.start()
    allowance_s = ex.mission.motion.leg_turn_allowance_s()
    assert ex._planning_params().leg_turn_s == allowance_s  # prior: a quarter turn
    ex.handle(status(1, 2, 5 * S, START))
    consistent(ex, grid_msg, 5 * S)
    step = ex.in_flight
    assert step.action == "move" and math.isfinite(step.plan_s)
    path = np.column_stack([step.fields["path_x_m"], step.fields["path_y_m"]])
    motion = ex.mission.motion
    model_s, _ = motion.path_s(START, ex.robot_yaw, path)
    first_s = motion.first_turn_s(START, ex.robot_yaw, path)
    assert first_s == motion.turn_s(ex.robot_yaw, math.atan2(path[0, 1] - START[1],
                                                             path[0, 0] - START[0]))
    # the leg's own first turn is not learned from; its corners and detours are
    assert ex.leg_excess_s == [model_s - first_s - step.plan_s]
    expected = max(allowance_s + (model_s - first_s - step.plan_s) / 2.0, 0.0)
    assert math.isclose(ex._planning_params().leg_turn_s, expected * ex._scale())


def test_a_first_turn_of_half_a_turn_does_not_price_the_legs_after_it() -> None:
    """The move after the look-around starts facing away from its target: that turn is the
    heading the robot happened to have, and the next legs are priced a quarter turn."""
    from services.planner.core.motion import MotionModel

    m = MotionModel(v_robot_m_s=0.5, yaw_rate_rad_s=0.8, capture_s=1.0, t_verify_s=3.0)
    path = np.array([[2.0, 0.0]])
    assert m.first_turn_s((0.0, 0.0), math.pi, path) == pytest.approx(math.pi / 0.8)
    assert m.first_turn_s((0.0, 0.0), 0.0, path) == 0.0
    assert m.first_turn_s((0.0, 0.0), 0.0, np.zeros((0, 2))) == 0.0
    # a path that starts with a duplicate of the start point turns towards the next one
    assert m.first_turn_s((0.0, 0.0), 0.0, np.array([[0.0, 0.0], [0.0, 1.0]])) == \
        pytest.approx(0.5 * math.pi / 0.8)
    total_s, _ = m.path_s((0.0, 0.0), math.pi, path)
    assert total_s == pytest.approx(math.pi / 0.8 + 4.0)


def _pessimistic(ex, factor: float) -> None:
    """Make the planner believe the robot is ``factor`` times faster than it is, so its plans
    end later than they say."""
    p = ex.mission.params
    ex.mission = dataclasses.replace(
        ex.mission, params=dataclasses.replace(p, v_robot_m_s=p.v_robot_m_s * factor,
                                               t_verify_s=p.t_verify_s / factor))


def test_the_soft_deadline_refuses_a_group_whose_lateness_costs_more_than_it_is_worth(
        grid_msg) -> None:
    # t_limit 8 s, 5 s gone: every group ends well past it by the motion model; with k_limit
    # large, its added loss exceeds its value, although the 10x optimistic plan wants it
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "soft", "--t-limit", "8"])
    _pessimistic(ex, 10.0)
    ex.mission = dataclasses.replace(
        ex.mission, loss=dataclasses.replace(ex.mission.loss, k_limit=50.0))
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": None})
    plans = [o.msg for o in outs if o.topic is schema.PLAN]
    assert plans[0].groups  # the plan wanted a group ...
    assert not any(c.action in ("move", "verify") and c.path_x_m for c in commands(outs))
    summary = [o.msg for o in outs if o.topic is schema.SUMMARY]
    assert len(summary) == 1  # ... and the robot, at home, stopped instead
    doc = json.loads(summary[0].json)
    assert doc["stop_reason"].startswith("deadline:") and "lateness" in doc["stop_reason"]
    assert ex.deadline_dropped


def test_the_soft_deadline_still_sends_what_is_worth_its_lateness(grid_msg) -> None:
    # the same state with a small k_limit: a little lateness costs less than an object
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "soft", "--t-limit", "8"])
    _pessimistic(ex, 10.0)
    ex.mission = dataclasses.replace(
        ex.mission, loss=dataclasses.replace(ex.mission.loss, k_limit=1e-3))
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": None})
    move = commands(outs)[0]
    assert move.action == "move" and len(move.path_x_m) >= 1
    assert not ex.deadline_dropped


def test_the_search_is_capped_by_the_wall_clock_live_but_not_in_a_replay() -> None:
    from services.planner.node import build_live_handler
    from services.replay.check import run_handler_offline

    assert build_handler(["--scenario", "paper_fig10", "--loss", "hard"])._search_budget() is None
    ex = build_live_handler(["--scenario", "paper_fig10", "--loss", "hard"])
    budget = ex._search_budget()
    assert budget is not None and budget.time_s == 1.0 and budget.clock is not None
    assert build_live_handler(["--scenario", "paper_fig10", "--search-wall-s", "0"]
                              )._search_budget() is None
    run_handler_offline(ex, [])  # offline: the plan may depend on the recording only
    assert ex._search_budget() is None


def test_the_hard_guard_keeps_the_home_reserve_after_every_step(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "hard", "--t-limit", "60"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    consistent(ex, grid_msg, 5 * S, regions={"entries": None})
    steps = [ex.in_flight, *ex.queue]  # the move and the verify, already sent
    assert [s.action for s in steps] == ["move", "verify"]
    reserve_s = ex._home_reserve_s()
    assert reserve_s == ex.mission.motion.leg_turn_allowance_s()  # margin 1 in the sim
    steps_s, home_s = ex._projected_s(steps)
    end_s = ex._elapsed_s() + steps_s + home_s  # home after both steps

    def guard(t_limit_s: float) -> str:
        ex.mission = dataclasses.replace(
            ex.mission, loss=dataclasses.replace(ex.mission.loss, t_limit_s=t_limit_s))
        return ex._deadline_problem(steps, charge=False)

    assert guard(end_s + reserve_s + 0.01) == ""
    assert "home reserve" in guard(end_s + 0.5 * reserve_s)  # fits t_limit, not the reserve
    # the planner plans against the same reserve
    assert ex._planning_loss().t_limit_s == ex.mission.loss.t_limit_s - reserve_s


def _look_plan(cid: str, viewpoint: list[float]):
    """A plan with no group: the planner rejected a single look at ``cid`` from
    ``viewpoint`` by its own estimate (with its heading allowances)."""
    from services.planner.core import Plan

    return Plan([], 0.0, 0.0, 0.0, 0.0, 0.0, {}, dropped=[
        {"id": "obj:" + cid, "reason": "one look: no viewpoint from which a look ends in time",
         "looks": [{"viewpoint_m": viewpoint, "value": 50.0, "look_s": 99.0}]}])


def test_a_rejected_look_is_sent_when_the_guards_own_estimate_fits(grid_msg) -> None:
    """Before going home under L3, the executive estimates the planner's rejected single
    looks as it would send them (the robot's heading, both paths): one that fits t_limit
    less the home reserve is sent, one that does not is not, and none under L1."""
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "hard", "--t-limit", "60"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    consistent(ex, grid_msg, 5 * S, regions={"entries": None})
    cid = "B-1"
    plan = _look_plan(cid, [2.8, 3.9])  # 1 m in front of B-1
    steps = ex._last_look(plan)
    assert [s.action for s in steps] == ["move", "verify"]
    assert steps[1].fields["target_id"] == cid and ex.verify_attempts[cid] == 1
    verify_yaw = steps[1].fields["yaw_rad"]
    assert verify_yaw == pytest.approx(math.atan2(4.9 - 3.9, 0.0))  # it faces B-1
    steps_s, home_s = ex._projected_s(steps)
    end_s = ex._elapsed_s() + ex.mission.planning_charge_s + steps_s + home_s
    reserve_s = ex._home_reserve_s()

    def with_limit(t_limit_s: float) -> list:
        ex.mission = dataclasses.replace(
            ex.mission, loss=dataclasses.replace(ex.mission.loss, t_limit_s=t_limit_s))
        return ex._last_look(plan)

    assert with_limit(end_s + reserve_s + 0.01) != []
    attempts = ex.verify_attempts[cid]
    assert with_limit(end_s + reserve_s - 0.01) == []  # fits t_limit, not the reserve
    assert ex.verify_attempts[cid] == attempts  # no attempt counted for a look not sent
    soft = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    soft.start()
    soft.handle(status(1, 2, 5 * S, START))
    consistent(soft, grid_msg, 5 * S, regions={"entries": None})
    assert soft._last_look(plan) == []
