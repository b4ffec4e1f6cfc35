"""Order planning (Sec. IV-C): exhaustive search, exact DP and anytime agree."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from services.planner.core import (
    Loss,
    OrderProblem,
    anytime,
    brute_force,
    exact_dp,
    loss_l1,
    loss_l2,
    loss_l3,
    loss_table,
    make_loss,
    solve_order,
    upper_bound,
)

from .helpers import random_order_problem


def _loss_for(i: int, rng: np.random.Generator) -> Loss:
    return [loss_l1(), loss_l2(float(rng.uniform(20, 250)), float(rng.uniform(0.001, 0.1))),
            loss_l3(float(rng.uniform(20, 300))),
            loss_table([(0.0, 0.0), (float(rng.uniform(30, 150)), 0.0),
                        (400.0, float(rng.uniform(50, 500)))])][i % 4]


def _same(a, b) -> bool:
    return a.utility == b.utility or math.isclose(a.utility, b.utility, rel_tol=1e-9,
                                                  abs_tol=1e-7)


def test_240_random_instances_brute_force_dp_anytime_agree():
    rng = np.random.default_rng(2024)
    for i in range(240):
        n = int(rng.integers(0, 9))
        prob = random_order_problem(n, rng, _loss_for(i, rng))
        ref = brute_force(prob)
        dp = exact_dp(prob)
        an = anytime(prob, np.random.default_rng(i), max_iters=30)
        assert _same(ref, dp), (i, ref, dp)
        assert math.isclose(ref.time_s, dp.time_s, rel_tol=1e-9, abs_tol=1e-7), i
        assert _same(ref, an), (i, ref.utility, an.utility)
        assert an.upper_bound >= ref.utility - 1e-7
        # The reported evaluation is the plan's own.
        v, t, _, u = prob.evaluate(dp.sequence)
        assert t == pytest.approx(dp.time_s) and (u == dp.utility or u == pytest.approx(dp.utility))


def test_empty_plan_is_a_candidate_and_wins_when_everything_is_late():
    rng = np.random.default_rng(1)
    prob = random_order_problem(5, rng, loss_l3(1.0))  # nothing fits in 1 s
    for res in (brute_force(prob), exact_dp(prob), anytime(prob, rng, 5)):
        assert res.sequence == [] and res.utility == -math.inf


def test_deadline_counts_from_mission_start():
    rng = np.random.default_rng(2)
    base = random_order_problem(4, rng, loss_l3(200.0))
    fresh = exact_dp(base)
    late = exact_dp(OrderProblem(base.values, base.t_obs_s, base.t_from_start_s,
                                 base.t_to_goal_s, base.t_between_s, base.t_start_goal_s,
                                 150.0, base.loss))
    assert late.time_s <= 50.0 or late.sequence == []
    assert late.value <= fresh.value


def test_exact_dp_16_groups_matches_anytime_lower_bound_and_is_optimal_vs_anytime():
    rng = np.random.default_rng(16)
    prob = random_order_problem(16, rng, loss_l2(250.0, 0.01))
    dp = exact_dp(prob)
    an = anytime(prob, np.random.default_rng(0), max_iters=40)
    assert dp.utility >= an.utility - 1e-9
    assert upper_bound(prob) >= dp.utility - 1e-9


def test_anytime_60_groups_returns_plan_and_bound():
    rng = np.random.default_rng(60)
    prob = random_order_problem(60, rng, loss_l2(600.0, 0.01))
    res = solve_order(prob, "auto", np.random.default_rng(0), max_iters=3)
    assert res.method == "anytime" and len(set(res.sequence)) == len(res.sequence)
    assert res.upper_bound >= res.utility
    again = solve_order(prob, "auto", np.random.default_rng(0), max_iters=3)
    assert again.sequence == res.sequence  # deterministic given the seed


def test_losses_equations_4_to_6_and_table():
    assert loss_l1()(1e9) == 0.0
    l2 = loss_l2(60.0, 0.01)
    assert l2(59.9) == 0.0 and l2(76.6) == pytest.approx(0.01 * 16.6 ** 2)
    l3 = loss_l3(60.0)
    assert l3(59.99) == 0.0 and l3(60.0) == math.inf
    lt = loss_table([(0, 0), (60, 0), (120, 100)])
    assert lt(90) == pytest.approx(50.0) and lt(180) == pytest.approx(200.0)
    assert lt(-5) == 0.0
    assert np.allclose(l2.vec(np.array([10.0, 70.0])), [0.0, 1.0])
    assert math.isinf(l2(float("nan")))
    json.dumps(lt.to_dict())
    assert make_loss("soft", 60, 0.01).kind == "soft" and make_loss("L3", 60).kind == "hard"


@pytest.mark.parametrize("bad", [[(0, 0), (10, -1)], [(10, 0), (5, 1)], [], [(0, float("nan"))]])
def test_bad_loss_tables_are_rejected(bad):
    with pytest.raises(ValueError):
        loss_table(bad)


def test_bad_loss_names_and_parameters():
    with pytest.raises(ValueError):
        make_loss("L9")
    with pytest.raises(ValueError):
        loss_l2(float("inf"), 0.1)
    with pytest.raises(ValueError):
        loss_l2(60.0, -1.0)


def test_dp_refuses_too_many_groups():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        exact_dp(random_order_problem(19, rng, loss_l1()))
