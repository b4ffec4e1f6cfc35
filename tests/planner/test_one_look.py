"""One-look attempts: a candidate whose whole verification plan misses the deadline may still
be worth one image from one viewpoint, valued at V * P_recog there."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from services.planner.core import (
    Candidate,
    PlannerState,
    loss_l1,
    loss_l2,
    loss_l3,
    plan_observations,
)
from services.planner.core.planner import GOAL, LAST_LOOKS_PER_CANDIDATE, ROBOT, prepare
from tests.planner.helpers import SMALL_CLASSES as CLASSES
from tests.planner.helpers import SMALL_MODEL as MODEL
from tests.planner.helpers import SMALL_PARAMS as PARAMS
from tests.planner.helpers import SMALL_TT as TT

STATE = PlannerState((0.5, 2.5), (0.5, 2.5), 0.0, (Candidate("A-1", "A", (3.5, 2.5)),), (),
                     None, CLASSES)


def _times():
    """(whole plan's time, every viewpoint's look-then-home time, P, the look prep)."""
    whole = prepare(STATE, PARAMS, loss_l1(), TT, MODEL).problem.route_time([0])
    look = prepare(STATE, PARAMS, loss_l1(), TT, MODEL, one_look={"A-1"})
    tt = look.ctx.tt
    cv = look.members_of[0][0]
    idx = cv.vp_idx[cv.usable & (cv.p > 0)]
    p = cv.p[cv.usable & (cv.p > 0)]
    t_look = tt[ROBOT, idx] + PARAMS.t_verify_s + tt[idx, GOAL]
    return whole, idx, p, t_look, look


def _brute_force_best(loss, idx, p, t_look, base_s):
    """The viewpoint with the largest V * P - extra loss, by enumeration."""
    best, best_gain = None, -math.inf
    for k in range(len(idx)):
        gain = 100.0 * p[k] - (loss(t_look[k]) - loss(base_s))
        if gain > best_gain + 1e-12:
            best, best_gain = k, gain
    return best, best_gain


def test_a_candidate_whose_whole_plan_misses_the_deadline_gets_one_look():
    whole, idx, p, t_look, look = _times()
    assert t_look.min() < whole
    t_limit = 0.5 * (t_look.min() + whole)  # the nearest look fits, the whole plan not
    loss = loss_l3(t_limit)
    # the paper's whole groups only: nothing fits, the robot goes home
    paper = plan_observations(STATE, replace(PARAMS, one_look=False), loss, TT, MODEL)
    assert paper.steps == [] and paper.next_action.kind == "go_home"
    plan = plan_observations(STATE, PARAMS, loss, TT, MODEL)
    assert [s.group_id for s in plan.steps] == ["obj:A-1"]
    group = next(g for g in plan.groups if g.id == "obj:A-1")
    assert group.strategy == "one_look"
    k, _ = _brute_force_best(loss, idx, p, t_look, look.ctx.tt[ROBOT, GOAL])
    assert group.value == pytest.approx(100.0 * p[k])
    assert plan.total_time_s == pytest.approx(t_look[k])
    assert plan.total_time_s < t_limit
    assert plan.next_action.kind == "verify"
    assert plan.next_action.target_m == pytest.approx(look.ctx.points[idx[k]].tolist())


def test_one_look_under_the_soft_loss_weighs_chance_against_lateness():
    _, idx, p, t_look, _ = _times()
    loss = loss_l2(float(t_look.min()), 2.0)  # every look is late, the far ones more so
    look = prepare(STATE, PARAMS, loss, TT, MODEL, one_look={"A-1"})
    k, _ = _brute_force_best(loss, idx, p, t_look, look.ctx.tt[ROBOT, GOAL])
    (group,) = look.groups
    assert group.strategy == "one_look"
    assert group.value == pytest.approx(100.0 * p[k])
    assert look.rep[0] == idx[k]
    assert look.problem.route_time([0]) == pytest.approx(t_look[k])


def test_without_a_deadline_nothing_is_left_out_so_no_look_is_offered():
    plan = plan_observations(STATE, PARAMS, loss_l1(), TT, MODEL)
    assert [g.strategy for g in plan.groups] != ["one_look"]
    assert [s.group_id for s in plan.steps] == ["obj:A-1"]
    assert plan.total_value == pytest.approx(100.0)


def test_no_look_when_no_viewpoint_ends_in_time():
    _, _, _, t_look, _ = _times()
    loss = loss_l3(0.9 * float(t_look.min()))
    plan = plan_observations(STATE, PARAMS, loss, TT, MODEL)
    assert plan.steps == [] and plan.next_action.kind == "go_home"
    look = prepare(STATE, PARAMS, loss, TT, MODEL, one_look={"A-1"})
    assert look.groups == [] and any("one look" in d["reason"] for d in look.dropped)
    # the plan still names the most valuable viewpoints of the look that did not fit, for
    # the executive's own estimate (Executive._last_look)
    (drop,) = [d for d in plan.dropped if d.get("looks")]
    assert drop["id"] == "obj:A-1"
    values = [lk["value"] for lk in drop["looks"]]
    assert 0 < len(values) <= LAST_LOOKS_PER_CANDIDATE and values == sorted(values)[::-1]
    _, idx, p, t_look, prep = _times()
    best = [prep.ctx.points[i].tolist() for i in idx[p == p.max()]]
    assert drop["looks"][0]["viewpoint_m"] in best
    assert values[0] == pytest.approx(100.0 * p.max())
