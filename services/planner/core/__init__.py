"""Pure core of the planner service: the paper's two-level observation planner.

No I/O, no clock, no global RNG: the node passes the state, parameters, loss, a travel-time
function (mapper) and a recognition model (perception) and gets a ``Plan`` back.
"""

from .groups import cluster_candidates, common_point
from .lookup import VerificationTables, precompute_free_space
from .losses import Loss, loss_l1, loss_l2, loss_l3, loss_table, make_loss
from .order import OrderProblem
from .plan import GroupSummary, NextAction, Plan, PlanStep
from .planner import euclidean_travel_time_fn, plan_observations
from .recognition import AnalyticRecognitionModel, combine_belief, uniform_belief
from .search import SearchBudget, anytime, brute_force, exact_dp, solve_order, upper_bound
from .types import Candidate, ClassPrior, PlannerParams, PlannerState, Region
from .verification import ChainSolver, make_eq1_problem, solve_bnb, solve_dp

__all__ = [
    "AnalyticRecognitionModel", "Candidate", "ChainSolver", "ClassPrior", "GroupSummary",
    "Loss", "NextAction", "OrderProblem", "Plan", "PlanStep", "PlannerParams", "PlannerState",
    "Region", "SearchBudget", "VerificationTables", "anytime", "brute_force", "cluster_candidates",
    "combine_belief", "common_point", "euclidean_travel_time_fn", "exact_dp", "loss_l1",
    "loss_l2", "loss_l3", "loss_table", "make_eq1_problem", "make_loss", "plan_observations",
    "precompute_free_space", "solve_bnb", "solve_dp", "solve_order", "uniform_belief",
    "upper_bound",
]
