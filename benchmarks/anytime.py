"""Anytime order search at 60 groups against CP-SAT: plan quality, wall time, bound.

Reproduce:  pip install -e '.[bench]'           (ortools; without it CP-SAT is skipped)
            python benchmarks/anytime.py         (3 seeds x 3 losses, CP-SAT 30 s each: ~10 min)
            python benchmarks/anytime.py --quick (1 seed, CP-SAT 10 s, no long runs: ~30 s)
            python benchmarks/anytime.py --sweep 4e6,6e6,8e6  (budget vs gap and time: ~8 min)
Instances: benchmarks/planner.py's random_problem(60, seed): 60 groups in a 31 m square,
values 10-100, t_obs 5-30 s, 0.25 m/s, start = goal. Losses: none (L1), soft quadratic L2
(t_limit 1200 s, k 0.01 as in benchmarks/planner.py), hard L3 (t_limit 1200 s; taking every
group takes about 1800 s, so the deadline binds).
Per instance it prints:
  anytime  the default work budget (search.DEFAULT_MAX_WORK) with a 1 s wall cap
           (time.perf_counter injected; 0.98 s, leaving room for the move under way and
           the result): wall ms, U, why it stopped, work done, kick rounds;
  CP-SAT   the same problem, exact up to 1 ms time steps (optional groups as self-loops of
           AddCircuit; L3 as total time < t_limit; L2 as k max(0, T - t_limit)^2 through
           AddMultiplicationEquality, objective scaled to integers), 2 workers, 30 s; its
           sequence re-evaluated with OrderProblem.evaluate; solver status;
  gap      best known = max(anytime, CP-SAT); gap of anytime to it in %;
  long     (not with --quick) best of 2 seeded runs with 10x the default budget, and the gap
           of anytime to max(everything), a stricter reference than CP-SAT at this size;
  bound    the anytime upper bound, the earlier fractional one, the certified gap in %, and
           the time to compute the bound;
  before   (first seed only; --no-before skips it) the search before the work budget (commit
           b8196b8, its default 200 rounds): wall, U; 5-45 s per instance.
Wall times are of one run on whatever else the machine is doing: they are noisy.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from planner import random_problem  # noqa: E402

from services import memory  # noqa: E402
from services.planner.core import OrderProblem, loss_l1, loss_l2, loss_l3  # noqa: E402
from services.planner.core.search import (  # noqa: E402
    DEFAULT_MAX_WORK,
    SearchBudget,
    anytime,
    fractional_bound,
    upper_bound,
)

try:
    from ortools.sat.python import cp_model
except ImportError:  # optional: pip install -e '.[bench]'
    cp_model = None

BEFORE_COMMIT = "b8196b8"  # last search.py before the work budget, early exit, tighter bound
T_LIMIT_S, K_LIMIT = 1200.0, 0.01
WALL_CAP_S = 0.98  # the 1 s cap, less 20 ms for the move under way and the result


def _ms(x_s: float) -> int:
    """Seconds to integer ms, rounded up: CP-SAT's times never undercut the real ones."""
    return int(math.ceil(x_s * 1000.0 - 1e-9))


def _circuit(m, p: OrderProblem) -> tuple[list, list, list]:
    """AddCircuit over depot 0 (start and goal) and groups 1..n; a skipped group is a
    self-loop. Returns the arcs, the visit literals and (literal, ms) time terms, where a
    group's t_obs is folded into its incoming arcs."""
    n = p.n
    arcs, visit, terms = [], [], []
    for i in range(n):
        x = m.NewBoolVar(f"visit{i}")
        visit.append(x)
        arcs.append((i + 1, i + 1, x.Not()))
        for a, b, t_s in ((0, i + 1, p.t_from_start_s[i] + p.t_obs_s[i]),
                          (i + 1, 0, p.t_to_goal_s[i])):
            lit = m.NewBoolVar("")
            arcs.append((a, b, lit))
            terms.append((lit, _ms(t_s)))
        for j in range(n):
            if j != i and math.isfinite(p.t_between_s[i, j]):
                lit = m.NewBoolVar("")
                arcs.append((i + 1, j + 1, lit))
                terms.append((lit, _ms(p.t_between_s[i, j] + p.t_obs_s[j])))
    m.AddCircuit(arcs)  # the depot has no self-loop: at least one group (empty plan apart)
    return arcs, visit, terms


def _objective(m, p: OrderProblem, visit: list, total_ms) -> None:
    """Maximise V - L in integers: V in 1e-6 units, or for L2 scaled so that the loss is
    1000 * (excess in ms)^2 exactly."""
    loss, v = p.loss, p.values
    lim_ms = (loss.t_limit_s - p.elapsed_s) * 1000.0 if math.isfinite(loss.t_limit_s) else None
    if loss.kind == "hard":
        m.Add(total_ms <= int(math.ceil(lim_ms)) - 1)  # strict: t < t_limit
    if loss.kind != "soft":
        m.Maximize(sum(int(round(vi * 1e6)) * x for vi, x in zip(v, visit, strict=True)))
        return
    # Plans past ex_max lose more than every positive value: worse than the empty plan.
    u_empty = p.evaluate([])[3]
    spread = float(v[v > 0].sum()) - (u_empty if math.isfinite(u_empty) else 0.0)
    ex_max = _ms(math.sqrt(max(spread, 0.0) / max(loss.k_limit, 1e-12))) + 1
    excess = m.NewIntVar(0, ex_max, "excess_ms")
    m.Add(excess >= total_ms - int(math.floor(lim_ms)))
    sq = m.NewIntVar(0, ex_max * ex_max, "excess_sq")
    m.AddMultiplicationEquality(sq, [excess, excess])
    scale = 1000.0 * 1e6 / max(loss.k_limit, 1e-12)  # loss k (ex/1000)^2 -> 1000 ex^2
    m.Maximize(sum(int(round(vi * scale)) * x for vi, x in zip(v, visit, strict=True))
               - 1000 * sq)


def cpsat(p: OrderProblem, time_s: float, workers: int = 2) -> tuple[list[int], str]:
    """CP-SAT's best sequence (or the empty plan if better) and its status."""
    m = cp_model.CpModel()
    arcs, visit, terms = _circuit(m, p)
    total_ms = m.NewIntVar(0, sum(c for _, c in terms), "total_ms")
    m.Add(total_ms == sum(c * lit for lit, c in terms))
    _objective(m, p, visit, total_ms)
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = time_s
    solver.parameters.num_workers = workers
    status = solver.Solve(m)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return [], solver.StatusName(status)
    succ = {a: b for a, b, lit in arcs if a != b and solver.BooleanValue(lit)}
    seq, node = [], succ[0]
    while node != 0:
        seq.append(node - 1)
        node = succ[node]
    if p.evaluate([])[3] > p.evaluate(seq)[3]:
        seq = []
    return seq, solver.StatusName(status)


def load_before() -> ModuleType | None:
    """search.py as of BEFORE_COMMIT, imported beside the current one (None: no git)."""
    try:
        src = subprocess.run(["git", "show", f"{BEFORE_COMMIT}:services/planner/core/search.py"],
                             cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    name = "services.planner.core._search_before"
    mod = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader=None))
    mod.__package__ = "services.planner.core"
    sys.modules[name] = mod
    exec(compile(src, f"{BEFORE_COMMIT}:search.py", "exec"), mod.__dict__)
    return mod


def losses() -> list[tuple[str, object]]:
    return [("none", loss_l1()), ("L2", loss_l2(T_LIMIT_S, K_LIMIT)), ("L3", loss_l3(T_LIMIT_S))]


def _pct(a: float, b: float) -> float:
    return 100.0 * (a - b) / max(abs(a), 1e-9)


def run_instance(p: OrderProblem, cp_time_s: float, long_runs: int, before) -> dict:
    """Every column for one instance (module docstring)."""
    t0, c0 = time.perf_counter(), time.process_time()
    res = anytime(p, np.random.default_rng(0),
                  budget=SearchBudget(time_s=WALL_CAP_S, clock=time.perf_counter))
    row = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "res": res}
    t0 = time.perf_counter()
    upper_bound(p)
    row["bound_ms"] = 1e3 * (time.perf_counter() - t0)
    row["frac"] = fractional_bound(p)
    row["cp"] = None
    if cp_model is not None:
        seq, status = cpsat(p, cp_time_s)
        row["cp"] = (p.evaluate(seq)[3], status)
    row["long"] = max((anytime(p, np.random.default_rng(s), 10**9,
                               budget=SearchBudget(max_work=10 * DEFAULT_MAX_WORK)).utility
                       for s in range(1, long_runs + 1)), default=None)
    row["before"] = None
    if before is not None:
        t0 = time.perf_counter()
        old = before.anytime(p, np.random.default_rng(0), 200)
        row["before"] = (time.perf_counter() - t0, old.utility)
    return row


def report(seed: int, name: str, row: dict) -> str:
    res = row["res"]
    u = res.utility
    cells = [f"seed {seed} {name:>4}: anytime {row['wall_s'] * 1e3:4.0f} ms "
             f"(cpu {row['cpu_s'] * 1e3:3.0f}) U={u:8.2f} "
             f"stop={res.meta['stop']:<11} work={res.meta['work'] / 1e6:4.2f}M "
             f"rounds={res.meta['iterations']:3d}"]
    best = u
    if row["cp"] is not None:
        cp_u, status = row["cp"]
        best = max(best, cp_u)
        cells.append(f"CP-SAT U={cp_u:8.2f} {status:<8}")
    else:
        cells.append("CP-SAT skipped")
    cells.append(f"best known {best:8.2f} gap {_pct(best, u):5.2f}%")
    if row["long"] is not None:
        strict = max(best, row["long"], row["before"][1] if row["before"] else -math.inf)
        cells.append(f"long {row['long']:8.2f} gap to all {_pct(strict, u):5.2f}%")
    cells.append(f"\n    ub {res.upper_bound:8.2f} (fractional {row['frac']:8.2f}) certified gap "
                 f"{_pct(res.upper_bound, u):5.2f}%, bound {row['bound_ms']:4.1f} ms")
    if row["before"] is not None:
        cells.append(f"before (200 rounds) {row['before'][0]:5.2f} s U={row['before'][1]:8.2f}")
    return " | ".join(cells).replace(" | \n", "\n")


def _long_best(p: OrderProblem, runs: int = 2) -> float:
    return max(anytime(p, np.random.default_rng(100 + s), 10**9,
                       budget=SearchBudget(max_work=10 * DEFAULT_MAX_WORK)).utility
               for s in range(runs))


def sweep(budgets: list[int], seeds: list[int], gens: int = 3) -> None:
    """Work budget vs quality and time (how DEFAULT_MAX_WORK was chosen): every budget on
    the L2 and L3 instances of ``seeds`` with ``gens`` Generator seeds each; gap to the best
    of that and of 2 runs with 10x the default budget."""
    runs: dict[int, list[tuple[float, float, float]]] = {b: [] for b in budgets}
    for seed in seeds:
        base = random_problem(60, seed, T_LIMIT_S)
        for _, loss in losses()[1:]:
            p = replace(base, loss=loss)
            ref = _long_best(p)
            got = []
            for b in budgets:
                for g in range(gens):
                    t0, c0 = time.perf_counter(), time.process_time()
                    u = anytime(p, np.random.default_rng(g), 10**9,
                                budget=SearchBudget(max_work=b)).utility
                    got.append((b, u, time.perf_counter() - t0, time.process_time() - c0))
            ref = max(ref, *(u for _, u, _, _ in got))
            for b, u, wall, cpu in got:
                runs[b].append((_pct(ref, u), wall, cpu))
    for b in budgets:
        gap, wall, cpu = (np.array([r[i] for r in runs[b]]) for i in range(3))
        print(f"max_work {b / 1e6:4.1f}M: gap mean {gap.mean():.3f}% max {gap.max():.2f}% "
              f"(> 1%: {int((gap > 1).sum())}/{gap.size}); cpu mean {cpu.mean() * 1e3:.0f} ms "
              f"max {cpu.max() * 1e3:.0f} ms; wall mean {wall.mean() * 1e3:.0f} ms "
              f"max {wall.max() * 1e3:.0f} ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="1 seed, CP-SAT 10 s, no long runs, no 'before' column")
    ap.add_argument("--no-before", action="store_true", help="skip the 'before' column")
    ap.add_argument("--seeds", default=None, help="comma-separated instance seeds (7,8,9)")
    ap.add_argument("--cp-time", type=float, default=None, help="CP-SAT seconds (30)")
    ap.add_argument("--sweep", default=None, metavar="BUDGETS",
                    help="instead: work budgets (e.g. 4e6,6e6,8e6) vs gap and time, seeds 7-16")
    args = ap.parse_args()
    memory.tune()  # the heap as the planner node has it (services.memory)
    if args.sweep:
        print("command: python benchmarks/anytime.py " + " ".join(sys.argv[1:]))
        sweep([int(float(b)) for b in args.sweep.split(",")],
              [int(s) for s in (args.seeds or "7,8,9,10,11,12,13,14,15,16").split(",")])
        return 0
    seeds = [int(s) for s in (args.seeds or ("7" if args.quick else "7,8,9")).split(",")]
    cp_time_s = args.cp_time if args.cp_time is not None else (10.0 if args.quick else 30.0)
    print("command: python benchmarks/anytime.py " + " ".join(sys.argv[1:]))
    print(f"anytime: default work budget {DEFAULT_MAX_WORK:,} units, 1 s wall cap; "
          f"CP-SAT: {cp_time_s:.0f} s, 2 workers")
    if cp_model is None:
        print("CP-SAT column skipped: ortools is not installed "
              "(pip install -e '.[bench]' or pip install ortools)")
    before = None if args.quick or args.no_before else load_before()
    if before is None and not (args.quick or args.no_before):
        print(f"'before' column skipped: git show {BEFORE_COMMIT} failed")
    worst: dict[str, float] = {}
    for k, seed in enumerate(seeds):
        base = random_problem(60, seed, T_LIMIT_S)
        for name, loss in losses():
            row = run_instance(replace(base, loss=loss), cp_time_s, 0 if args.quick else 2,
                               before if k == 0 else None)
            print(report(seed, name, row), flush=True)
            u = row["res"].utility
            best = max(u, row["cp"][0]) if row["cp"] else u
            worst["gap_pct"] = max(worst.get("gap_pct", 0.0), _pct(best, u))
            worst["wall_s"] = max(worst.get("wall_s", 0.0), row["wall_s"])
    print(f"worst: gap to best known {worst['gap_pct']:.2f}% (target <= 1%), "
          f"anytime wall {worst['wall_s']:.2f} s (target <= 1 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
