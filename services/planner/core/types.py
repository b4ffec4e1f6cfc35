"""Plain inputs of the planner core: the known state and the parameters."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .viewpoints import DEFAULT_RING_FRACTIONS


@dataclass(frozen=True)
class ClassPrior:
    """Prior knowledge per object class (Table I): value and expected number per room."""

    value: float
    expected_number: float
    max_range_m: float = 3.0


@dataclass(frozen=True)
class Candidate:
    """An object candidate found so far; belief is the 8-bin orientation belief (or None).

    value_factor: the share of its class's value V the candidate is still expected to be
    worth, min(1, P(real | SIFT scores) / P(real)) from perception: 1 until a score says
    otherwise (the paper values every candidate at V, as if surely its object); a candidate
    whose scores so far are likelier from something else of that colour is worth less, so
    a distractor that failed a good look is not walked back to at full value."""

    id: str
    object_class: str
    position_m: tuple[float, float]
    belief: tuple[float, ...] | None = None
    value_factor: float = 1.0


@dataclass(frozen=True)
class Region:
    """An unknown region: its area and entry points on the known/unknown boundary."""

    id: str
    area_m2: float
    entry_points_m: tuple[tuple[float, float], ...]
    polygon_m: tuple[tuple[float, float], ...] = ()
    map_value: bool = True  # False: mapped, unlooked by the camera (eq. (9)'s object term only)
    entry_in_view: tuple[bool, ...] = ()  # per entry point: the region's centre in view


@dataclass(frozen=True)
class PlannerParams:
    """Parameters of Sec. IV the paper leaves as constants (set per scenario).

    t_mov_between_objects_s: eq. (3)'s t̄_mov; None = estimate it from the region's shape
    (mean distance between two points of the region / v_robot).
    leg_turn_s: added to every travel leg between two distinct points: the in-place turn
    towards it whose starting heading is unknown when planning (services.planner.core.motion);
    0 = the paper's distance / v_robot.
    consistent_entries: each group is entered and left at one entry point, where its t_obs
    starts and ends, and travel is measured there (no free crossing of a group); False = the
    paper's minimum over entry-point pairs (Sec. IV-C-2), kept for the paper's Table II.
    discount_found_objects: eq. (9)'s object term and eq. (3) expect in the unknown regions
    only the objects not found yet (``PlannerState.found_by_class``); False = the paper's
    n̄_j per room whatever has been found (kept for the paper's own room, Table III).
    early_value_order: under a deadline, the chosen groups in the order that collects value
    earliest among those that still end before t_limit; otherwise among the orders that tie
    the minimum time (``search.early_value_order``); False = the minimum-time order, ties
    on the sequence.
    replan_s: time every group costs beyond its observation: the planning cycle that follows
    it (the executive plans again after every group; in lockstep that cycle is charged to
    the clock, live it is the planner's own run time).
    split_chosen_groups: while the best plan leaves a candidate out, every group of several
    candidates is also split into its members, the chosen ones too (``plan_observations``);
    False = only the groups the best plan leaves out (whole groups as the paper plans them,
    where they fit).
    one_look: candidates the best plan leaves out are offered as one verification image from
    one viewpoint, worth V * P_recog there (``planner._one_look_group``); False = the paper's
    whole groups only.
    """

    v_robot_m_s: float = 0.25
    t_verify_s: float = 3.0
    t_map_s: float = 10.0
    k_area: float = 0.0
    ring_fractions: tuple[float, ...] = DEFAULT_RING_FRACTIONS
    t_mov_between_objects_s: float | None = None
    eps_s: float = 1e-6
    max_nodes: int = 20_000
    max_parallel_members: int = 3
    max_sequential_orders_members: int = 6
    leg_turn_s: float = 0.0
    consistent_entries: bool = True
    discount_found_objects: bool = True
    early_value_order: bool = True
    split_chosen_groups: bool = True
    one_look: bool = True
    replan_s: float = 0.0


@dataclass(frozen=True)
class PlannerState:
    """What the planner knows now: robot pose, home, elapsed time, candidates, regions.

    total_unknown_area_m2: A_U; None = the sum of the regions' areas.
    found_by_class: objects of each class already found (candidates, verified or given up;
    not rejected). Eq. (9) and (3) then expect only the rest, max(n̄_j - found_j, 0), in
    the unknown regions; empty = the paper's n̄_j (nothing found yet).
    unlooked_area_m2: mapped area the camera has not looked at (services.planner.core.
    unlooked); the expected objects are spread over A_U plus this.
    """

    robot_xy_m: tuple[float, float]
    goal_xy_m: tuple[float, float]
    elapsed_s: float = 0.0
    candidates: tuple[Candidate, ...] = ()
    regions: tuple[Region, ...] = ()
    total_unknown_area_m2: float | None = None
    classes: dict[str, ClassPrior] = field(default_factory=dict)
    found_by_class: dict[str, int] = field(default_factory=dict)
    unlooked_area_m2: float = 0.0

    def classes_still_unknown(self) -> dict[str, ClassPrior]:
        """The priors with each expected number reduced by the objects already found."""
        if not self.found_by_class:
            return self.classes
        return {name: replace(p, expected_number=max(
                    p.expected_number - float(self.found_by_class.get(name, 0)), 0.0))
                for name, p in self.classes.items()}


def finite_xy(xy) -> bool:
    """True if xy is a finite 2-vector."""
    try:
        a = np.asarray(xy, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return False
    return a.shape[0] == 2 and bool(np.all(np.isfinite(a)))
