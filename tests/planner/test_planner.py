"""The planner end to end: groups, values, strategies, next action, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from services.planner.core import (
    AnalyticRecognitionModel,
    Candidate,
    ClassPrior,
    PlannerParams,
    PlannerState,
    Region,
    VerificationTables,
    combine_belief,
    euclidean_travel_time_fn,
    loss_l1,
    loss_l2,
    loss_l3,
    plan_observations,
    uniform_belief,
)
from services.planner.core.lookup import free_space_pattern
from services.planner.core.planner import prepare
from services.planner.core.travel import grid_travel_time_fn
from services.planner.core.values import t_hat_obj, value_unknown_region

CLASSES = {"A": ClassPrior(100.0, 1.0, 3.0), "B": ClassPrior(50.0, 2.0, 3.0),
           "C": ClassPrior(10.0, 1.0, 3.0)}
PARAMS = PlannerParams(v_robot_m_s=0.25, t_verify_s=3.0, t_map_s=10.0, k_area=185.0)
MODEL = AnalyticRecognitionModel()
EUCLID = euclidean_travel_time_fn(0.25)


def _state(cands=(), regions=(), robot=(0.0, 0.0), elapsed=0.0):
    return PlannerState(robot, robot, elapsed, tuple(cands), tuple(regions), None, CLASSES)


def test_empty_state_plans_to_go_home():
    plan = plan_observations(_state(robot=(1.0, 2.0)), PARAMS, loss_l2(60, 0.01), EUCLID, MODEL)
    assert plan.steps == [] and plan.next_action.kind == "go_home"
    assert plan.total_value == 0.0 and plan.utility == 0.0
    json.dumps(plan.to_dict())


def test_single_candidate_t_obs_is_eq1_from_the_nearest_entry_point():
    tables = VerificationTables()
    state = _state([Candidate("a", "A", (10.0, 0.0))])
    plan = plan_observations(state, PARAMS, loss_l1(), EUCLID, MODEL, tables)
    off, c_vv = free_space_pattern(3.0, 0.25)
    p = combine_belief(MODEL(off, np.zeros(2)), uniform_belief())
    e = 20  # the outer-circle viewpoint facing the robot (bearing 180 deg)
    direct = VerificationTables().eq1(p, c_vv, c_vv[e], c_vv[:, e], 0.0, 3.0).expected_time_s
    g = plan.groups[0]
    assert g.t_obs_s == pytest.approx(direct, abs=1e-6)
    assert plan.steps[0].t_mov_s == pytest.approx(7.0 / 0.25)
    assert plan.total_time_s == pytest.approx(2 * 7.0 / 0.25 + direct, abs=1e-6)
    assert plan.next_action.kind == "verify"
    assert np.linalg.norm(np.array(plan.next_action.target_m) - (10.0, 0.0)) <= 3.0 + 1e-9


def test_parallel_strategy_wins_for_close_candidates_and_both_are_evaluated():
    state = _state([Candidate("a", "A", (8.0, 0.0)), Candidate("c", "C", (8.4, 0.3))])
    plan = plan_observations(state, PARAMS, loss_l1(), EUCLID, MODEL)
    assert len(plan.groups) == 1
    g = plan.groups[0]
    seq, par = g.detail["sequential_s"], g.detail["parallel_s"]
    assert math.isfinite(seq) and math.isfinite(par)
    assert g.t_obs_s == pytest.approx(min(seq, par))
    assert g.strategy == "parallel" and par < seq
    assert g.value == 110.0


def test_parallel_views_that_recognise_nobody_are_no_strategy():
    """Failed views (P = 0) around two candidates' centroid: the parallel strategy would only
    be the cheapest way of giving up; the group is verified one member after the other."""
    a, c = (8.0, 0.0), (8.4, 0.3)
    centre = np.mean([a, c], axis=0)

    def model(vps, obj_xy, cls):
        p = MODEL(vps, obj_xy, cls)
        near_centre = np.linalg.norm(np.asarray(vps) - centre, axis=1) < 3.05
        return np.where(near_centre[:, None], 0.0, p)

    state = _state([Candidate("a", "A", a), Candidate("c", "C", c)])
    plan = plan_observations(state, PARAMS, loss_l1(), EUCLID, model)
    g = plan.groups[0]
    assert g.detail["parallel_s"] == math.inf and g.strategy == "sequential"
    target = np.asarray(plan.next_action.target_m)
    assert np.linalg.norm(target - centre) >= 3.05  # a view that can recognise a member


def test_far_apart_candidates_are_separate_groups_and_sequential_is_used_within():
    state = _state([Candidate("a", "A", (8.0, 0.0)), Candidate("b", "B", (14.5, 0.0))])
    plan = plan_observations(state, PARAMS, loss_l1(), EUCLID, MODEL)
    assert sorted(g.id for g in plan.groups) == ["obj:a", "obj:b"]
    state = _state([Candidate("a", "A", (8.0, 0.0)), Candidate("b", "B", (12.5, 0.0))])
    g = plan_observations(state, PARAMS, loss_l1(), EUCLID, MODEL).groups[0]
    assert g.members == ["a", "b"] and math.isfinite(g.detail["sequential_s"])


def test_region_value_eq9_and_time_eq3():
    reg1 = Region("r1", 4.0, ((5.0, 0.0),), ((5, 0), (7, 0), (7, 2), (5, 2)))
    reg2 = Region("r2", 6.0, ((0.0, 5.0),))
    params = PlannerParams(v_robot_m_s=0.25, t_verify_s=3.0, t_map_s=10.0, k_area=185.0,
                           t_mov_between_objects_s=4.0)
    plan = plan_observations(_state(regions=[reg1, reg2]), params, loss_l1(), EUCLID, MODEL)
    g1 = next(g for g in plan.groups if g.id == "region:r1")
    assert g1.value == pytest.approx(185.0 * 4.0 + 4.0 / 10.0 * (100 + 100 + 10))
    assert g1.value == pytest.approx(value_unknown_region(4.0, 10.0, CLASSES, 185.0))
    off, c_vv = free_space_pattern(3.0, 0.25)
    p = combine_belief(MODEL(off, np.zeros(2)), uniform_belief())
    t_star = VerificationTables().eq1(p, c_vv, c_vv[16], c_vv[:, 16], 0.0, 3.0).expected_time_s
    expect = 10.0 + 4.0 / 10.0 * (1 * t_star + 2 * t_star + 1 * t_star + 4.0 * (4.0 - 1.0))
    assert g1.t_obs_s == pytest.approx(expect, abs=1e-6)
    assert g1.t_obs_s == pytest.approx(10.0 + t_hat_obj(4.0, 10.0, CLASSES, {k: t_star for k in
                                                                           CLASSES}, 4.0))
    assert g1.detail["A_U_m2"] == 10.0


def test_objects_already_found_are_not_expected_in_the_regions():
    """Eq. (9)/(3) with n̄_j reduced by the objects found: A and one B found (candidate or
    verified) leave one B and one C to be found in the unknown area; more found than
    expected leaves none (not a negative number)."""
    reg = Region("r1", 4.0, ((5.0, 0.0),))
    params = PlannerParams(v_robot_m_s=0.25, t_verify_s=3.0, t_map_s=10.0, k_area=185.0,
                           t_mov_between_objects_s=4.0)
    found = {"A": 1, "B": 1, "C": 0}
    state = PlannerState((0.0, 0.0), (0.0, 0.0), 0.0, (), (reg,), 10.0, CLASSES, found)
    g = next(g for g in plan_observations(state, params, loss_l1(), EUCLID, MODEL).groups
             if g.id == "region:r1")
    assert g.value == pytest.approx(185.0 * 4.0 + 4.0 / 10.0 * (50 + 10))
    rest = state.classes_still_unknown()
    assert [rest[c].expected_number for c in "ABC"] == [0.0, 1.0, 1.0]
    assert g.t_obs_s < plan_observations(_state(regions=[reg]), params, loss_l1(), EUCLID,
                                         MODEL).groups[0].t_obs_s
    too_many = PlannerState((0.0, 0.0), (0.0, 0.0), 0.0, (), (reg,), 10.0, CLASSES,
                            {"A": 3, "B": 5, "C": 2})
    g = plan_observations(too_many, params, loss_l1(), EUCLID, MODEL).groups[0]
    assert g.value == pytest.approx(185.0 * 4.0)


def test_nan_positions_are_dropped_with_a_reason():
    cands = [Candidate("bad", "A", (float("nan"), 1.0)), Candidate("ok", "A", (6.0, 0.0)),
             Candidate("weird", "Z", (3.0, 3.0))]
    regs = [Region("rnan", 2.0, ((float("nan"), 0.0),)), Region("rarea", float("nan"), ())]
    plan = plan_observations(_state(cands, regs), PARAMS, loss_l1(), EUCLID, MODEL)
    reasons = {d["id"]: d["reason"] for d in plan.dropped}
    assert set(reasons) == {"bad", "weird", "rnan", "rarea"}
    assert "not finite" in reasons["bad"] and "unknown object class" in reasons["weird"]
    assert [g.id for g in plan.groups] == ["obj:ok"]
    bad_pose = PlannerState((float("nan"), 0.0), (0.0, 0.0), 0.0, tuple(cands), (), None,
                            CLASSES)
    plan = plan_observations(bad_pose, PARAMS, loss_l1(), EUCLID, MODEL)
    assert plan.errors and plan.steps == [] and plan.utility == -math.inf
    json.dumps(plan.to_dict())


def _boxed_grid():
    """10 x 6 m free grid with a closed square wall around (7, 3): nothing inside reachable."""
    occ = np.zeros((60, 100), bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    occ[5:56, 25] = True  # a partition with a gap at the top
    occ[20:41, 60] = occ[20:41, 80] = True  # square wall around (7, 3)
    occ[20, 60:81] = occ[40, 60:81] = True
    return grid_travel_time_fn(occ, 0.1, (0.0, 0.0), 0.25, 0.0)


def test_candidate_with_no_reachable_viewpoint_is_dropped():
    fn = _boxed_grid()
    params = PlannerParams(v_robot_m_s=0.25, t_verify_s=3.0)
    classes = {"A": ClassPrior(100.0, 1.0, 0.9)}  # all viewpoints inside the walled square
    state = PlannerState((1.0, 1.0), (1.0, 1.0), 0.0,
                         (Candidate("in", "A", (7.0, 3.0)), Candidate("out", "A", (4.0, 1.5))),
                         (), None, classes)
    plan = plan_observations(state, params, loss_l1(), fn, MODEL)
    assert {d["id"]: d["reason"] for d in plan.dropped} == {
        "in": "no reachable verification viewpoint"}
    assert [g.id for g in plan.groups] == ["obj:out"]
    # The partition makes the route longer than the straight line.
    assert plan.total_time_s > 2 * (np.hypot(3.0, 0.5) - 0.9) / 0.25


def test_region_with_no_reachable_entry_point_is_dropped():
    fn = _boxed_grid()
    regs = [Region("walled", 2.0, ((7.0, 3.0),)), Region("open", 2.0, ((2.0, 4.0),))]
    plan = plan_observations(_state(regions=regs, robot=(1.0, 1.0)), PARAMS, loss_l1(), fn,
                             MODEL)
    assert {d["id"] for d in plan.dropped} == {"walled"}
    assert [g.id for g in plan.groups] == ["region:open"]


def test_broken_injected_functions_do_not_crash():
    def raising(a, b):
        raise RuntimeError("map not ready")

    state = _state([Candidate("a", "A", (5.0, 0.0))], [Region("r", 3.0, ((2.0, 2.0),))])
    plan = plan_observations(state, PARAMS, loss_l1(), raising, MODEL)
    assert plan.errors and plan.steps == []
    plan = plan_observations(state, PARAMS, loss_l1(), lambda a, b: np.zeros((1, 1)), MODEL)
    assert any("shape" in e for e in plan.errors)
    plan = plan_observations(state, PARAMS, loss_l1(), EUCLID, lambda v, o, c: np.zeros(3))
    assert any("p_recog_by_bin" in e for e in plan.errors)
    assert all(math.isfinite(g.t_obs_s) for g in plan.groups)  # P = 0: all 24 tried


def test_hard_deadline_respected_and_elapsed_time_counts():
    cands = [Candidate("a", "A", (8.0, 0.0)), Candidate("b", "B", (0.0, -8.0))]
    free = plan_observations(_state(cands), PARAMS, loss_l3(1000.0), EUCLID, MODEL)
    assert len(free.steps) == 2
    late = plan_observations(_state(cands, elapsed=990.0), PARAMS, loss_l3(1000.0), EUCLID, MODEL)
    assert late.steps == [] and late.next_action.kind == "go_home"
    assert late.elapsed_s == 990.0


def test_plan_is_json_serialisable_and_consistent():
    cands = [Candidate("a", "A", (8.0, 0.0)), Candidate("b", "B", (0.0, 7.0))]
    regs = [Region("r", 3.0, ((-5.0, 0.0),))]
    plan = plan_observations(_state(cands, regs), PARAMS, loss_l2(80.0, 0.01), EUCLID, MODEL)
    d = json.loads(json.dumps(plan.to_dict()))
    assert d["loss"]["name"] == "L2"
    assert plan.total_value == pytest.approx(sum(s.value for s in plan.steps))
    if plan.steps:
        assert plan.total_time_s == pytest.approx(plan.steps[-1].t_cum_s + plan.t_return_s)
    assert plan.utility == pytest.approx(plan.total_value - plan.loss_value)


def test_known_orientation_changes_verification_time():
    tables = VerificationTables()
    t = {}
    for name, belief in (("uniform", None), ("face_on", tuple(np.eye(8)[0])),
                         ("oblique", tuple(np.eye(8)[1]))):
        st = _state([Candidate("a", "A", (8.0, 0.0), belief)])
        t[name] = prepare(st, PARAMS, loss_l1(), EUCLID, MODEL, tables).groups[0].t_obs_s
    assert t["face_on"] < t["uniform"] < t["oblique"]


def test_invalid_beliefs_fall_back_to_uniform_with_an_error_line():
    cands = [Candidate("short", "A", (6.0, 0.0), (1.0, 2.0, 3.0)),
             Candidate("nan", "A", (0.0, 8.0), tuple([float("nan")] * 8)),
             Candidate("neg", "A", (-8.0, 0.0), tuple([-1.0] + [1.0] * 7))]
    plan = plan_observations(_state(cands), PARAMS, loss_l1(), EUCLID, MODEL)
    assert len(plan.errors) == 3 and all("uniform" in e for e in plan.errors)
    assert len(plan.groups) == 3


def test_members_it_cannot_hand_over_to_do_not_hide_their_group() -> None:
    """Four candidates in one group (too many for one parallel view); the outer circles of
    two of them (where a sequential plan enters each member) are out of reach, so every
    order of the group is infinite: the group is planned member by member instead, the two
    reachable ones are planned, and the two without an entry point are dropped with that
    reason (before, the whole group was dropped)."""
    cands = [Candidate("a", "A", (6.0, 0.0)), Candidate("t1", "B", (7.5, 0.0)),
             Candidate("t2", "B", (9.0, 0.0)), Candidate("c", "C", (10.5, 0.0))]
    blocked = np.array([[7.5, 0.0], [9.0, 0.0]])

    def outer_of_t(p: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(p[:, None, :] - blocked[None], axis=2)
        return np.isclose(d, 3.0, atol=1e-6).any(axis=1)

    def travel(a, b):
        t = EUCLID(a, b)
        t[outer_of_t(np.asarray(a, float).reshape(-1, 2)), :] = np.inf
        t[:, outer_of_t(np.asarray(b, float).reshape(-1, 2))] = np.inf
        return t

    plan = plan_observations(_state(cands), PARAMS, loss_l1(), travel, MODEL)
    ids = {g.id for g in plan.groups}
    assert {"obj:a", "obj:c"} <= ids, ids
    dropped = {d["id"]: d["reason"] for d in plan.dropped}
    assert {"obj:t1", "obj:t2"} <= set(dropped) and "entry point" in dropped["obj:t1"]
