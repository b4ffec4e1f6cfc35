"""Eq. (1): the literal recurrence, the subset DP and the branch and bound agree."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.core import (
    AnalyticRecognitionModel,
    ChainSolver,
    combine_belief,
    make_eq1_problem,
    solve_bnb,
    solve_dp,
    uniform_belief,
)
from services.planner.core.lookup import free_space_pattern
from services.planner.core.verification import _Bounds, policy_cost, solve_recursive

from .helpers import random_chain


def test_eq1_by_hand_two_viewpoints():
    # Start at 0, X1 at 1 m (P=0.5), X2 at 2 m (P=1), goal at 0; v = 1 m/s, t_verify = 1 s.
    c_vv = np.array([[0.0, 1.0], [1.0, 0.0]])
    prob = make_eq1_problem(np.array([0.5, 1.0]), c_vv, np.array([1.0, 2.0]),
                            np.array([1.0, 2.0]), 0.0, 1.0)
    # X1 first: 1 + 1 + 0.5*1 + 0.5*(1 + 1 + 1*2 + 0) = 4.5 ; X2 first: 2 + 1 + 2 = 5.
    assert solve_recursive(prob) == pytest.approx(4.5)
    sol = solve_bnb(prob)
    assert sol.expected_time_s == pytest.approx(4.5, abs=1e-9)
    assert sol.sequence == [0, 1]
    assert policy_cost(prob, [1]) == pytest.approx(5.0)


def test_empty_set_goes_to_goal():
    prob = make_eq1_problem(np.zeros(0), np.zeros((0, 0)), np.zeros(0), np.zeros(0), 7.0, 3.0)
    assert solve_bnb(prob).expected_time_s == 7.0
    assert solve_dp(prob).expected_time_s == 7.0


@pytest.mark.parametrize("n", [1, 3, 5, 7])
def test_recursion_dp_bnb_agree_small(n):
    rng = np.random.default_rng(n)
    for _ in range(15):
        prob = random_chain(n, rng)
        ref = solve_recursive(prob)
        dp = solve_dp(prob)
        bb = solve_bnb(prob, eps_s=1e-9)
        assert dp.expected_time_s == pytest.approx(ref, abs=1e-9)
        assert bb.expected_time_s == pytest.approx(ref, abs=1e-8)
        assert policy_cost(prob, dp.sequence) == pytest.approx(ref, abs=1e-9)
        assert bb.exact


@pytest.mark.parametrize("n,p_lo", [(12, 0.0), (14, 0.3), (14, 0.0)])
def test_bnb_matches_subset_dp_medium(n, p_lo):
    rng = np.random.default_rng(100 + n)
    for _ in range(3):
        prob = random_chain(n, rng, p_lo)
        dp = solve_dp(prob).expected_time_s
        bb = solve_bnb(prob, eps_s=1e-6)
        assert bb.exact
        assert dp - 1e-9 <= bb.expected_time_s <= dp + 1e-6


def _pattern_problem(belief, start=16, goal=16, mask=None):
    off, c_vv = free_space_pattern(3.0, 0.25)
    p = combine_belief(AnalyticRecognitionModel()(off, np.zeros(2)), belief)
    keep = np.arange(24) if mask is None else np.flatnonzero(mask)
    return make_eq1_problem(p[keep], c_vv[np.ix_(keep, keep)], c_vv[start, keep],
                            c_vv[keep, goal], float(c_vv[start, goal]), 3.0)


def test_24_viewpoints_exact_within_eps_against_16_subset_dp():
    # With 16 of the 24 viewpoints the subset DP is the direct evaluation; B&B must match it.
    rng = np.random.default_rng(5)
    for belief in (uniform_belief(), np.eye(8)[1], rng.dirichlet(np.ones(8))):
        mask = np.zeros(24, bool)
        mask[rng.choice(24, 16, replace=False)] = True
        mask[16] = True
        prob = _pattern_problem(belief, mask=mask)
        dp = solve_dp(prob).expected_time_s
        bb = solve_bnb(prob)
        assert bb.exact and abs(bb.expected_time_s - dp) <= 1e-6


def test_24_viewpoints_certified_and_bounded():
    for belief in (uniform_belief(), np.eye(8)[0], np.eye(8)[3]):
        prob = _pattern_problem(belief)
        sol = solve_bnb(prob)
        assert sol.exact and sol.gap_s <= 1e-5
        # Eq. (1) tries every viewpoint until one succeeds: any full order is an upper bound.
        first = [16, 8, 0]
        for seq in (first + [x for x in range(24) if x not in first], list(range(24)),
                    list(range(23, -1, -1))):
            assert sol.expected_time_s <= policy_cost(prob, seq) + 1e-9


def test_node_budget_gives_feasible_policy_and_gap():
    rng = np.random.default_rng(9)
    prob = random_chain(14, rng, 0.0, 0.3)
    exact = solve_dp(prob).expected_time_s
    sol = solve_bnb(prob, max_nodes=5)
    assert not sol.exact
    assert sol.expected_time_s >= exact - 1e-9  # a real policy's value
    assert sol.expected_time_s - sol.gap_s <= exact + 1e-9  # the certificate holds
    assert policy_cost(prob, sol.sequence) == pytest.approx(sol.expected_time_s)


def test_solver_reuse_across_starts_matches_fresh():
    rng = np.random.default_rng(3)
    prob = random_chain(10, rng)
    shared = ChainSolver(prob.p, prob.c_vv, prob.exit_s, prob.give_up_s, prob.t_verify_s)
    for _ in range(5):
        c_start = rng.uniform(0, 20, prob.n)
        fresh = solve_recursive(make_eq1_problem(prob.p, prob.c_vv, c_start, prob.exit_s,
                                                 3.0, 3.0))
        assert shared.solve(c_start, 3.0).expected_time_s == pytest.approx(fresh, abs=1e-6)


def test_certain_viewpoint_stops_sequence():
    prob = make_eq1_problem(np.array([1.0, 0.5]), np.array([[0.0, 1.0], [1.0, 0.0]]),
                            np.array([1.0, 1.0]), np.array([1.0, 1.0]), 0.0, 1.0)
    sol = solve_bnb(prob)
    assert sol.sequence == [0] and sol.expected_time_s == pytest.approx(3.0)


def test_nan_probabilities_and_inf_costs_do_not_crash():
    p = combine_belief(np.full((3, 8), np.nan), np.full(8, np.nan))
    assert np.all(p == 0.0)
    prob = make_eq1_problem(np.array([0.5, 0.5]), np.array([[0, np.inf], [np.inf, 0]]),
                            np.array([1.0, np.inf]), np.array([1.0, 1.0]), 2.0, 1.0)
    sol = solve_bnb(prob)
    assert sol.sequence[0] == 0


def test_child_bounds_in_one_pass_equal_each_childs_bound():
    """``_Bounds.child_lbs`` is the bound of every child set, to the bit, with p = 0 and
    p = 1 viewpoints, equal give-up costs and sets of one and two viewpoints."""
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 7, 24):
        p = rng.uniform(0.0, 1.0, n)
        p[rng.uniform(size=n) < 0.15] = 0.0
        p[rng.uniform(size=n) < 0.1] = 1.0
        c = rng.uniform(1.0, 20.0, (n, n))
        give_up = rng.choice([3.0, 7.5, rng.uniform(0, 9)], n)
        bounds = _Bounds(p, c, rng.uniform(0, 9, n), give_up, 8.0)
        for rem in {(1 << n) - 1, *(int(rng.integers(1, 1 << n)) for _ in range(40))}:
            got = bounds.child_lbs(rem)
            want = {1 << x: bounds.lb(rem & ~(1 << x)) for x in range(n) if rem >> x & 1}
            assert got == want


def test_solution_time_is_policy_cost_of_its_sequence():
    """The solver prices its policy on Python floats: the same number as ``policy_cost``."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        prob = random_chain(int(rng.integers(1, 12)), rng)
        sol = solve_bnb(prob)
        assert sol.expected_time_s == policy_cost(prob, sol.sequence)
