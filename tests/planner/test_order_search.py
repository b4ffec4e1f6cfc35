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
from services.planner.core.search import (
    CALL_WORK,
    DEFAULT_MAX_WORK,
    SearchBudget,
    early_value_order,
    fractional_bound,
    knapsack_bound,
)

from .helpers import dist_s, random_order_problem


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


# --- anytime budget, early exit and the upper bound -------------------------------------


def _grid_problem(n: int, seed: int, loss: Loss) -> OrderProblem:
    """benchmarks/planner.py's random_problem: n groups in a square of side 4 sqrt(n) m."""
    rng = np.random.default_rng(seed)
    side = 4.0 * np.sqrt(n)
    pts, s = rng.uniform(0, side, (n, 2)), rng.uniform(0, side, 2)
    return OrderProblem(rng.uniform(10, 100, n), rng.uniform(5, 30, n),
                        dist_s(s[None], pts)[0], dist_s(pts, s[None])[:, 0], dist_s(pts, pts),
                        0.0, 0.0, loss)


class _FakeClock:
    """A clock that advances by a fixed step every time it is read."""

    def __init__(self, step_s: float) -> None:
        self.now_s, self.step_s = 0.0, step_s

    def __call__(self) -> float:
        self.now_s += self.step_s
        return self.now_s


def test_upper_bound_is_valid_and_tighter_than_the_fractional_one():
    rng = np.random.default_rng(77)
    closed: dict[str, list[float]] = {}
    for i in range(320):
        n = int(rng.integers(0, 11))
        prob = random_order_problem(n, rng, _loss_for(i, rng))
        opt = exact_dp(prob).utility
        kb, fb, ub = knapsack_bound(prob), fractional_bound(prob), upper_bound(prob)
        tol = 1e-7 * max(1.0, abs(opt)) if math.isfinite(opt) else 0.0
        assert kb >= opt - tol and fb >= opt - tol and ub >= opt - tol, (i, opt, kb, fb)
        assert ub <= fb and kb <= fb + 1e-9 * max(1.0, abs(fb)), (i, kb, fb)
        if math.isfinite(opt) and fb - opt > 1e-6 * max(1.0, abs(opt)):
            closed.setdefault(prob.loss.kind, []).append((fb - ub) / (fb - opt))
    means = {k: float(np.mean(v)) for k, v in closed.items()}
    print(f"\nshare of the fractional bound's gap to the optimum closed: {means}")
    assert set(means) == {"soft", "hard", "table"}  # loss none: both bounds are exact
    assert all(m > 0.3 for m in means.values()), means


def test_bound_is_exact_without_deadline_and_tighter_with_one():
    prob = _grid_problem(60, 7, loss_l1())
    assert knapsack_bound(prob) == pytest.approx(float(prob.values.sum()))
    hard = _grid_problem(60, 7, loss_l3(1200.0))
    assert knapsack_bound(hard) < fractional_bound(hard)


def test_anytime_without_deadline_certifies_and_stops_early():
    prob = _grid_problem(60, 7, loss_l1())
    res = anytime(prob, np.random.default_rng(0), max_iters=200)
    assert res.meta["stop"] == "certified" and res.exact
    assert res.meta["iterations"] == 0  # the first local search already takes every group
    assert res.meta["work"] < DEFAULT_MAX_WORK // 4
    assert res.utility == pytest.approx(float(prob.values.sum()))
    assert sorted(res.sequence) == list(range(60))


def test_anytime_work_budget_stops_it_and_more_work_is_never_worse():
    prob = _grid_problem(40, 3, loss_l3(700.0))
    small = anytime(prob, np.random.default_rng(5), 10**6, budget=SearchBudget(max_work=300_000))
    assert small.meta["stop"] == "work budget"
    assert 300_000 <= small.meta["work"] < 300_000 + CALL_WORK + 40_000  # at most one call over
    assert small.meta["evaluations"] < small.meta["work"]
    big = anytime(prob, np.random.default_rng(5), 10**6, budget=SearchBudget(max_work=2_000_000))
    assert big.meta["stop"] == "work budget" and big.meta["iterations"] > small.meta["iterations"]
    assert big.utility >= small.utility  # the same trajectory, run longer
    assert big.upper_bound >= big.utility


def test_anytime_iterations_still_cap_it():
    prob = _grid_problem(30, 4, loss_l2(500.0, 0.01))
    res = anytime(prob, np.random.default_rng(0), max_iters=3)
    assert res.meta["stop"] == "iterations" and res.meta["iterations"] == 3


def test_anytime_injected_clock_stops_it_at_the_time_budget():
    prob = _grid_problem(60, 8, loss_l3(1200.0))
    clock = _FakeClock(0.01)  # every read advances 10 ms: 1 s is about 100 moves
    res = anytime(prob, np.random.default_rng(0), 10**6,
                  budget=SearchBudget(max_work=10**12, time_s=1.0, clock=clock))
    assert res.meta["stop"] == "time budget"
    assert 1.0 <= clock.now_s <= 1.0 + 0.05
    assert res.upper_bound >= res.utility > -math.inf
    with pytest.raises(ValueError):
        SearchBudget(time_s=1.0)  # no clock: the core reads none of its own


def test_anytime_is_deterministic_given_seed_and_work_budget():
    prob = _grid_problem(45, 9, loss_l2(800.0, 0.01))
    budget = SearchBudget(max_work=600_000)
    a = solve_order(prob, "anytime", np.random.default_rng(3), 10**6, budget=budget)
    b = solve_order(prob, "anytime", np.random.default_rng(3), 10**6, budget=budget)
    assert a.sequence == b.sequence and a.utility == b.utility and a.meta == b.meta
    c = solve_order(prob, "anytime", np.random.default_rng(4), 10**6, budget=budget)
    assert c.meta["stop"] == "work budget"


def test_anytime_empty_problem_is_certified():
    prob = _grid_problem(0, 1, loss_l3(100.0))
    res = anytime(prob, np.random.default_rng(0))
    assert res.sequence == [] and res.exact and res.meta["stop"] == "certified"


def _mirror_problem(nudge_ulps: int) -> OrderProblem:
    """Home and three groups on the corners of a square, start = goal and symmetric travel:
    the tour 0-1-2 and its mirror image 2-1-0 take the same time. ``nudge_ulps`` moves the
    edge 0 -> 1 (not 1 -> 0) by that many units in the last place, as a CPU with other SIMD
    kernels (numpy's AVX-512 paths) does."""
    pts = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    home = np.array([[0.0, 0.0]])
    between = dist_s(pts, pts)
    between[0, 1] += nudge_ulps * math.ulp(between[0, 1])
    start = dist_s(home, pts)[0]
    return OrderProblem(np.array([110.0, 50.0, 950.0]), np.array([8.0, 3.0, 27.0]), start,
                        start.copy(), between, 0.0, 0.0, loss_l1())


@pytest.mark.parametrize("nudge_ulps", [-2, 0, 2])
def test_tied_mirror_routes_are_broken_by_the_sequence_not_the_last_bits(nudge_ulps):
    """Equal U and time up to rounding: the lexicographically smallest sequence (order's
    tie-break) on every CPU, from the DP and the exhaustive search alike."""
    prob = _mirror_problem(nudge_ulps)
    dp, ref = exact_dp(prob), brute_force(prob)
    assert prob.route_time(dp.sequence[::-1]) == pytest.approx(dp.time_s, rel=1e-12)
    assert dp.sequence == ref.sequence == min(dp.sequence, dp.sequence[::-1])


@pytest.mark.parametrize("nudge_ulps", [-2, 0, 2])
def test_tied_mirror_routes_collect_their_value_early_on_every_cpu(nudge_ulps):
    """Without a deadline a route and its mirror image have the same U and time: the plan
    takes the one that reaches the big value first (early_value_order), whichever of the
    two the last bits favour."""
    prob = _mirror_problem(nudge_ulps)
    dp = exact_dp(prob)
    out = early_value_order(prob, dp)
    assert set(out.sequence) == set(dp.sequence) and len(out.sequence) == 3
    assert out.time_s == pytest.approx(dp.time_s, rel=1e-12) and out.utility == dp.utility
    assert out.sequence == [2, 1, 0]  # the 950 first, not last as in the mirror image
