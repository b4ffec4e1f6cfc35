"""`eis plan SCENARIO --loss L`: offline order planning on a scenario's known state.

Loads the scenario (``sim.scenario.load_scenario``: its world, for travel times, and its
mission), builds the known state from ``[known]`` (candidates with a uniform orientation
belief, regions) and the mission's catalog, [robot] and [planner], and prints a table shaped
like the paper's Table II (each plan: V, loss under L1/L2/L3, U under each) and the plan
chosen per loss.

Travel times: ``--travel euclid`` (default) = straight lines / v_robot inside the room outline,
viewpoints inside the outline margin or in furniture (grown by the robot radius) unreachable;
``--travel grid`` = shortest paths on the scenario's walls and furniture rasterised at 5 cm.
Recognition: the analytic model of ``core.recognition`` with the scenario's maximum range.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys

import numpy as np

from services.mapper.core.room import points_in_polygon

from .core import (
    AnalyticRecognitionModel,
    Candidate,
    ClassPrior,
    PlannerParams,
    PlannerState,
    Region,
    VerificationTables,
    loss_l1,
    loss_l2,
    loss_l3,
    make_loss,
)
from .core.planner import Prepared, build_plan, prepare
from .core.search import solve_order
from .core.travel import grid_travel_time_fn, room_travel_time_fn
from .core.values import polygon_area_m2


@dataclasses.dataclass
class OfflineSetup:
    """A scenario turned into planner inputs."""

    name: str
    state: PlannerState
    params: PlannerParams
    t_limit_s: float
    k_limit: float
    travel_time_fn: object
    p_recog_by_bin: object
    max_range_m: float


def _load(name: str):
    """The scenario (sim.scenario: this is a tool of the simulator's scenarios)."""
    from sim.scenario import load_scenario

    return load_scenario(name)


def _box_corners(f) -> np.ndarray:
    c, s, yaw = np.asarray(f.center_m[:2], float), np.asarray(f.size_m[:2], float), f.yaw_rad
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    half = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * s / 2
    return c + half @ rot.T


def rasterise(sc, resolution_m: float = 0.05) -> tuple[np.ndarray, tuple[float, float]]:
    """Occupancy grid (True = occupied) of outside-the-room, partitions and furniture."""
    outline = np.asarray(sc.room.outline_m, float)
    lo = outline.min(axis=0) - 0.2
    hi = outline.max(axis=0) + 0.2
    w, h = (np.ceil((hi - lo) / resolution_m)).astype(int)
    xs = lo[0] + (np.arange(w) + 0.5) * resolution_m
    ys = lo[1] + (np.arange(h) + 0.5) * resolution_m
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    occ = ~points_in_polygon(pts, outline)
    for wall in sc.walls:
        a, b = np.asarray(wall.from_m, float), np.asarray(wall.to_m, float)
        ab = b - a
        t = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
        occ |= np.linalg.norm(pts - (a + t[:, None] * ab), axis=1) <= wall.thickness_m / 2
    for f in sc.furniture:
        occ |= points_in_polygon(pts, _box_corners(f))
    return occ.reshape(h, w), (float(lo[0]), float(lo[1]))


def setup_from_scenario(name: str, travel: str = "euclid") -> OfflineSetup:
    """Planner inputs for a scenario's [known] state (see the module docstring)."""
    sc = _load(name)
    pl = sc.planner
    r_max = float(pl.max_recognisable_range_m)
    classes = {k: ClassPrior(float(c.value), float(c.expected_number), r_max)
               for k, c in sc.classes.items()}
    params = pl.core_params(float(sc.robot.v_robot_m_s))
    known = sc.known
    cands = tuple(Candidate(c.id, c.class_name, tuple(c.position_m))
                  for c in (known.candidates if known else ()))
    regions = tuple(Region(r.id, polygon_area_m2(r.polygon_m), tuple(r.entry_points_m),
                           tuple(r.polygon_m)) for r in (known.regions if known else ()))
    state = PlannerState(tuple(sc.robot.start_m), tuple(sc.robot.goal_m), 0.0, cands, regions,
                         None, classes)
    v, radius = params.v_robot_m_s, float(sc.robot.radius_m)
    if travel == "grid":
        occ, origin = rasterise(sc)
        fn = grid_travel_time_fn(occ, 0.05, origin, v, radius)
    else:
        boxes = []
        for f in sc.furniture:
            c = _box_corners(f)
            lo, hi = c.min(axis=0), c.max(axis=0)
            boxes.append(((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[0] - lo[0], hi[1] - lo[1]))
        fn = room_travel_time_fn(sc.room.outline_m, v, radius, tuple(boxes))
    model = AnalyticRecognitionModel(max_range_m=r_max)
    return OfflineSetup(sc.name, state, params, float(pl.t_limit_s), float(pl.k_limit), fn,
                        model.p_by_bin, r_max)


def subset_table(prep: Prepared, t_limit_s: float, k_limit: float) -> list[dict]:
    """Every non-empty set of groups in its fastest order: V, time, L1/L2/L3, U1/U2/U3."""
    pr = prep.problem
    losses = {"L1": loss_l1(), "L2": loss_l2(t_limit_s, k_limit), "L3": loss_l3(t_limit_s)}
    rows = []
    for k in range(1, pr.n + 1):
        for sub in itertools.combinations(range(pr.n), k):
            seq = min(itertools.permutations(sub),
                      key=lambda s: (round(pr.route_time(s), 6), s))
            t = pr.route_time(seq)
            v = float(sum(pr.values[g] for g in seq))
            row = {"plan": list(seq), "value": v, "time_s": t}
            for name, loss in losses.items():
                lv = loss(pr.elapsed_s + t)
                row[name] = lv
                row["U_" + name] = v - lv if math.isfinite(lv) else -math.inf
            rows.append(row)
    return rows


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.2f}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of `eis plan`; returns the exit code."""
    ap = argparse.ArgumentParser(prog="eis plan", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", help="scenario name (sim/scenarios/NAME.toml) or path")
    ap.add_argument("--loss", default="all", help="L1|L2|L3 (none|soft|hard) or all")
    ap.add_argument("--t-limit", type=float, default=None, help="override [planner] t_limit_s")
    ap.add_argument("--k-limit", type=float, default=None, help="override [planner] k_limit")
    ap.add_argument("--travel", choices=("euclid", "grid"), default="euclid")
    ap.add_argument("--method", default="auto", help="auto|exact_dp|brute_force|anytime")
    ap.add_argument("--json", action="store_true", help="print the chosen plans as JSON")
    args = ap.parse_args(argv)
    try:
        setup = setup_from_scenario(args.scenario, args.travel)
    except Exception as exc:  # a bad scenario is a clean error, not a traceback
        print(f"eis plan: cannot load scenario {args.scenario!r}: {exc}", file=sys.stderr)
        return 2
    t_limit = args.t_limit if args.t_limit is not None else setup.t_limit_s
    k_limit = args.k_limit if args.k_limit is not None else setup.k_limit
    names = ["L1", "L2", "L3"] if args.loss == "all" else [args.loss]
    try:
        losses = {n: make_loss(n, t_limit, k_limit) for n in names}
    except ValueError as exc:
        print(f"eis plan: {exc}", file=sys.stderr)
        return 2
    tables = VerificationTables(setup.params.eps_s, setup.params.max_nodes)
    prep = prepare(setup.state, setup.params, loss_l1(), setup.travel_time_fn,
                   setup.p_recog_by_bin, tables)
    for d in prep.dropped:
        print(f"dropped {d['id']}: {d['reason']}")
    for e in prep.errors:
        print(f"error: {e}")
    label = {i: f"G{i + 1}" for i in range(len(prep.groups))}
    print(f"scenario {setup.name}: t_limit={t_limit:g} s, k_limit={k_limit:g}, "
          f"v_robot={setup.params.v_robot_m_s:g} m/s, t_verify={setup.params.t_verify_s:g} s, "
          f"max range={setup.max_range_m:g} m, travel={args.travel}")
    for i, g in enumerate(prep.groups):
        print(f"  {label[i]} = {g.id:<16} V={g.value:8.2f}  t_obs={g.t_obs_s:7.2f} s  "
              f"({g.strategy})")
    rows = subset_table(prep, t_limit, k_limit) if prep.problem.n <= 8 else []
    if rows:
        print(f"{'Plan':<22}{'V':>9}{'time_s':>9}{'L1':>9}{'L2':>10}{'L3':>7}"
              f"{'U(L1)':>9}{'U(L2)':>10}{'U(L3)':>8}")
        for r in rows:
            name = " -> ".join(label[g] for g in r["plan"])
            print(f"{name:<22}{r['value']:9.2f}{r['time_s']:9.2f}{_fmt(r['L1']):>9}"
                  f"{_fmt(r['L2']):>10}{_fmt(r['L3']):>7}{_fmt(r['U_L1']):>9}"
                  f"{_fmt(r['U_L2']):>10}{_fmt(r['U_L3']):>8}")
    if setup.name == "paper_fig7a" and rows:
        print("paper Table II beside ours (L2 loss):  G1 0.00 / ours "
              f"{rows[0]['L2']:.2f};  G2 2.76 / ours {rows[1]['L2']:.2f};  "
              f"G1->G2 296.26 / ours {rows[2]['L2']:.2f}")
    out = {}
    for n, loss in losses.items():
        pr = dataclasses.replace(prep.problem, loss=loss)
        res = solve_order(pr, args.method, np.random.default_rng(0))
        for r in rows:  # same set, same time: print the table's order (ties are reversals)
            if (sorted(r["plan"]) == sorted(res.sequence)
                    and abs(r["time_s"] - res.time_s) <= 1e-6 and r["plan"] != res.sequence):
                res = dataclasses.replace(res, sequence=list(r["plan"]))
        plan = build_plan(pr, res, prep.groups, loss)
        seq = " -> ".join(label[g] for g in res.sequence) or "(go home)"
        print(f"chosen under {loss.name}: {seq}  V={plan.total_value:.2f} "
              f"time={plan.total_time_s:.2f} s L={_fmt(plan.loss_value)} "
              f"U={_fmt(plan.utility)} [{res.method}]")
        out[n] = plan.to_dict()
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
