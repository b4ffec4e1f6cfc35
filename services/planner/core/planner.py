"""The two-level observation planner (Sec. II-B, IV): groups, verification, order.

``plan_observations`` is the pure entry point the planner node calls every cycle. Inputs:
the known state, the parameters, a loss, ``travel_time_fn(points_a (N, 2), points_b (M, 2))
-> (N, M)`` seconds (inf = unreachable; the mapper's path planner, or Euclidean / v) and
``p_recog_by_bin(viewpoints (K, 2), object_xy (2,), object_class) -> (K, 8)`` (perception's
appearance model). Keep one ``VerificationTables`` across cycles: it is the look-up table.

Definitions (where the paper is silent):
- a viewpoint is usable if it is finite, reachable from the robot and the goal is reachable
  from it (travel time finite; inside an obstacle the path planner gives inf);
- a group's entry points are its members' usable outer-circle viewpoints; a region's are its
  given entry points (or points every 0.5 m along its polygon) that are reachable;
- each group has one entry point, its usable entry nearest to the robot: t_obs of an object
  group is its verification plan (eq. (1), sequential / parallel) from that point back to
  it, and every travel time to or from the group (from the robot, between groups, to the
  goal) is measured at that point (``PlannerParams.consistent_entries``), so a plan never
  crosses a group for free and a robot already near a group still pays for reaching the
  point its plan starts at. ``consistent_entries=False`` is the paper's Sec. IV-C-2
  (t_mov = minimum over entry-point pairs, 0 inside a group's range), kept for Table II;
- every leg between two distinct points costs ``PlannerParams.leg_turn_s`` more (the turn in
  place towards it, heading unknown when planning);
- P_recog is 0 at a viewpoint without line of sight to its object (``line_of_sight_fn``);
- a group of several candidates that the best plan leaves out is planned again as one group
  per member, and the better plan kept: a group too long for the deadline does not hide a
  member that fits;
- a candidate the best plan still leaves out is offered as a one-look attempt: one image from
  one viewpoint, worth V * P_recog there (``PlannerParams.one_look``), so a deadline that
  leaves no time for a whole verification plan still leaves time for the best single look;
- every group pays ``PlannerParams.replan_s`` for the planning cycle that follows it;
- the next action is re-planned from the actual robot pose to the next group's entry point
  (or the goal).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .group_verification import (
    CandidateView,
    ParallelView,
    VerifyContext,
    verify_group,
)
from .groups import cluster_candidates
from .lookup import VerificationTables, free_space_pattern
from .losses import Loss
from .order import OrderProblem, is_better
from .plan import GroupSummary, NextAction, Plan, PlanStep
from .recognition import (
    PRecogByBin,
    belief_valid,
    combine_belief,
    normalise_belief,
    uniform_belief,
)
from .search import SearchBudget, SearchResult, early_value_order, solve_order
from .types import Candidate, PlannerParams, PlannerState, Region, finite_xy
from .values import (
    mean_distance_in_region_m,
    polygon_area_m2,
    t_hat_obj,
    value_object_group,
    value_unknown_region,
)
from .viewpoints import N_PER_RING, viewpoints_around

log = logging.getLogger(__name__)
TravelTimeFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
LineOfSightFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``(viewpoints (K, 2), object_xy (2,)) -> bool (K,)``: the camera can see the object."""
ROBOT, GOAL = 0, 1


def euclidean_travel_time_fn(v_robot_m_s: float) -> TravelTimeFn:
    """dist / v_robot (the paper's eq. (1) with straight-line distances)."""

    def fn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        dx = a[:, None, 0] - b[None, :, 0]
        dy = a[:, None, 1] - b[None, :, 1]
        # np.linalg.norm's sum of squares to the bit, without its (n, m, 2) temporaries
        d = np.sqrt(dx * dx + dy * dy) / v_robot_m_s
        return np.where(np.isfinite(d), d, np.inf)

    return fn


def _safe_tt(fn: TravelTimeFn, a: np.ndarray, b: np.ndarray, errors: list[str]) -> np.ndarray:
    """Call the travel-time function; bad output (shape, NaN, negative) becomes inf."""
    try:
        out = np.asarray(fn(a, b), dtype=float)
    except Exception as exc:  # an injected function failing must not crash planning
        errors.append(f"travel_time_fn failed: {exc!r}")
        log.warning("travel_time_fn failed: %r", exc)
        return np.full((a.shape[0], b.shape[0]), np.inf)
    if out.shape != (a.shape[0], b.shape[0]):
        errors.append(f"travel_time_fn returned shape {out.shape}, expected "
                      f"{(a.shape[0], b.shape[0])}")
        return np.full((a.shape[0], b.shape[0]), np.inf)
    bad = ~np.isfinite(out) | (out < 0)
    return np.where(bad, np.inf, out)


def _safe_p(fn: PRecogByBin, vp: np.ndarray, xy: np.ndarray, cls: str, belief,
            errors: list[str]) -> np.ndarray:
    try:
        by_bin = np.asarray(fn(vp, xy, cls), dtype=float)
    except Exception as exc:
        errors.append(f"p_recog_by_bin failed for class {cls!r}: {exc!r}")
        return np.zeros(vp.shape[0])
    if by_bin.shape != (vp.shape[0], 8):
        errors.append(f"p_recog_by_bin returned shape {by_bin.shape}, expected "
                      f"{(vp.shape[0], 8)}")
        return np.zeros(vp.shape[0])
    return combine_belief(by_bin, belief)


def _safe_visible(fn: LineOfSightFn | None, vp: np.ndarray, xy: np.ndarray,
                  errors: list[str]) -> np.ndarray:
    """1.0 where the object is in line of sight of a viewpoint, else 0.0 (P_recog = 0 there).

    Without a function (offline planning on a known state) everything is visible; a failing
    or malformed function is logged and treated the same way (no information)."""
    if fn is None:
        return np.ones(vp.shape[0])
    try:
        vis = np.asarray(fn(vp, xy), dtype=bool).reshape(-1)
    except Exception as exc:
        errors.append(f"line_of_sight_fn failed: {exc!r}")
        return np.ones(vp.shape[0])
    if vis.shape != (vp.shape[0],):
        errors.append(f"line_of_sight_fn returned shape {vis.shape}, expected {(vp.shape[0],)}")
        return np.ones(vp.shape[0])
    return vis.astype(float)


def _region_entries(region: Region) -> tuple[np.ndarray, np.ndarray]:
    """A region's finite entry points and whether each has the region's centre in view
    (``Region.entry_in_view``; all True when not given)."""
    pts = np.asarray(region.entry_points_m, dtype=float).reshape(-1, 2)
    if pts.shape[0] == 0 and len(region.polygon_m) >= 3:
        poly = np.asarray(region.polygon_m, dtype=float).reshape(-1, 2)
        out = []
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            k = max(int(np.ceil(np.linalg.norm(b - a) / 0.5)), 1)
            out += [a + (b - a) * (i / k) for i in range(k)]
        pts = np.array(out)
    if not pts.size:
        return pts.reshape(0, 2), np.zeros(0, dtype=bool)
    view = np.asarray(region.entry_in_view, dtype=bool).reshape(-1)
    if view.shape[0] != pts.shape[0]:
        view = np.ones(pts.shape[0], dtype=bool)
    keep = np.isfinite(pts[:, 0]) & np.isfinite(pts[:, 1])
    return pts[keep], view[keep]


class _Points:
    """The planner's point set, appended to in blocks."""

    def __init__(self) -> None:
        self.blocks: list[np.ndarray] = []
        self.n = 0

    def add(self, pts: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        idx = np.arange(self.n, self.n + pts.shape[0])
        self.blocks.append(pts)
        self.n += pts.shape[0]
        return idx

    def array(self) -> np.ndarray:
        return np.concatenate(self.blocks, axis=0) if self.blocks else np.zeros((0, 2))


def eq3_t_star_by_class(state: PlannerState, params: PlannerParams, p_recog_by_bin,
                        tables: VerificationTables, errors: list[str]) -> dict[str, float]:
    """t* of eq. (3) per class: uniform belief, free-space pattern, entry point to itself."""
    out = {}
    patterns: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # classes of one range share it
    for name, prior in state.classes.items():
        if prior.max_range_m not in patterns:
            off, c_vv = free_space_pattern(prior.max_range_m, params.v_robot_m_s,
                                           params.ring_fractions)
            patterns[prior.max_range_m] = off, c_vv + params.leg_turn_s * (c_vv > 0)
        off, c_vv = patterns[prior.max_range_m]
        p = _safe_p(p_recog_by_bin, off, np.zeros(2), name, uniform_belief(), errors)
        e = (len(params.ring_fractions) - 1) * N_PER_RING
        sol = tables.eq1(p, c_vv, c_vv[e], c_vv[:, e], 0.0, params.t_verify_s)
        out[name] = sol.expected_time_s
    return out


@dataclass
class Prepared:
    """Everything order planning needs, built once per state (the loss can be swapped).

    ``rep[g]`` is group g's one entry point: where its observation starts and ends, and the
    point every travel time to and from the group is measured at (``params.consistent_entries``;
    otherwise the paper's minimum over entry-point pairs)."""

    problem: OrderProblem
    groups: list[GroupSummary]
    entries: list[np.ndarray]
    members_of: list[list[CandidateView]]
    pviews: list[ParallelView | None]
    ctx: VerifyContext | None
    dropped: list[dict]
    errors: list[str]
    rep: list[int] = field(default_factory=list)


def plan_observations(
    state: PlannerState,
    params: PlannerParams,
    loss: Loss,
    travel_time_fn: TravelTimeFn,
    p_recog_by_bin: PRecogByBin,
    tables: VerificationTables | None = None,
    method: str = "auto",
    rng: np.random.Generator | None = None,
    max_iters: int = 200,
    line_of_sight_fn: LineOfSightFn | None = None,
    budget: SearchBudget | None = None,
) -> Plan:
    """Groups, their values and times, the best order under ``loss`` and the next action.

    A group of several candidates that the best plan leaves out may still be worth observing
    in part (e.g. one member fits the deadline, all of them do not): those groups are split
    into their members and planned again; while the best plan still leaves a candidate out,
    every group is split as well (``params.split_chosen_groups``: a chosen group may be what
    keeps a better-valued member of another from fitting). The better plan is kept each
    time. Candidates the best plan still leaves out are then offered as one-look attempts
    (``params.one_look``, :func:`_one_look_group`) and the better plan kept again. Every
    pass shares one :class:`_Base` (points, travel times, views, regions) and the groups
    of the clusters it does not change. ``budget``: the anytime order search's
    (``search.SearchBudget``; beyond ``search.MAX_DP_GROUPS`` groups), default its work
    budget."""
    base = _prepare_base(state, params, loss, travel_time_fn, p_recog_by_bin, tables,
                         line_of_sight_fn)

    def planned(split: set[str], looks: set[str] = frozenset()) -> _Pass:
        prep = _assemble(base, split, looks)
        return _Pass(prep, *_search(prep, method, rng, max_iters, params.early_value_order,
                                    budget))

    best = planned(set())
    split: set[str] = set()
    for widen in (False, True) if params.split_chosen_groups else (False,):
        chosen = {s.group_id for s in best.plan.steps}
        left_out = [g for g in best.prep.groups if g.kind == "objects" and g.id not in chosen]
        pool = left_out if not widen else (best.prep.groups if left_out else [])
        multi = {g.id for g in pool if g.kind == "objects" and len(g.members) > 1}
        if not multi - split:
            continue
        alt = planned(split | multi)
        if _better(alt.plan, best.plan):
            best, split = alt, split | multi
    if not params.one_look:
        return best.finished()
    chosen = {s.group_id for s in best.plan.steps}
    looks = {m for g in best.prep.groups if g.kind == "objects" and g.id not in chosen
             for m in g.members}
    if not looks:
        return best.finished()
    alt = planned(split, looks)
    if _better(alt.plan, best.plan):
        return alt.finished()
    # the looks that did not fit still name their viewpoints (Executive._last_look)
    plan = best.finished()
    plan.dropped = [*plan.dropped, *(d for d in alt.plan.dropped if d.get("looks"))]
    return plan


@dataclass
class _Pass:
    """One grouping pass of :func:`plan_observations`: its plan still without the next
    action, which only the pass that wins needs (``finished``)."""

    prep: Prepared
    plan: Plan
    res: SearchResult | None

    def finished(self) -> Plan:
        if self.res is not None:
            self.plan.next_action = _next_action(self.prep, self.res)
        return self.plan


def _better(a: Plan, b: Plan) -> bool:
    """Plan a beats plan b (utility, then time, then group ids: ``order.is_better``)."""
    return is_better(a.utility, a.total_time_s, [s.group_id for s in a.steps],
                     b.utility, b.total_time_s, [s.group_id for s in b.steps])


def plan_prepared(prep: Prepared, method: str = "auto", rng: np.random.Generator | None = None,
                  max_iters: int = 200, early_value: bool = False,
                  budget: SearchBudget | None = None) -> Plan:
    """Order search and the Plan for a prepared state (``early_value``: under a deadline,
    the chosen set in the order that collects value earliest, ``search.early_value_order``)."""
    return _Pass(prep, *_search(prep, method, rng, max_iters, early_value, budget)).finished()


def _search(prep: Prepared, method: str, rng: np.random.Generator | None, max_iters: int,
            early_value: bool, budget: SearchBudget | None
            ) -> tuple[Plan, SearchResult | None]:
    """:func:`plan_prepared` but the next action: the plan and its search result."""
    if prep.ctx is None:
        return Plan([], math.inf, 0.0, math.inf, math.inf, -math.inf,
                    prep.problem.loss.to_dict(), elapsed_s=0.0, method="none", exact=False,
                    dropped=prep.dropped, errors=prep.errors), None
    res = solve_order(prep.problem, method, rng, max_iters, budget=budget)
    if early_value:
        res = early_value_order(prep.problem, res)
    plan = build_plan(prep.problem, res, prep.groups, prep.problem.loss)
    plan.dropped, plan.errors = prep.dropped, prep.errors
    return plan, res


@dataclass
class _Build:
    """The working state of :func:`prepare`: points, errors, dropped items."""

    params: PlannerParams
    pts: _Points = field(default_factory=_Points)
    errors: list[str] = field(default_factory=list)
    dropped: list[dict] = field(default_factory=list)

    def drop(self, item_id: str, reason: str, **extra: Any) -> None:
        self.dropped.append({"id": item_id, "reason": reason, **extra})
        log.info("planner: dropped %s: %s", item_id, reason)


@dataclass
class _Base:
    """What every grouping of one state shares: the kept candidates, their views and
    clusters, the parallel viewpoints of every multi-member cluster, the point set and its
    travel times, and the region groups. ``memo`` keeps each cluster's groups (and what it
    dropped) once built, so a re-grouping pass only builds the clusters it changes."""

    state: PlannerState
    loss: Loss
    b: _Build
    p_recog_by_bin: PRecogByBin
    line_of_sight_fn: LineOfSightFn | None
    kept: list = field(default_factory=list)
    clusters: list[list[int]] = field(default_factory=list)
    views: list[CandidateView] = field(default_factory=list)
    par_pts: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    ctx: VerifyContext | None = None
    reachable: np.ndarray | None = None
    regions: _Groups | None = None
    region_drops: list[dict] = field(default_factory=list)
    memo: dict[tuple, tuple[_Groups, list[dict]]] = field(default_factory=dict)


def prepare(
    state: PlannerState,
    params: PlannerParams,
    loss: Loss,
    travel_time_fn: TravelTimeFn,
    p_recog_by_bin: PRecogByBin,
    tables: VerificationTables | None = None,
    line_of_sight_fn: LineOfSightFn | None = None,
    split: set[str] | frozenset[str] = frozenset(),
    one_look: set[str] | frozenset[str] = frozenset(),
) -> Prepared:
    """Groups (Sec. IV-A), verification plans (IV-B), values and times (IV-C) for a state.

    ``line_of_sight_fn`` zeroes P_recog at viewpoints that cannot see their object; groups
    whose id is in ``split`` are planned as one group per member; candidates whose id is in
    ``one_look`` become one-look attempts (:func:`_one_look_group`)."""
    base = _prepare_base(state, params, loss, travel_time_fn, p_recog_by_bin, tables,
                         line_of_sight_fn)
    return _assemble(base, split, one_look)


def _prepare_base(state: PlannerState, params: PlannerParams, loss: Loss,
                  travel_time_fn: TravelTimeFn, p_recog_by_bin: PRecogByBin,
                  tables: VerificationTables | None,
                  line_of_sight_fn: LineOfSightFn | None) -> _Base:
    """The shared part of :func:`prepare` (:class:`_Base`); ``ctx`` None: no plan."""
    tables = tables if tables is not None else VerificationTables(params.eps_s,
                                                                  params.max_nodes)
    base = _Base(state, loss, _Build(params), p_recog_by_bin, line_of_sight_fn)
    b = base.b
    elapsed = float(state.elapsed_s) if math.isfinite(state.elapsed_s) else math.nan
    if not (finite_xy(state.robot_xy_m) and finite_xy(state.goal_xy_m)) or math.isnan(elapsed):
        msg = "robot pose, goal or elapsed time is not finite: no plan"
        log.warning("planner: %s", msg)
        b.errors.append(msg)
        return base
    robot = np.asarray(state.robot_xy_m, dtype=float)
    goal = np.asarray(state.goal_xy_m, dtype=float)
    b.pts.add(robot)
    b.pts.add(goal)
    base.kept = kept = _reachable_candidates(b, state, travel_time_fn, robot, goal)
    base.clusters = cluster_candidates(
        np.array([k[0].position_m for k in kept]).reshape(-1, 2),
        np.array([k[2] for k in kept]))
    base.views = _candidate_views(b, kept, p_recog_by_bin, line_of_sight_fn)
    base.par_pts = _parallel_points(b, base.clusters, base.views, kept)
    regions = _region_inputs(b, state)
    points = b.pts.array()
    tt = _safe_tt(travel_time_fn, points, points, b.errors)
    np.fill_diagonal(tt, 0.0)
    tt = tt + params.leg_turn_s * (tt > 0)  # every leg starts with a turn towards it
    base.ctx = VerifyContext(points, tt, tables, params)
    base.reachable = reachable = np.isfinite(tt[ROBOT]) & np.isfinite(tt[:, GOAL])
    for cv in base.views:  # usable also needs the full matrix (e.g. asymmetric planners)
        cv.usable &= reachable[cv.vp_idx]
        cv.outer_idx = cv.outer_idx[reachable[cv.outer_idx]]
        reach_m = _range_of(cv, points)
        cv.robot_in_range = bool(np.linalg.norm(robot - cv.xy) <= reach_m)
        cv.goal_in_range = bool(np.linalg.norm(goal - cv.xy) <= reach_m)
    base.regions = _Groups()
    if regions:
        before = len(b.dropped)
        _region_groups(b, base.regions, base.ctx, state, regions, p_recog_by_bin, tables,
                       reachable)
        base.region_drops = b.dropped[before:]
    return base


def _assemble(base: _Base, split: set[str] | frozenset[str],
              one_look: set[str] | frozenset[str]) -> Prepared:
    """Object groups of one grouping (``split``, ``one_look``), the base's region groups
    and the order problem."""
    b, state, loss = base.b, base.state, base.loss
    dropped = list(b.dropped[:len(b.dropped) - len(base.region_drops)])
    if base.ctx is None:
        empty = OrderProblem(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0),
                             np.zeros((0, 0)), math.inf, 0.0, loss)
        return Prepared(empty, [], [], [], [], None, dropped, list(b.errors))
    out = _Groups()
    for cl in _split_clusters(base.clusters, base.kept, split, one_look):
        look = len(cl) == 1 and base.views[cl[0]].id in one_look
        key = (tuple(cl), look)
        if key not in base.memo:
            base.memo[key] = _cluster_groups(base, cl, look)
        part, part_drops = base.memo[key]
        out.extend(part)
        dropped += part_drops
    out.extend(base.regions)
    dropped += base.region_drops
    problem = _order_problem(out, base.ctx, b.params, float(state.elapsed_s), loss)
    return Prepared(problem, out.groups, out.entries, out.members_of, out.pviews, base.ctx,
                    dropped, list(b.errors), out.rep)


def _cluster_groups(base: _Base, cl: list[int], look: bool) -> tuple[_Groups, list[dict]]:
    """The group(s) of one cluster (a one-look attempt if ``look``) and what it dropped."""
    b, out = base.b, _Groups()
    before = len(b.dropped)
    if look:
        _one_look_group(b, out, base.ctx, base.state, base.views[cl[0]], base.reachable,
                        float(base.state.elapsed_s), base.loss)
    else:
        _object_group(b, out, base.ctx, base.state, [base.views[i] for i in cl],
                      base.par_pts.get(tuple(cl)), base.kept, base.p_recog_by_bin,
                      base.line_of_sight_fn, base.reachable)
    drops = b.dropped[before:]
    del b.dropped[before:]
    return out, drops


def _reachable_candidates(b: _Build, state: PlannerState, travel_time_fn: TravelTimeFn,
                          robot: np.ndarray, goal: np.ndarray
                          ) -> list[tuple[Candidate, np.ndarray, float, np.ndarray]]:
    """(candidate, viewpoints, range, usable mask) of candidates with a usable viewpoint."""
    cands: list[tuple[Candidate, np.ndarray, float]] = []
    for c in state.candidates:
        if not finite_xy(c.position_m):
            b.drop(c.id, "candidate position is not finite")
            continue
        prior = state.classes.get(c.object_class)
        if prior is None:
            b.drop(c.id, f"unknown object class {c.object_class!r}")
            continue
        if c.belief is not None and not belief_valid(c.belief):
            b.errors.append(f"candidate {c.id}: invalid orientation belief, using uniform")
        vps = viewpoints_around(np.asarray(c.position_m), prior.max_range_m,
                                b.params.ring_fractions)
        cands.append((c, vps, prior.max_range_m))
    if not cands:
        return []
    all_vp = np.concatenate([v for _, v, _ in cands])
    ends = np.stack([robot, goal])
    reach = _safe_tt(travel_time_fn, ends, all_vp, b.errors)
    back = _safe_tt(travel_time_fn, all_vp, ends, b.errors)
    ok = np.isfinite(reach[0]) & np.isfinite(back[:, 1])
    kept, off = [], 0
    for c, vps, r in cands:
        u = ok[off:off + len(vps)]
        off += len(vps)
        if not np.any(u):
            b.drop(c.id, "no reachable verification viewpoint")
            continue
        kept.append((c, vps, r, u))
    return kept


def _split_clusters(clusters: list[list[int]], kept: list, split, one_look=frozenset()
                    ) -> list[list[int]]:
    """Clusters whose group id is in ``split``, or with a member in ``one_look``, become one
    cluster per member."""
    if not split and not one_look:
        return clusters
    out = []
    for cl in clusters:
        gid = "obj:" + "+".join(kept[i][0].id for i in cl)
        apart = gid in split or any(kept[i][0].id in one_look for i in cl)
        out += [[i] for i in cl] if apart else [cl]
    return out


def _candidate_views(b: _Build, kept: list, p_recog_by_bin: PRecogByBin,
                     line_of_sight_fn: LineOfSightFn | None) -> list[CandidateView]:
    """Each candidate's viewpoints in the point set with P_recog (0 without line of sight)."""
    views = []
    n_rings = len(b.params.ring_fractions)
    outer_local = np.arange((n_rings - 1) * N_PER_RING, n_rings * N_PER_RING)
    for i, (c, vps, _r, u) in enumerate(kept):
        idx = b.pts.add(vps)
        xy = np.asarray(c.position_m, float)
        p = _safe_p(p_recog_by_bin, vps, xy, c.object_class, normalise_belief(c.belief),
                    b.errors)
        p = p * _safe_visible(line_of_sight_fn, vps, xy, b.errors)
        views.append(CandidateView(i, c.id, c.object_class, xy, idx, p, u.copy(),
                                   idx[outer_local[u[outer_local]]],
                                   _value_factor(c.value_factor)))
    return views


def _value_factor(f: float) -> float:
    """A candidate's value factor clamped to [0, 1] (not finite: 1, the paper's value)."""
    return min(max(float(f), 0.0), 1.0) if math.isfinite(f) else 1.0


def _members_value(mem: list[CandidateView], state: PlannerState) -> float:
    """Eq. (8) over the members, each V scaled by its value factor (Candidate)."""
    return float(sum(value_object_group([cv.object_class], state.classes) * cv.value_factor
                     for cv in mem))


def _parallel_points(b: _Build, clusters: list[list[int]], views: list[CandidateView],
                     kept: list) -> dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]]:
    """Parallel-strategy viewpoints (around the members' centroid) per multi-member cluster."""
    par_pts: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}
    for cl in clusters:
        if 2 <= len(cl) <= b.params.max_parallel_members:
            centre = np.mean([views[i].xy for i in cl], axis=0)
            r = min(kept[i][2] for i in cl)
            vps = viewpoints_around(centre, r, b.params.ring_fractions)
            par_pts[tuple(cl)] = (b.pts.add(vps), vps)
    return par_pts


def _region_inputs(b: _Build, state: PlannerState
                   ) -> list[tuple[Region, np.ndarray, float, np.ndarray]]:
    """(region, entry point indices, area, centre in view per entry) of regions with an
    area and an entry point."""
    regions = []
    for reg in state.regions:
        area = float(reg.area_m2) if (isinstance(reg.area_m2, (int, float))
                                      and math.isfinite(reg.area_m2) and reg.area_m2 > 0) \
            else polygon_area_m2(reg.polygon_m)
        if area <= 0:
            b.drop(reg.id, "region area is not positive/finite")
            continue
        ent, view = _region_entries(reg)
        if ent.shape[0] == 0:
            b.drop(reg.id, "region has no finite entry point")
            continue
        regions.append((reg, b.pts.add(ent), area, view))
    return regions


@dataclass
class _Groups:
    """Groups built so far, with their entry points, representative entry and members."""

    groups: list[GroupSummary] = field(default_factory=list)
    entries: list[np.ndarray] = field(default_factory=list)
    rep: list[int] = field(default_factory=list)
    members_of: list[list[CandidateView]] = field(default_factory=list)
    pviews: list[ParallelView | None] = field(default_factory=list)

    def add(self, g: GroupSummary, ent: np.ndarray, rep: int, mem: list[CandidateView],
            pv: ParallelView | None) -> None:
        self.groups.append(g)
        self.entries.append(ent)
        self.rep.append(rep)
        self.members_of.append(mem)
        self.pviews.append(pv)

    def extend(self, other: _Groups) -> None:
        self.groups += other.groups
        self.entries += other.entries
        self.rep += other.rep
        self.members_of += other.members_of
        self.pviews += other.pviews


def _object_group(b: _Build, out: _Groups, ctx: VerifyContext, state: PlannerState,
                  mem: list[CandidateView], par: tuple[np.ndarray, np.ndarray] | None,
                  kept: list, p_recog_by_bin: PRecogByBin,
                  line_of_sight_fn: LineOfSightFn | None, reachable: np.ndarray) -> None:
    """Verification plan (eq. (1), sequential / parallel) of one cluster from its entry."""
    tt = ctx.tt
    ent = np.unique(np.concatenate([cv.outer_idx for cv in mem]))
    gid = "obj:" + "+".join(cv.id for cv in mem)
    if ent.size == 0:
        b.drop(gid, "no reachable entry point (outer-circle viewpoint)")
        return
    pv = None
    if par is not None:
        idx, vps = par
        pm = np.stack([_safe_p(p_recog_by_bin, vps, cv.xy, cv.object_class,
                               normalise_belief(kept[cv.index][0].belief), b.errors)
                       * _safe_visible(line_of_sight_fn, vps, cv.xy, b.errors)
                       for cv in mem])
        in_range = np.all(np.stack([np.linalg.norm(vps - cv.xy, axis=1)
                                    <= kept[cv.index][2] + 1e-9 for cv in mem]), axis=0)
        sel = in_range & reachable[idx]
        pv = ParallelView(idx[sel], pm[:, sel])
    e_star = int(ent[np.argmin(tt[ROBOT, ent])])
    gv = verify_group(ctx, mem, pv, e_star, e_star)
    if not math.isfinite(gv.expected_time_s):
        if len(mem) > 1:  # one member it cannot verify must not hide the others
            log.info("planner: %s has no finite verification plan: planned member by member",
                     gid)
            for cv in mem:
                _object_group(b, out, ctx, state, [cv], None, kept, p_recog_by_bin,
                              line_of_sight_fn, reachable)
            return
        b.drop(gid, "verification plan has infinite expected time")
        return
    value = _members_value(mem, state)
    out.add(GroupSummary(gid, "objects", [cv.id for cv in mem], value, gv.expected_time_s,
                         gv.strategy, ctx.points[ent].tolist(),
                         {"order": gv.order, "exact": gv.exact, "gap_s": gv.gap_s,
                          "entry_m": ctx.points[e_star].tolist(), **gv.alternatives}),
            ent, e_star, mem, pv)


def _one_look_group(b: _Build, out: _Groups, ctx: VerifyContext, state: PlannerState,
                    cv: CandidateView, reachable: np.ndarray, elapsed_s: float, loss: Loss
                    ) -> None:
    """One verification image of a candidate from one viewpoint X, worth V * P(X).

    What is left of a candidate whose whole verification plan (eq. (1): viewpoint after
    viewpoint until it is recognised, an expected time) the best plan leaves out, typically
    because it does not fit the deadline: a single look may still fit, and is worth its
    value times its chance. X maximises that chance's value minus the extra loss of looking
    and then going home, V * P(X) - (L(t + tt(robot, X) + t_verify + tt(X, goal))
    - L(t + tt(robot, goal))), nearer first on a tie. A departure from the paper, which
    plans whole groups only; the executive then plans again after the look as after any
    verification."""
    tt, gid = ctx.tt, "obj:" + cv.id
    ok = cv.usable & reachable[cv.vp_idx] & (cv.p > 0)
    if not np.any(ok):
        b.drop(gid, "one look: no usable viewpoint that can recognise it")
        return
    idx, p = cv.vp_idx[ok], cv.p[ok]
    value = _members_value([cv], state)
    t_verify = ctx.params.t_verify_s
    look_s = tt[ROBOT, idx] + t_verify + ctx.params.replan_s + tt[idx, GOAL]  # then home
    base = elapsed_s + tt[ROBOT, GOAL]
    with np.errstate(invalid="ignore"):
        lateness = loss.vec(elapsed_s + look_s) - loss(base)
    gain = np.where(np.isfinite(lateness), value * p - lateness, -np.inf)
    k = int(np.lexsort((look_s, -gain))[0])
    if not np.isfinite(gain[k]):
        b.drop(gid, "one look: no viewpoint from which a look ends in time",
               looks=_best_looks(ctx.points, idx, value * p, look_s))
        return
    x = int(idx[k])
    out.add(GroupSummary(gid, "objects", [cv.id], value * float(p[k]), t_verify, "one_look",
                         [ctx.points[x].tolist()],
                         {"order": [x], "p_recog": float(p[k]), "full_value": value,
                          "entry_m": ctx.points[x].tolist()}),
            np.array([x]), x, [cv], None)


LAST_LOOKS_PER_CANDIDATE = 3
"""Viewpoints a one-look attempt that does not fit by the planner's estimate still names
(the most valuable first), for the executive's exact check (``Executive._last_look``)."""


def _best_looks(points: np.ndarray, idx: np.ndarray, value: np.ndarray, look_s: np.ndarray
                ) -> list[dict]:
    """Up to LAST_LOOKS_PER_CANDIDATE reachable viewpoints by V * P_recog (then sooner):
    the planner's look time carries allowances for headings it does not know, so a look it
    rejects may still fit by the executive's estimate from the robot's actual pose."""
    ok = np.isfinite(look_s) & (value > 0)
    order = [int(i) for i in np.lexsort((look_s, -value)) if ok[i]]
    return [{"viewpoint_m": points[idx[i]].tolist(), "value": float(value[i]),
             "look_s": float(look_s[i])} for i in order[:LAST_LOOKS_PER_CANDIDATE]]


def _region_groups(b: _Build, out: _Groups, ctx: VerifyContext, state: PlannerState,
                   regions: list, p_recog_by_bin: PRecogByBin, tables: VerificationTables,
                   reachable: np.ndarray) -> None:
    """Region groups: value eq. (9), time t_map + eq. (3), entered at the nearest entry
    that has the region's centre in view (the nearest of all if none has): an entry point
    borders unknown space, but a closet seen past its wall from outside has entries on
    that shadow's edge from which an observation sees nothing of it."""
    params = b.params
    a_u = state.total_unknown_area_m2
    if a_u is None or not math.isfinite(a_u) or a_u <= 0:
        a_u = sum(r[2] for r in regions if r[0].map_value)
    t_star_cls = eq3_t_star_by_class(state, params, p_recog_by_bin, tables, b.errors)
    # objects already found are not in the regions (params.discount_found_objects)
    unseen = state.classes_still_unknown() if params.discount_found_objects else state.classes
    a_obj = a_u + max(float(state.unlooked_area_m2), 0.0)  # where objects may still be
    for reg, idx, area, view in regions:
        ent, ent_view = idx[reachable[idx]], view[reachable[idx]]
        if ent.size == 0:
            b.drop(reg.id, "no reachable entry point")
            continue
        t_mov_bar = (params.t_mov_between_objects_s
                     if params.t_mov_between_objects_s is not None
                     else mean_distance_in_region_m(area, reg.polygon_m)
                     / params.v_robot_m_s + params.leg_turn_s)
        t_obs = params.t_map_s + t_hat_obj(area, a_obj, unseen, t_star_cls, t_mov_bar)
        value = value_unknown_region(area, a_obj, unseen,
                                     params.k_area if reg.map_value else 0.0)
        pick = ent[ent_view] if np.any(ent_view) else ent
        e_star = int(pick[np.argmin(ctx.tt[ROBOT, pick])])
        out.add(GroupSummary("region:" + reg.id, "region", [reg.id], value, t_obs, "map",
                             ctx.points[ent].tolist(),
                             {"area_m2": area, "A_U_m2": a_u, "A_obj_m2": a_obj,
                              "mapped": not reg.map_value, "t_map_s": params.t_map_s,
                              "t_hat_obj_s": t_obs - params.t_map_s,
                              "t_mov_bar_s": t_mov_bar,
                              "entry_m": ctx.points[e_star].tolist()}),
                ent, e_star, [], None)


def _order_problem(out: _Groups, ctx: VerifyContext, params: PlannerParams, elapsed: float,
                   loss: Loss) -> OrderProblem:
    """Eq. (2)'s arrays. Consistent entries: every leg is measured at the groups' one entry
    point, where their t_obs starts and ends, so a plan cannot cross a group for free."""
    tt, n = ctx.tt, len(out.groups)
    if params.consistent_entries:
        rep = np.asarray(out.rep, dtype=int)
        t_start = tt[ROBOT, rep] if n else np.zeros(0)
        t_goal = tt[rep, GOAL] if n else np.zeros(0)
        between = tt[np.ix_(rep, rep)] if n else np.zeros((0, 0))
        between = between.copy()
        np.fill_diagonal(between, 0.0)
    else:  # the paper's Sec. IV-C-2: minimum over entry-point pairs
        t_start, t_goal, between = _entry_minima(tt, out.entries)
        for g, mem in enumerate(out.members_of):  # already inside the verification area
            if any(cv.robot_in_range for cv in mem):
                t_start[g] = 0.0
            if any(cv.goal_in_range for cv in mem):
                t_goal[g] = 0.0
    return OrderProblem(np.array([g.value for g in out.groups], dtype=float),
                        np.array([g.t_obs_s for g in out.groups], dtype=float)
                        + params.replan_s,
                        np.asarray(t_start, float), np.asarray(t_goal, float), between,
                        float(tt[ROBOT, GOAL]), elapsed, loss)


def _entry_minima(tt: np.ndarray, entries: list[np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot to each group, each group to the goal, and group to group (zero diagonal):
    the minimum travel time over their entry points (every group has at least one)."""
    n = len(entries)
    if n == 0:
        return np.zeros(0), np.zeros(0), np.zeros((0, 0))
    at = np.concatenate(entries)
    first = np.cumsum([0] + [e.size for e in entries[:-1]])
    t_start = np.minimum.reduceat(tt[ROBOT, at], first)
    t_goal = np.minimum.reduceat(tt[at, GOAL], first)
    between = np.minimum.reduceat(np.minimum.reduceat(tt[np.ix_(at, at)], first, axis=0),
                                  first, axis=1)
    np.fill_diagonal(between, 0.0)
    return t_start, t_goal, between


def _range_of(cv: CandidateView, points: np.ndarray) -> float:
    """A candidate's maximum recognisable range: its outer ring's radius."""
    vps = points[cv.vp_idx]
    return float(np.max(np.linalg.norm(vps - cv.xy, axis=1)))


def build_plan(problem: OrderProblem, res: SearchResult, groups: list[GroupSummary],
               loss: Loss) -> Plan:
    """Plan dataclass from a search result (per-step move, observation, cumulative time)."""
    steps, t_cum, prev = [], 0.0, None
    for g in res.sequence:
        t_mov = float(problem.t_from_start_s[g] if prev is None else problem.t_between_s[prev, g])
        t_cum += t_mov + float(problem.t_obs_s[g])
        steps.append(PlanStep(groups[g].id, groups[g].kind, groups[g].value, t_mov,
                              float(problem.t_obs_s[g]), t_cum))
        prev = g
    t_ret = float(problem.t_start_goal_s if prev is None else problem.t_to_goal_s[prev])
    return Plan(steps, t_ret, res.value, res.time_s, res.loss, res.utility, loss.to_dict(),
                elapsed_s=problem.elapsed_s, method=res.method, exact=res.exact,
                upper_bound=res.upper_bound, groups=groups)


def _next_action(prep: Prepared, res: SearchResult) -> NextAction:
    """The first group's first action, planned from the robot's pose to the point the order
    plan continues from: the next group's entry point (or the goal)."""
    ctx, groups, entries, points = prep.ctx, prep.groups, prep.entries, prep.ctx.points
    if not res.sequence:
        return NextAction("go_home", "", points[GOAL].tolist(), float(ctx.tt[ROBOT, GOAL]))
    g = res.sequence[0]
    subgoal = GOAL
    if len(res.sequence) > 1:
        h = res.sequence[1]
        if ctx.params.consistent_entries:
            subgoal = prep.rep[h]
        else:
            nxt = entries[h]
            sub = ctx.tt[np.ix_(entries[g], nxt)]
            subgoal = int(nxt[np.unravel_index(int(np.argmin(sub)), sub.shape)[1]])
    if groups[g].kind == "region":
        e = prep.rep[g] if ctx.params.consistent_entries else \
            entries[g][int(np.argmin(ctx.tt[ROBOT, entries[g]]))]
        return NextAction("observe_region", groups[g].id, points[e].tolist(),
                          float(ctx.tt[ROBOT, e]))
    if groups[g].strategy == "one_look":
        x = prep.rep[g]
        return NextAction("verify", groups[g].id, points[x].tolist(),
                          float(ctx.tt[ROBOT, x] + ctx.params.t_verify_s))
    gv = verify_group(ctx, prep.members_of[g], prep.pviews[g], ROBOT, subgoal)
    if gv.first_point is None:
        e = entries[g][int(np.argmin(ctx.tt[ROBOT, entries[g]]))]
        return NextAction("verify", groups[g].id, points[e].tolist(), float("nan"))
    return NextAction("verify", groups[g].id, points[gv.first_point].tolist(),
                      gv.expected_time_s)
