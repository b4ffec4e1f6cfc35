"""Planner benchmark: planning time for paper_fig7b, order-search scaling, anytime gap.

Reproduce:  python benchmarks/planner.py            (about a minute on 2 cores)
            python benchmarks/planner.py --quick    (fewer repetitions)
Prints: paper_fig7b planning time (cold = empty look-up tables, warm = tables kept across
replans as the planner node does; median and minimum of 21 plans; the paper reports ~900
ms), brute force vs exact DP at 6, 8 and 10 groups (same instances, ratio), exact DP at 16
groups, and eq. (1) solve times for 24 viewpoints. The anytime search at 60 groups (budget,
gap to CP-SAT, bound) is benchmarked in benchmarks/anytime.py.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from startup import machine_loop_s  # noqa: E402  (benchmarks/ is sys.path[0] here)

from services import memory  # noqa: E402
from services.planner.core import (  # noqa: E402
    AnalyticRecognitionModel,
    OrderProblem,
    VerificationTables,
    brute_force,
    combine_belief,
    exact_dp,
    loss_l2,
    loss_l3,
    make_eq1_problem,
    plan_observations,
    solve_bnb,
    uniform_belief,
)
from services.planner.core.lookup import free_space_pattern  # noqa: E402
from services.planner.offline import setup_from_scenario  # noqa: E402


def _timed(fn, reps: int) -> tuple[float, object]:
    median, _, out = _timed_spread(fn, reps)
    return median, out


def _timed_spread(fn, reps: int) -> tuple[float, float, object]:
    """(median, minimum, last result) of ``reps`` timed calls."""
    out, times = None, []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), out


def random_problem(n: int, seed: int, t_limit_s: float) -> OrderProblem:
    rng = np.random.default_rng(seed)
    side = 4.0 * np.sqrt(n)
    pts = rng.uniform(0, side, (n, 2))
    s = rng.uniform(0, side, 2)

    def d(a, b):
        return np.linalg.norm(a[:, None] - b[None], axis=-1) / 0.25

    return OrderProblem(rng.uniform(10, 100, n), rng.uniform(5, 30, n), d(s[None], pts)[0],
                        d(pts, s[None])[:, 0], d(pts, pts), 0.0, 0.0,
                        loss_l2(t_limit_s, 0.01))


FIG7B_REPS = 21  # plans a figure is the median of (about 10 ms each: a VM's steal shows)


def bench_fig7b(reps: int) -> None:
    """Cold (fresh tables) and warm plans, median and minimum of ``reps`` each."""
    setup = setup_from_scenario("paper_fig7b")
    for name, loss in (("L2", loss_l2(setup.t_limit_s, setup.k_limit)),
                       ("L3", loss_l3(setup.t_limit_s))):
        cold, cold_min, plan = _timed_spread(lambda loss=loss: plan_observations(
            setup.state, setup.params, loss, setup.travel_time_fn, setup.p_recog_by_bin,
            VerificationTables()), reps)
        tables = VerificationTables()
        plan_observations(setup.state, setup.params, loss, setup.travel_time_fn,
                          setup.p_recog_by_bin, tables)
        warm, warm_min, _ = _timed_spread(lambda loss=loss, tables=tables: plan_observations(
            setup.state, setup.params, loss, setup.travel_time_fn, setup.p_recog_by_bin,
            tables), reps)
        print(f"paper_fig7b {name}: cold {cold * 1e3:5.1f} ms (min {cold_min * 1e3:4.1f}), "
              f"warm {warm * 1e3:4.1f} ms (min {warm_min * 1e3:4.1f}) (paper ~900 ms; floor "
              f"50 ms, goal 5 ms; median of {reps}); plan {plan.group_ids}")


def bench_search(reps: int) -> None:
    for n in (6, 8, 10):
        bf_t, dp_t, ok = [], [], True
        for seed in range(2 if n == 10 else reps):
            prob = random_problem(n, seed, 60.0 * n / 2)
            t0 = time.perf_counter()
            a = brute_force(prob)
            t1 = time.perf_counter()
            b = exact_dp(prob)
            t2 = time.perf_counter()
            bf_t.append(t1 - t0)
            dp_t.append(t2 - t1)
            ok &= abs(a.utility - b.utility) <= 1e-6 * max(1.0, abs(a.utility))
        bf, dp = statistics.median(bf_t), statistics.median(dp_t)
        print(f"{n:2d} groups: brute force {bf * 1e3:9.1f} ms, exact DP {dp * 1e3:6.2f} ms, "
              f"ratio {bf / dp:8.0f}x, same optimum: {ok}")
    dp16, r16 = _timed(lambda: exact_dp(random_problem(16, 1, 480.0)), max(1, reps // 2))
    print(f"16 groups: exact DP {dp16 * 1e3:.0f} ms (target <= 1000 ms), U={r16.utility:.2f}")


def bench_eq1(reps: int) -> None:
    model = AnalyticRecognitionModel()
    off, c_vv = free_space_pattern(3.0, 0.25)
    by_bin = model(off, np.zeros(2))
    for name, b in (("uniform belief", uniform_belief()), ("face-on bin", np.eye(8)[0]),
                    ("oblique bin", np.eye(8)[1])):
        p = combine_belief(by_bin, b)
        prob = make_eq1_problem(p, c_vv, c_vv[16], c_vv[:, 16], 0.0, 3.0)
        t, sol = _timed(lambda prob=prob: solve_bnb(prob), reps)
        print(f"eq. (1), 24 viewpoints, {name:<14}: {t * 1e3:6.2f} ms, "
              f"t*={sol.expected_time_s:.4f} s, certified gap {sol.gap_s:.1e} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--glibc-defaults", action="store_true",
                    help="leave glibc's heap thresholds as they are (services.memory)")
    args = ap.parse_args()
    reps = 3 if args.quick else 7
    tuned = not args.glibc_defaults and memory.tune()
    print("command: python benchmarks/planner.py" + (" --quick" if args.quick else "")
          + (" --glibc-defaults" if args.glibc_defaults else ""))
    print("heap: " + ("tuned as in the planner node (services.memory)" if tuned
                      else "glibc's default thresholds"))
    print(f"machine: a fixed Python loop takes {machine_loop_s():.3f} s (startup.py's; lower "
          "is faster: compare figures taken at similar loop times)")
    bench_fig7b(FIG7B_REPS)
    bench_eq1(reps)
    bench_search(reps)
    print("anytime at 60 groups: python benchmarks/anytime.py")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
