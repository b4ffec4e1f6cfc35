"""Shared builders for the planner tests: random eq. (1) instances and order problems."""

from __future__ import annotations

import numpy as np

from services.planner.core import (
    AnalyticRecognitionModel,
    Candidate,
    ClassPrior,
    OrderProblem,
    PlannerParams,
    PlannerState,
    euclidean_travel_time_fn,
    make_eq1_problem,
)
from services.planner.core.travel import room_travel_time_fn

CLASSES = {"A": ClassPrior(100.0, 1.0, 1.3), "B": ClassPrior(50.0, 2.0, 1.3),
           "C": ClassPrior(10.0, 1.0, 1.3)}
ROOM = [[0.0, 0.0], [7.0, 0.0], [7.0, 5.5], [0.0, 5.5]]

# a small analytic world (straight-line travel, 1.2 m recognition range) for planner tests
SMALL_V_M_S = 0.4
SMALL_CLASSES = {"A": ClassPrior(100.0, 1.0, 1.2), "B": ClassPrior(50.0, 2.0, 1.2)}
SMALL_MODEL = AnalyticRecognitionModel(max_range_m=1.2).p_by_bin
SMALL_TT = euclidean_travel_time_fn(SMALL_V_M_S)
SMALL_PARAMS = PlannerParams(v_robot_m_s=SMALL_V_M_S, t_verify_s=2.0, t_map_s=2.0,
                             leg_turn_s=1.0)


def dist_s(a: np.ndarray, b: np.ndarray, v: float = 0.25) -> np.ndarray:
    return np.linalg.norm(a[:, None] - b[None], axis=-1) / v


def random_chain(n: int, rng: np.random.Generator, p_lo: float = 0.0, p_hi: float = 1.0):
    """A random eq. (1) instance: n viewpoints in a 5 m square, random P."""
    pts = rng.uniform(0, 5, (n, 2))
    s, g = rng.uniform(0, 5, 2), rng.uniform(0, 5, 2)
    return make_eq1_problem(rng.uniform(p_lo, p_hi, n), dist_s(pts, pts), dist_s(s[None], pts)[0],
                            dist_s(pts, g[None])[:, 0], float(np.linalg.norm(s - g) / 0.25), 3.0)


def random_order_problem(n: int, rng: np.random.Generator, loss) -> OrderProblem:
    """Random groups in a 10 m square: values, t_obs, Euclidean travel at 0.25 m/s."""
    pts = rng.uniform(0, 10, (n, 2))
    s = rng.uniform(0, 10, 2)
    return OrderProblem(rng.uniform(0, 100, n), rng.uniform(5, 30, n), dist_s(s[None], pts)[0],
                        dist_s(pts, s[None])[:, 0], dist_s(pts, pts), 0.0,
                        float(rng.uniform(0, 20)), loss)


def fig7a_setup():
    """The known state of paper_fig7a (see sim/scenarios/paper_fig7a.toml [known])."""
    params = PlannerParams(v_robot_m_s=0.25, t_verify_s=8.0, t_map_s=10.0, k_area=185.0,
                           consistent_entries=False)  # the paper's decomposition
    boxes = ((0.8, 4.0, 0.6, 0.6), (6.3, 4.5, 0.6, 0.6))
    tt = room_travel_time_fn(ROOM, 0.25, 0.3, boxes)
    state = PlannerState((3.5, 0.5), (3.5, 0.5), 0.0,
                         (Candidate("B", "B", (0.8, 4.0)), Candidate("A", "A", (6.3, 4.5))),
                         (), None, CLASSES)
    return state, params, tt, AnalyticRecognitionModel(max_range_m=1.3).p_by_bin


FIG7A = {"t_limit_s": 35.58, "k_limit": 0.702}
