"""Verification planning for a group of candidates (Sec. IV-B): single, sequential, parallel.

All travel times come from one matrix ``tt`` over the planner's point set (robot, goal,
viewpoints, entry points), so a group's plan is a function of indices into it.

- single candidate: eq. (1) over its usable viewpoints (``eq1_from``).
- sequential strategy: verify the members one after the other, every order tried (up to
  ``max_sequential_orders_members`` members, else nearest-neighbour order). The subgoal X_g of
  member k is the usable entry point of member k+1 nearest (Euclidean) to member k; that point
  is member k+1's start.
- parallel strategy (groups of up to ``max_parallel_members``): viewpoints from where every
  member is within its maximum range (the 24-point pattern around the members' centroid,
  filtered). One image tries every unverified member, independently with P_c(X). This is the
  recurrence of eq. (1) with "success" = at least one member verified, p_any = 1 - prod(1-P_c),
  and a success at X followed by its continuation: nothing left -> go to the subgoal; one
  member left -> eq. (1) for it from X over its own viewpoints; more left -> the sequential
  strategy from X. Every viewpoint failing for every member -> give up to the subgoal.
The better (smaller expected time) of the two is kept.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from .lookup import VerificationTables
from .types import PlannerParams

BIG_S = 1e9  # stands in for an infinite travel time inside the solver


@dataclass
class CandidateView:
    """A candidate's viewpoints as indices into the point set, with P_recog and usability."""

    index: int
    id: str
    object_class: str
    xy: np.ndarray
    vp_idx: np.ndarray
    p: np.ndarray
    usable: np.ndarray
    outer_idx: np.ndarray  # global indices of the usable outer-ring viewpoints (entries)
    value_factor: float = 1.0  # Candidate.value_factor: share of V it is still worth
    # the robot / the goal is within the candidate's outer ring (already in its verification
    # area: the paper's t_mov = 0, Sec. IV-C-2); set once per state by the planner
    robot_in_range: bool = False
    goal_in_range: bool = False


@dataclass
class ParallelView:
    """The parallel strategy's viewpoints for a group: indices and P per member."""

    vp_idx: np.ndarray
    p_by_member: np.ndarray  # (m, k)


@dataclass
class VerifyContext:
    """Shared inputs: points, their travel times, the look-up tables, the parameters."""

    points: np.ndarray
    tt: np.ndarray
    tables: VerificationTables
    params: PlannerParams
    # (candidate, subgoal point, usable mask) -> its eq. (1) table's key and solver: a candidate is
    # solved from many starts towards one subgoal (sequential, parallel, next action)
    solvers: dict = field(default_factory=dict)
    _tt_clean: np.ndarray | None = field(default=None, repr=False)

    @property
    def tt_clean(self) -> np.ndarray:
        """``tt`` with unreachable (inf) as BIG_S, made once: the solvers' inputs are rows and
        blocks of it, each cleaned anew before (three numpy calls per look-up)."""
        if self._tt_clean is None:
            self._tt_clean = _clean(self.tt)
        return self._tt_clean


@dataclass
class GroupVerification:
    """Expected time of verifying a group from a start to a subgoal, and how."""

    expected_time_s: float
    strategy: str
    first_point: int | None
    order: list[str] = field(default_factory=list)
    exact: bool = True
    gap_s: float = 0.0
    alternatives: dict = field(default_factory=dict)


def _clean(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, BIG_S)


def _clean_s(t: float) -> float:
    """:func:`_clean` of one number, without an array."""
    t = float(t)
    return t if math.isfinite(t) else BIG_S


def _finite(t: float) -> float:
    return float(t) if t < BIG_S / 10 else float("inf")


def eq1_from(ctx: VerifyContext, cv: CandidateView, start: int, goal: int) -> GroupVerification:
    """Eq. (1) for one candidate from point ``start`` to subgoal point ``goal``."""
    u = np.flatnonzero(cv.usable)
    if u.size == 0:
        return GroupVerification(float("inf"), "single", None, [cv.id], True, 0.0)
    vp = cv.vp_idx[u]
    tt = ctx.tt_clean
    tkey = (cv.index, cv.id, goal, u.tobytes())
    table = ctx.solvers.get(tkey)
    if table is None:
        to_goal = tt[vp, goal]
        table = ctx.tables.solver(cv.p[u], tt[np.ix_(vp, vp)], to_goal, to_goal,
                                  ctx.params.t_verify_s)
        ctx.solvers[tkey] = table
    sol = ctx.tables.solution(*table, tt[start, vp], float(tt[start, goal]))
    t = _finite(sol.expected_time_s)
    first = int(vp[sol.first]) if sol.first is not None and np.isfinite(t) else None
    return GroupVerification(t, "single", first, [cv.id], sol.exact, sol.gap_s)


def _handoff(ctx: VerifyContext, current: CandidateView, nxt: CandidateView) -> int | None:
    if nxt.outer_idx.size == 0:
        return None
    d = np.linalg.norm(ctx.points[nxt.outer_idx] - current.xy[None], axis=1)
    return int(nxt.outer_idx[int(np.argmin(d))])


def sequential(ctx: VerifyContext, members: list[CandidateView], start: int, goal: int
               ) -> GroupVerification:
    """Verify the members one after the other, in the best order."""
    m = len(members)
    if m == 1:
        return eq1_from(ctx, members[0], start, goal)
    if m <= ctx.params.max_sequential_orders_members:
        orders = list(itertools.permutations(range(m)))
    else:  # nearest-neighbour order from the start
        left, order, here = set(range(m)), [], ctx.points[start]
        while left:
            k = min(left, key=lambda i: (float(np.linalg.norm(members[i].xy - here)), i))
            order.append(k)
            left.discard(k)
            here = members[k].xy
        orders = [tuple(order)]
    best = GroupVerification(float("inf"), "sequential", None)
    for order in orders:
        total, first, s, exact, gap = 0.0, None, start, True, 0.0
        for k, i in enumerate(order):
            g = goal if k == m - 1 else _handoff(ctx, members[i], members[order[k + 1]])
            if g is None:
                total = float("inf")
                break
            r = eq1_from(ctx, members[i], s, g)
            total += r.expected_time_s
            exact, gap = exact and r.exact, gap + r.gap_s
            if first is None:
                first = r.first_point
            s = g
        if total < best.expected_time_s:
            best = GroupVerification(total, "sequential", first,
                                     [members[i].id for i in order], exact, gap)
    return best


def parallel(ctx: VerifyContext, members: list[CandidateView], pv: ParallelView | None,
             start: int, goal: int) -> GroupVerification:
    """The parallel strategy (see the module docstring)."""
    m = len(members)
    none = GroupVerification(float("inf"), "parallel", None, [c.id for c in members])
    if pv is None or pv.vp_idx.size == 0 or m < 2 or m > ctx.params.max_parallel_members:
        return none
    vp = pv.vp_idx
    pc = np.clip(pv.p_by_member, 0.0, 1.0)
    p_any = 1.0 - np.prod(1.0 - pc, axis=0)
    if not np.any(p_any > 0.0):  # no view recognises any member: the chain would only be
        return none  # the cheap way of giving up at once, not a way of verifying the group
    exit_s = np.zeros(vp.size)
    exact, gap = True, 0.0
    pc_cols = pc.T.tolist()  # Python floats per viewpoint: the product below is sequential,
    outcomes = [o for o in itertools.product((0, 1), repeat=m) if any(o)]  # as np.prod's
    for k, x in enumerate(vp.tolist()):
        if p_any[k] <= 0.0:
            continue
        acc = 0.0
        col = pc_cols[k]
        for outcome in outcomes:
            prob = 1.0
            for p_i, o in zip(col, outcome, strict=True):
                prob *= p_i if o else 1.0 - p_i
            if prob <= 0.0:
                continue
            left = [members[i] for i, o in enumerate(outcome) if not o]
            if not left:
                cont = _clean_s(ctx.tt[x, goal])
            else:
                r = sequential(ctx, left, x, goal)
                cont = r.expected_time_s if np.isfinite(r.expected_time_s) else BIG_S
                exact, gap = exact and r.exact, gap + prob * r.gap_s
            acc += prob * cont
        exit_s[k] = acc / p_any[k]
    tt = ctx.tt_clean
    give_up = tt[vp, goal]
    sol = ctx.tables.t_star(p_any, tt[np.ix_(vp, vp)], tt[start, vp],
                            exit_s, give_up, float(tt[start, goal]),
                            ctx.params.t_verify_s)
    t = _finite(sol.expected_time_s)
    first = int(vp[sol.first]) if sol.first is not None and np.isfinite(t) else None
    return GroupVerification(t, "parallel", first, [c.id for c in members],
                             exact and sol.exact, gap + sol.gap_s)


def verify_group(ctx: VerifyContext, members: list[CandidateView], pv: ParallelView | None,
                 start: int, goal: int) -> GroupVerification:
    """Best strategy for a group from ``start`` to ``goal`` (sequential vs parallel)."""
    if len(members) == 1:
        return eq1_from(ctx, members[0], start, goal)
    seq = sequential(ctx, members, start, goal)
    par = parallel(ctx, members, pv, start, goal)
    best = par if par.expected_time_s < seq.expected_time_s else seq
    best.alternatives = {"sequential_s": seq.expected_time_s, "parallel_s": par.expected_time_s}
    return best
