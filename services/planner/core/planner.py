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
- t_obs of an object group is its verification plan (eq. (1), sequential / parallel) from
  the entry point nearest to the robot back to that entry point: order independent;
- t_mov between groups is the minimum over entry-point pairs (Sec. IV-C-2), from the robot
  to a group the minimum over its entry points, and back to the goal likewise; a robot (or
  goal) already within the maximum range of a member is inside the group: t_mov = 0;
- the next action is re-planned from the actual robot pose to the entry point of the next
  group (or the goal) that realises t_mov.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .group_verification import (
    CandidateView,
    GroupVerification,
    ParallelView,
    VerifyContext,
    verify_group,
)
from .groups import cluster_candidates
from .lookup import VerificationTables, free_space_pattern
from .losses import Loss
from .order import OrderProblem
from .plan import GroupSummary, NextAction, Plan, PlanStep
from .recognition import (
    PRecogByBin,
    belief_valid,
    combine_belief,
    normalise_belief,
    uniform_belief,
)
from .search import SearchResult, solve_order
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
ROBOT, GOAL = 0, 1


def euclidean_travel_time_fn(v_robot_m_s: float) -> TravelTimeFn:
    """dist / v_robot (the paper's eq. (1) with straight-line distances)."""

    def fn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1) / v_robot_m_s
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


def _region_entries(region: Region) -> np.ndarray:
    pts = np.asarray(region.entry_points_m, dtype=float).reshape(-1, 2)
    if pts.shape[0] == 0 and len(region.polygon_m) >= 3:
        poly = np.asarray(region.polygon_m, dtype=float).reshape(-1, 2)
        out = []
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            k = max(int(np.ceil(np.linalg.norm(b - a) / 0.5)), 1)
            out += [a + (b - a) * (i / k) for i in range(k)]
        pts = np.array(out)
    return pts[np.all(np.isfinite(pts), axis=1)] if pts.size else pts.reshape(0, 2)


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
    for name, prior in state.classes.items():
        off, c_vv = free_space_pattern(prior.max_range_m, params.v_robot_m_s,
                                       params.ring_fractions)
        p = _safe_p(p_recog_by_bin, off, np.zeros(2), name, uniform_belief(), errors)
        e = (len(params.ring_fractions) - 1) * N_PER_RING
        sol = tables.eq1(p, c_vv, c_vv[e], c_vv[:, e], 0.0, params.t_verify_s)
        out[name] = sol.expected_time_s
    return out


@dataclass
class Prepared:
    """Everything order planning needs, built once per state (the loss can be swapped)."""

    problem: OrderProblem
    groups: list[GroupSummary]
    entries: list[np.ndarray]
    members_of: list[list[CandidateView]]
    pviews: list[ParallelView | None]
    ctx: VerifyContext | None
    dropped: list[dict]
    errors: list[str]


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
) -> Plan:
    """Groups, their values and times, the best order under ``loss`` and the next action."""
    prep = prepare(state, params, loss, travel_time_fn, p_recog_by_bin, tables)
    return plan_prepared(prep, method, rng, max_iters)


def plan_prepared(prep: Prepared, method: str = "auto", rng: np.random.Generator | None = None,
                  max_iters: int = 200) -> Plan:
    """Order search and the Plan for a prepared state."""
    if prep.ctx is None:
        return Plan([], math.inf, 0.0, math.inf, math.inf, -math.inf,
                    prep.problem.loss.to_dict(), elapsed_s=0.0, method="none", exact=False,
                    dropped=prep.dropped, errors=prep.errors)
    res = solve_order(prep.problem, method, rng, max_iters)
    plan = build_plan(prep.problem, res, prep.groups, prep.problem.loss)
    plan.dropped, plan.errors = prep.dropped, prep.errors
    plan.next_action = _next_action(prep.ctx, res, prep.groups, prep.entries, prep.members_of,
                                    prep.pviews, prep.ctx.points)
    return plan


def prepare(
    state: PlannerState,
    params: PlannerParams,
    loss: Loss,
    travel_time_fn: TravelTimeFn,
    p_recog_by_bin: PRecogByBin,
    tables: VerificationTables | None = None,
) -> Prepared:
    """Groups (Sec. IV-A), verification plans (IV-B), values and times (IV-C) for a state."""
    tables = tables if tables is not None else VerificationTables(params.eps_s,
                                                                  params.max_nodes)
    errors: list[str] = []
    dropped: list[dict] = []

    def drop(item_id: str, reason: str) -> None:
        dropped.append({"id": item_id, "reason": reason})
        log.info("planner: dropped %s: %s", item_id, reason)

    elapsed = float(state.elapsed_s) if math.isfinite(state.elapsed_s) else math.nan
    if not (finite_xy(state.robot_xy_m) and finite_xy(state.goal_xy_m)) or math.isnan(elapsed):
        msg = "robot pose, goal or elapsed time is not finite: no plan"
        log.warning("planner: %s", msg)
        empty = OrderProblem(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0),
                             np.zeros((0, 0)), math.inf, 0.0, loss)
        return Prepared(empty, [], [], [], [], None, dropped, [msg])
    robot = np.asarray(state.robot_xy_m, dtype=float)
    goal = np.asarray(state.goal_xy_m, dtype=float)
    pts = _Points()
    pts.add(robot)
    pts.add(goal)
    # --- candidates: viewpoints, reachability (one small travel-time call)
    cands: list[tuple[Candidate, np.ndarray, float]] = []
    for c in state.candidates:
        if not finite_xy(c.position_m):
            drop(c.id, "candidate position is not finite")
            continue
        prior = state.classes.get(c.object_class)
        if prior is None:
            drop(c.id, f"unknown object class {c.object_class!r}")
            continue
        if c.belief is not None and not belief_valid(c.belief):
            errors.append(f"candidate {c.id}: invalid orientation belief, using uniform")
        vps = viewpoints_around(np.asarray(c.position_m), prior.max_range_m,
                                params.ring_fractions)
        cands.append((c, vps, prior.max_range_m))
    usable_by_cand = []
    if cands:
        all_vp = np.concatenate([v for _, v, _ in cands])
        ends = np.stack([robot, goal])
        reach = _safe_tt(travel_time_fn, ends, all_vp, errors)
        back = _safe_tt(travel_time_fn, all_vp, ends, errors)
        ok = np.isfinite(reach[0]) & np.isfinite(back[:, 1])
        off = 0
        for _, v, _ in cands:
            usable_by_cand.append(ok[off:off + len(v)])
            off += len(v)
    kept = []
    for (c, vps, r), u in zip(cands, usable_by_cand, strict=True):
        if not np.any(u):
            drop(c.id, "no reachable verification viewpoint")
            continue
        kept.append((c, vps, r, u))
    # --- groups of candidates (Sec. IV-A)
    clusters = cluster_candidates(np.array([k[0].position_m for k in kept]).reshape(-1, 2),
                                  np.array([k[2] for k in kept]))
    views: list[CandidateView] = []
    for i, (c, vps, _r, u) in enumerate(kept):
        idx = pts.add(vps)
        p = _safe_p(p_recog_by_bin, vps, np.asarray(c.position_m), c.object_class,
                    normalise_belief(c.belief), errors)
        n_rings = len(params.ring_fractions)
        outer_local = np.arange((n_rings - 1) * N_PER_RING, n_rings * N_PER_RING)
        views.append(CandidateView(i, c.id, c.object_class, np.asarray(c.position_m, float),
                                   idx, p, u.copy(), idx[outer_local[u[outer_local]]]))
    par_pts: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for gi, cl in enumerate(clusters):
        if 2 <= len(cl) <= params.max_parallel_members:
            centre = np.mean([views[i].xy for i in cl], axis=0)
            r = min(kept[i][2] for i in cl)
            vps = viewpoints_around(centre, r, params.ring_fractions)
            par_pts[gi] = (pts.add(vps), vps)
    # --- regions
    regions: list[tuple[Region, np.ndarray, float]] = []
    for reg in state.regions:
        area = float(reg.area_m2) if (isinstance(reg.area_m2, (int, float))
                                      and math.isfinite(reg.area_m2) and reg.area_m2 > 0) \
            else polygon_area_m2(reg.polygon_m)
        if area <= 0:
            drop(reg.id, "region area is not positive/finite")
            continue
        ent = _region_entries(reg)
        if ent.shape[0] == 0:
            drop(reg.id, "region has no finite entry point")
            continue
        regions.append((reg, pts.add(ent), area))
    points = pts.array()
    tt = _safe_tt(travel_time_fn, points, points, errors)
    np.fill_diagonal(tt, 0.0)
    ctx = VerifyContext(points, tt, tables, params)
    reachable = np.isfinite(tt[ROBOT]) & np.isfinite(tt[:, GOAL])
    # --- object groups: verification planning
    groups: list[GroupSummary] = []
    entries: list[np.ndarray] = []
    members_of: list[list[CandidateView]] = []
    pviews: list[ParallelView | None] = []
    verifs: list[GroupVerification | None] = []
    for gi, cl in enumerate(clusters):
        mem = [views[i] for i in cl]
        for cv in mem:  # usable also needs the full matrix (e.g. asymmetric planners)
            cv.usable &= reachable[cv.vp_idx]
            cv.outer_idx = cv.outer_idx[reachable[cv.outer_idx]]
        ent = np.unique(np.concatenate([cv.outer_idx for cv in mem]))
        gid = "obj:" + "+".join(cv.id for cv in mem)
        if ent.size == 0:
            drop(gid, "no reachable entry point (outer-circle viewpoint)")
            continue
        pv = None
        if gi in par_pts:
            idx, vps = par_pts[gi]
            pm = np.stack([_safe_p(p_recog_by_bin, vps, cv.xy, cv.object_class,
                                   normalise_belief(kept[cv.index][0].belief), errors)
                           for cv in mem])
            in_range = np.all(np.stack([np.linalg.norm(vps - cv.xy, axis=1)
                                        <= kept[cv.index][2] + 1e-9 for cv in mem]), axis=0)
            sel = in_range & reachable[idx]
            pv = ParallelView(idx[sel], pm[:, sel])
        e_star = int(ent[np.argmin(tt[ROBOT, ent])])
        gv = verify_group(ctx, mem, pv, e_star, e_star)
        if not math.isfinite(gv.expected_time_s):
            drop(gid, "verification plan has infinite expected time")
            continue
        value = value_object_group([cv.object_class for cv in mem], state.classes)
        groups.append(GroupSummary(gid, "objects", [cv.id for cv in mem], value,
                                   gv.expected_time_s, gv.strategy,
                                   points[ent].tolist(),
                                   {"order": gv.order, "exact": gv.exact, "gap_s": gv.gap_s,
                                    **gv.alternatives}))
        entries.append(ent)
        members_of.append(mem)
        pviews.append(pv)
        verifs.append(gv)
    # --- region groups: eqs. (3), (9)
    if regions:
        a_u = state.total_unknown_area_m2
        if a_u is None or not math.isfinite(a_u) or a_u <= 0:
            a_u = sum(r[2] for r in regions)
        t_star_cls = eq3_t_star_by_class(state, params, p_recog_by_bin, tables, errors)
        for reg, idx, area in regions:
            ent = idx[reachable[idx]]
            if ent.size == 0:
                drop(reg.id, "no reachable entry point")
                continue
            t_mov_bar = (params.t_mov_between_objects_s
                         if params.t_mov_between_objects_s is not None
                         else mean_distance_in_region_m(area, reg.polygon_m)
                         / params.v_robot_m_s)
            t_obs = params.t_map_s + t_hat_obj(area, a_u, state.classes, t_star_cls,
                                               t_mov_bar)
            value = value_unknown_region(area, a_u, state.classes, params.k_area)
            groups.append(GroupSummary("region:" + reg.id, "region", [reg.id], value, t_obs,
                                       "map", points[ent].tolist(),
                                       {"area_m2": area, "A_U_m2": a_u,
                                        "t_map_s": params.t_map_s,
                                        "t_hat_obj_s": t_obs - params.t_map_s,
                                        "t_mov_bar_s": t_mov_bar}))
            entries.append(ent)
            members_of.append([])
            pviews.append(None)
            verifs.append(None)
    # --- order planning
    n = len(groups)
    t_start = np.array([tt[ROBOT, e].min() for e in entries]) if n else np.zeros(0)
    t_goal = np.array([tt[e, GOAL].min() for e in entries]) if n else np.zeros(0)
    for g, mem in enumerate(members_of):  # already inside a group's verification area
        if any(np.linalg.norm(robot - cv.xy) <= kept[cv.index][2] for cv in mem):
            t_start[g] = 0.0
        if any(np.linalg.norm(goal - cv.xy) <= kept[cv.index][2] for cv in mem):
            t_goal[g] = 0.0
    between = np.zeros((n, n))
    for a in range(n):
        for b in range(n):
            if a != b:
                between[a, b] = tt[np.ix_(entries[a], entries[b])].min()
    problem = OrderProblem(np.array([g.value for g in groups], dtype=float),
                           np.array([g.t_obs_s for g in groups], dtype=float),
                           t_start, t_goal, between, float(tt[ROBOT, GOAL]), elapsed, loss)
    return Prepared(problem, groups, entries, members_of, pviews, ctx, dropped, errors)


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


def _next_action(ctx: VerifyContext, res: SearchResult, groups, entries, members_of, pviews,
                 points) -> NextAction:
    if not res.sequence:
        return NextAction("go_home", "", points[GOAL].tolist(), float(ctx.tt[ROBOT, GOAL]))
    g = res.sequence[0]
    if len(res.sequence) > 1:
        nxt = entries[res.sequence[1]]
        sub = ctx.tt[np.ix_(entries[g], nxt)]
        subgoal = int(nxt[np.unravel_index(int(np.argmin(sub)), sub.shape)[1]])
    else:
        subgoal = GOAL
    if groups[g].kind == "region":
        e = entries[g][int(np.argmin(ctx.tt[ROBOT, entries[g]]))]
        return NextAction("observe_region", groups[g].id, points[e].tolist(),
                          float(ctx.tt[ROBOT, e]))
    gv = verify_group(ctx, members_of[g], pviews[g], ROBOT, subgoal)
    if gv.first_point is None:
        e = entries[g][int(np.argmin(ctx.tt[ROBOT, entries[g]]))]
        return NextAction("verify", groups[g].id, points[e].tolist(), float("nan"))
    return NextAction("verify", groups[g].id, points[gv.first_point].tolist(),
                      gv.expected_time_s)
