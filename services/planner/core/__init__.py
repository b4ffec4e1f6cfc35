"""Pure core of the planner service: the paper's two-level observation planner.

No I/O, no clock, no global RNG: the node passes the state, parameters, loss, a travel-time
function (mapper) and a recognition model (perception) and gets a ``Plan`` back.

The names below are imported on first use (PEP 562): every process loads ``types`` (the
mission file's parameters), and only the planner needs the planner itself.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from services.lazy import lazy_exports

if TYPE_CHECKING:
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

# submodule -> the names it exports here
_MODULES: dict[str, tuple[str, ...]] = {
    "groups": ("cluster_candidates", "common_point"),
    "lookup": ("VerificationTables", "precompute_free_space"),
    "losses": ("Loss", "loss_l1", "loss_l2", "loss_l3", "loss_table", "make_loss"),
    "order": ("OrderProblem",),
    "plan": ("GroupSummary", "NextAction", "Plan", "PlanStep"),
    "planner": ("euclidean_travel_time_fn", "plan_observations"),
    "recognition": ("AnalyticRecognitionModel", "combine_belief", "uniform_belief"),
    "search": ("SearchBudget", "anytime", "brute_force", "exact_dp", "solve_order",
               "upper_bound"),
    "types": ("Candidate", "ClassPrior", "PlannerParams", "PlannerState", "Region"),
    "verification": ("ChainSolver", "make_eq1_problem", "solve_bnb", "solve_dp"),
}
_EXPORTS: dict[str, str] = {name: module for module, names in _MODULES.items()
                            for name in names}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = [
    "AnalyticRecognitionModel", "Candidate", "ChainSolver", "ClassPrior", "GroupSummary",
    "Loss", "NextAction", "OrderProblem", "Plan", "PlanStep", "PlannerParams", "PlannerState",
    "Region", "SearchBudget", "VerificationTables", "anytime", "brute_force", "cluster_candidates",
    "combine_belief", "common_point", "euclidean_travel_time_fn", "exact_dp", "loss_l1",
    "loss_l2", "loss_l3", "loss_table", "make_eq1_problem", "make_loss", "plan_observations",
    "precompute_free_space", "solve_bnb", "solve_dp", "solve_order", "uniform_belief",
    "upper_bound",
]
