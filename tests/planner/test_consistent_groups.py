"""Group costs the robot can keep: one entry point per group, subsets of groups, turns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.planner.core import (
    AnalyticRecognitionModel,
    Candidate,
    ClassPrior,
    PlannerParams,
    PlannerState,
    euclidean_travel_time_fn,
    loss_l1,
    loss_l3,
    plan_observations,
)
from services.planner.core.group_verification import verify_group
from services.planner.core.planner import GOAL, ROBOT, prepare

V_M_S = 0.4
CLASSES = {"A": ClassPrior(100.0, 1.0, 1.2), "B": ClassPrior(50.0, 2.0, 1.2),
           "C": ClassPrior(10.0, 1.0, 1.2)}
MODEL = AnalyticRecognitionModel(max_range_m=1.2).p_by_bin
TT = euclidean_travel_time_fn(V_M_S)


def _state(cands, robot=(0.5, 2.5), elapsed_s=0.0) -> PlannerState:
    return PlannerState(robot, robot, elapsed_s,
                        tuple(Candidate(i, c, xy) for i, c, xy in cands), (), None, CLASSES)


def test_entry_and_exit_are_the_points_the_verification_plan_starts_and_ends_at():
    params = PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0)
    state = _state([("A-1", "A", (3.0, 1.0)), ("B-1", "B", (3.0, 4.0)), ("C-1", "C", (5.5, 2.5))])
    prep = prepare(state, params, loss_l1(), TT, MODEL)
    tt, rep, pr = prep.ctx.tt, prep.rep, prep.problem
    assert len(prep.groups) == 3
    for g in range(3):
        e = rep[g]
        assert e in prep.entries[g]
        assert pr.t_from_start_s[g] == pytest.approx(tt[ROBOT, e])
        assert pr.t_to_goal_s[g] == pytest.approx(tt[e, GOAL])
        gv = verify_group(prep.ctx, prep.members_of[g], prep.pviews[g], e, e)
        assert pr.t_obs_s[g] == pytest.approx(gv.expected_time_s)
        for h in range(3):
            if h != g:
                assert pr.t_between_s[g, h] == pytest.approx(tt[e, rep[h]])
    # the plan's time is a sum of legs the robot really drives: never below the
    # minimum-over-entry-pairs decomposition of the paper (which crosses groups for free)
    paper = prepare(state, PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0,
                                         consistent_entries=False), loss_l1(), TT, MODEL)
    seq = [0, 1, 2]
    assert pr.route_time(seq) >= paper.problem.route_time(seq) - 1e-9


def test_a_robot_inside_a_groups_range_still_pays_for_reaching_its_entry():
    params = PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0)
    state = _state([("A-1", "A", (1.2, 2.5))])  # 0.7 m from the robot: inside its range
    prep = prepare(state, params, loss_l1(), TT, MODEL)
    assert prep.problem.t_from_start_s[0] > 0.0 and prep.problem.t_to_goal_s[0] > 0.0
    paper = prepare(state, PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0,
                                         consistent_entries=False), loss_l1(), TT, MODEL)
    assert paper.problem.t_from_start_s[0] == 0.0  # the paper's zero-cost group


def test_a_group_too_long_for_the_deadline_still_yields_its_best_subset():
    params = PlannerParams(v_robot_m_s=V_M_S, t_verify_s=6.0, t_map_s=2.0)
    # four candidates within 1.2 m of each other's range: one group
    cands = [("A-1", "A", (4.0, 2.0)), ("B-1", "B", (4.6, 2.4)), ("B-2", "B", (4.0, 3.0)),
             ("C-1", "C", (4.6, 3.2))]
    state = _state(cands)
    whole = prepare(state, params, loss_l1(), TT, MODEL)
    assert len(whole.groups) == 1 and len(whole.groups[0].members) == 4
    t_all = whole.problem.route_time([0])
    single = prepare(_state(cands[:1]), params, loss_l1(), TT, MODEL)
    t_a = single.problem.route_time([0])
    assert t_a < t_all
    t_limit = 0.5 * (t_a + t_all)  # A alone fits, the whole group does not
    plan = plan_observations(state, params, loss_l3(t_limit), TT, MODEL)
    assert [s.group_id for s in plan.steps] != []
    assert plan.total_time_s < t_limit and plan.total_value >= 100.0
    assert "obj:A-1" in {s.group_id for s in plan.steps}
    # without a deadline the whole group is still planned as one
    plan_l1 = plan_observations(state, params, loss_l1(), TT, MODEL)
    assert [s.group_id for s in plan_l1.steps] == ["obj:A-1+B-1+B-2+C-1"]


def test_every_leg_pays_the_declared_turn():
    base = PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0)
    turn = PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0,
                         leg_turn_s=0.5 * math.pi / 0.8)
    state = _state([("A-1", "A", (3.0, 1.0))])
    a = prepare(state, base, loss_l1(), TT, MODEL).problem
    b = prepare(state, turn, loss_l1(), TT, MODEL).problem
    assert b.t_from_start_s[0] == pytest.approx(a.t_from_start_s[0] + turn.leg_turn_s)
    assert b.t_obs_s[0] > a.t_obs_s[0]
    assert np.isfinite(b.route_time([0]))


def test_every_group_pays_the_planning_cycle_that_follows_it():
    base = PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0)
    charged = PlannerParams(v_robot_m_s=V_M_S, t_verify_s=3.0, t_map_s=2.0, replan_s=0.5)
    state = _state([("A-1", "A", (3.0, 1.0)), ("B-1", "B", (3.0, 4.0))])
    a = prepare(state, base, loss_l1(), TT, MODEL).problem
    b = prepare(state, charged, loss_l1(), TT, MODEL).problem
    assert b.t_obs_s == pytest.approx(a.t_obs_s + 0.5)
    assert b.route_time([0, 1]) == pytest.approx(a.route_time([0, 1]) + 1.0)
