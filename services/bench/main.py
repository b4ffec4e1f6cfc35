"""``eis bench rooms``: whole missions on generated rooms against the greedy and oracle baselines.

    eis bench rooms --n 50 [--seed0 S | --seeds S1,S2,...] [--losses none,soft,hard] [--t-limit 60]
                    [--planners eis,greedy] [--workers W] [--ray auto|ADDRESS]
                    [--run-timeout-s 900] [--kill-random] -o DIR

Writes ``DIR/rooms/<name>.toml`` (the generated rooms), ``DIR/runs/<room>_<planner>_<loss>/``
(each mission's recording.mcap, summary.json, bench.log), ``DIR/results.csv`` (one row per
run, oracle included; definitions in :mod:`services.bench.metrics`), ``DIR/report.md`` with
its PNG plots, and prints the final table. Ray is imported only with ``--ray``.
``--kill-random`` kills -9 one of mapper, perception, planner, recorder once per run, drawn
with the moment from the room's seed (``services.bench.run.kill_plan``); the rows and a
table of kills say what was killed when, the restarts and when it served again.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
import time
from pathlib import Path

from services.bench import report, rooms

PLANNERS = ("eis", "greedy")


def _csv_list(choices: tuple[str, ...]) -> object:
    def parse(text: str) -> list[str]:
        items = [s.strip() for s in text.split(",") if s.strip()]
        bad = [s for s in items if s not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(f"choose from {','.join(choices)}; got {text!r}")
        return list(dict.fromkeys(items))

    return parse


def _seed_list(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds are integers, got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError("no seeds given")
    return list(dict.fromkeys(seeds))


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The flags of ``eis bench``."""
    p = argparse.ArgumentParser(prog="eis bench", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("rooms", help="missions on generated rooms vs greedy and the oracle")
    r.add_argument("--n", type=int, default=50, help="number of rooms (first n seeds)")
    r.add_argument("--seed0", type=int, default=None,
                   help="use seeds S, S+1, ... instead of the committed BENCH_SEEDS")
    r.add_argument("--seeds", type=_seed_list, default=None,
                   help="exactly these seeds (e.g. 1016,1035: re-run rooms of a sweep)")
    r.add_argument("--losses", type=_csv_list(report.LOSSES), default=list(report.LOSSES))
    r.add_argument("--t-limit", type=float, default=60.0, help="deadline t_limit in s")
    r.add_argument("--planners", type=_csv_list(PLANNERS), default=list(PLANNERS))
    r.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="missions at a time locally")
    r.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="run each mission as a Ray task on this cluster instead")
    r.add_argument("--run-timeout-s", type=float, default=900.0,
                   help="wall-time budget of one mission; then it is killed (status timeout)")
    r.add_argument("--kill-random", action="store_true",
                   help="kill -9 one of mapper, perception, planner, recorder once per run, "
                        "which and when drawn from the room's seed (eis up restarts it)")
    r.add_argument("-o", "--out", type=Path, required=True, help="output folder")
    return p.parse_args(argv)


def _progress(total: int) -> object:
    from tqdm import tqdm

    return tqdm(total=total, desc="missions", unit="run", file=sys.stderr, dynamic_ncols=True)


def run_rooms(args: argparse.Namespace, command: str) -> int:
    """The whole sweep: rooms, oracle rows, missions, results.csv, report.md, table."""
    t0_s = time.perf_counter()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    seeds = args.seeds if args.seeds else rooms.sweep_seeds(args.n, args.seed0)
    sweep = rooms.make_rooms(seeds, out)
    jobs = rooms.make_jobs(sweep, args.planners, args.losses, args.t_limit, out,
                           args.run_timeout_s)
    if args.kill_random:
        jobs = [dataclasses.replace(j, kill_random=True) for j in jobs]
    rows = rooms.oracle_rows(sweep, args.losses, args.t_limit)
    bar = _progress(len(jobs))

    def done(row: dict) -> None:
        bar.set_postfix_str(f"{row['room']} {row['planner']} {row['loss']}: {row['status']}")
        bar.update(1)

    try:
        if args.ray:
            rows += rooms.run_ray(jobs, args.ray, done, num_cpus=args.workers)
        else:
            rows += rooms.run_local(jobs, args.workers, done)
    finally:
        bar.close()
    rows = rooms.sort_rows(rows, sweep)
    report.write_csv(rows, out / "results.csv")
    wall_s = time.perf_counter() - t0_s
    md = report.write_report(rows, out, command, wall_s)
    print(report.format_table(report.table(rows)))
    if args.kill_random or any(int(r.get("restarts") or 0) for r in rows):
        print(report.format_kills(rows))
    print(f"{len(jobs)} missions + {len(rows) - len(jobs)} oracle rows in {wall_s:.0f} s wall;"
          f" wrote {out / 'results.csv'}, {md}")
    return 0


def main(argv: list[str]) -> int:
    """Entry point of ``eis bench``."""
    return run_rooms(parse_args(argv), "eis bench " + shlex.join(argv))
