"""Start-up, shutdown and fixed overhead, for this checkout and (optionally) a baseline one,
measured in one run, side by side with their ratios:

1. imports: each service's node module (and the launcher, hub and replay) imported in a
   fresh ``python -X importtime``: the import's own time and the process's CPU time;
2. replay: ``eis replay GOLDEN --service S --check`` of each golden recording
   (``recordings/paper_fig10_*.mcap``), process start-up included: wall and CPU time, and
   the recording's sim time (its /clock span) per wall second;
3. up: the whole ``eis up --quiet --port 0 --loss L --t-limit 60 --out DIR`` (recorder on)
   per loss: wall, CPU, sim time per wall second, start-up (launch to the first recorded
   message), mission (to /summary), stop and summary files (/summary to exit), outcome.

    python benchmarks/startup.py                                   # this checkout
    git worktree add /tmp/eis-base HEAD                            # the code before a change
    python benchmarks/startup.py --baseline /tmp/eis-base          # both, interleaved
    python benchmarks/startup.py --baseline /tmp/eis-base --parts imports replay --repeat 3

Every figure is a child ``python -m services.cli ...`` (or ``-c``) run with the checkout as
working directory, so it imports that checkout's ``services`` (sys.path comes before the
venv's editable install). CPU is user + sys of the child and its children (getrusage):
on a loaded machine it varies less than wall time. Each figure is the minimum over
``--repeat`` runs; the runs of the two checkouts alternate, so both see the same load. The
machine's speed at the start, around each loss's runs and at the end is printed as the time
of a fixed Python loop (``machine_loop_s``): on a shared VM it varies by 2x or more.
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ("none", "soft", "hard")
REPLAYED = ("mapper", "perception", "planner")
MODULES = {  # what each process imports before it does anything
    "mapper": "services.mapper.node",
    "perception": "services.perception.node",
    "planner": "services.planner.node",
    "recorder": "services.recorder.node",
    "robot_io": "services.robot_io.node",
    "hub": "services.launch.hub",
    "eis up": "services.launch.up,services.mission.load",  # up.main's mission check
    "eis replay": "services.replay.main",
}


@dataclass(frozen=True)
class Run:
    """One child process: its wall and CPU seconds, exit code and output."""

    wall_s: float
    cpu_s: float
    code: int
    stdout: str
    stderr: str


def run(argv: list[str], cwd: Path, timeout_s: float = 1800.0) -> Run:
    """Run ``argv`` in ``cwd``; CPU is what it and its children used (getrusage)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout_s)
    wall_s = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Run(wall_s, cpu_s, done.returncode, done.stdout, done.stderr)


def import_time(tree: Path, modules: str) -> tuple[float, float]:
    """(seconds the imports of ``modules`` (comma-separated) take by -X importtime, the
    process's CPU seconds)."""
    r = run([sys.executable, "-X", "importtime", "-c", f"import {modules}"], tree)
    if r.code:
        raise RuntimeError(f"import {modules} failed in {tree}:\n{r.stderr[-2000:]}")
    rows = re.findall(r"import time:\s+\d+ \|\s+(\d+) \| (\S+)$", r.stderr, re.M)
    cumulative_us = sum(int(us) for us, name in rows if name in modules.split(","))
    return cumulative_us / 1e6, r.cpu_s


def sim_span_s(recording: Path) -> float:
    """Sim seconds a recording covers: its first to last /clock stamp."""
    from services.bus import codec, stamps
    from services.bus.mcap_io import read_recording

    stamps_s = [stamps.to_ns(codec.decode(r.payload, r.topic.type).clock) / 1e9
                for r in read_recording(recording, topics=["/clock"])]
    return max(stamps_s) - min(stamps_s)


def replay(tree: Path, recording: Path, service: str) -> Run:
    """``eis replay --check`` of one service; its check must pass."""
    r = run([sys.executable, "-m", "services.cli", "replay", str(recording), "--service",
             service, "--check"], tree)
    if r.code:
        raise RuntimeError(f"replay --check of {service} on {recording.name} failed in "
                           f"{tree}:\n{r.stdout[-2000:]}{r.stderr[-2000:]}")
    return r


@dataclass(frozen=True)
class Mission:
    """One whole ``eis up``: times and outcome."""

    wall_s: float
    cpu_s: float
    sim_s: float
    startup_s: float  # launch to the first recorded message
    mission_s: float  # first recorded message to /summary
    tail_s: float  # /summary to exit: stop and summary files
    outcome: str


def up(tree: Path, loss: str, out: Path) -> Mission:
    """One ``eis up`` of paper_fig10 with ``loss`` (t_limit 60 s, lockstep, recorder on)."""
    from services.bus.mcap_io import read_recording

    launched_ns = time.time_ns()
    r = run([sys.executable, "-m", "services.cli", "up", "--quiet", "--port", "0", "--loss",
             loss, "--t-limit", "60", "--clock", "lockstep", "--out", str(out)], tree)
    exited_ns = launched_ns + int(r.wall_s * 1e9)
    if r.code:
        raise RuntimeError(f"eis up --loss {loss} failed in {tree}:\n{r.stderr[-3000:]}")
    summary = json.loads((out / "summary.json").read_text())
    first_ns = summary_ns = None
    for rec in read_recording(out / "recording.mcap"):
        first_ns = rec.log_time_ns if first_ns is None else first_ns
        if rec.topic.name == "/summary":
            summary_ns = rec.log_time_ns
    assert first_ns is not None and summary_ns is not None, "no /summary recorded"
    verified = ",".join(sorted(c["class"] for c in summary["verified"])) or "-"
    candidates = ",".join(sorted(c["class"] for c in summary["candidates"])) or "-"
    return Mission(r.wall_s, r.cpu_s, float(summary["total_time_s"]),
                   (first_ns - launched_ns) / 1e9, (summary_ns - first_ns) / 1e9,
                   (exited_ns - summary_ns) / 1e9,
                   f"verified {verified} candidates {candidates} "
                   f"unknown {summary['unknown_area_m2']:.2f} m2")


LOOP = ("import time\nt = time.perf_counter()\ns = 0\n"
        "for i in range(3_000_000):\n    s += i * i % 7\nprint(time.perf_counter() - t)")


def machine_loop_s() -> float:
    """Seconds a fixed pure-Python loop (3 M iterations) takes in a fresh interpreter: the
    machine's speed at that moment. A shared VM's varies (here 0.26-0.95 s within a day),
    and whole runs with it, so each figure is printed beside the loop time around it."""
    done = subprocess.run([sys.executable, "-c", LOOP], capture_output=True, text=True,
                          check=True)
    return float(done.stdout)


def _cell(values: list[float], fmt: str) -> str:
    return format(min(values), fmt) if values else "-"


def _ratio(base: list[float], new: list[float]) -> str:
    return f"{min(base) / min(new):5.2f}x" if base and new and min(new) > 0 else "     -"


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--baseline", type=Path, default=None,
                   help="a checkout of the code before (e.g. git worktree add DIR HEAD)")
    p.add_argument("--parts", nargs="+", default=["imports", "replay", "up"],
                   choices=["imports", "replay", "up"])
    p.add_argument("--repeat", type=int, default=2, help="runs per figure (the min is shown)")
    p.add_argument("--up-repeat", type=int, default=1, help="runs per loss of eis up")
    p.add_argument("--losses", nargs="+", default=list(GOLDEN), choices=GOLDEN)
    args = p.parse_args(argv)
    sys.stdout.reconfigure(line_buffering=True)  # type: ignore[union-attr]  # progress
    trees = {"new": ROOT} | ({"base": args.baseline.resolve()} if args.baseline else {})
    names = list(trees)
    print(f"checkouts: {', '.join(f'{k} = {v}' for k, v in trees.items())}; figures are the "
          f"min of {args.repeat} runs (eis up: {args.up_repeat}); ratio = base / new")
    head = "".join(f"{n:>10s}" for n in names) + ("     ratio" if len(names) > 1 else "")
    print(f"machine: a fixed Python loop takes {machine_loop_s():.3f} s (lower is faster; "
          "compare figures taken at similar loop times)")

    def row(label: str, series: dict[str, list[float]], fmt: str) -> str:
        cells = "".join(f"{_cell(series[n], fmt):>10s}" for n in names)
        ratio = f"    {_ratio(series['base'], series['new'])}" if len(names) > 1 else ""
        return f"{label:34s}{cells}{ratio}"

    if "imports" in args.parts:
        own: dict[str, dict[str, list[float]]] = {m: {n: [] for n in names} for m in MODULES}
        cpu: dict[str, dict[str, list[float]]] = {m: {n: [] for n in names} for m in MODULES}
        for _ in range(args.repeat):
            for label, module in MODULES.items():
                for n in names:
                    s, c = import_time(trees[n], module)
                    own[label][n].append(s)
                    cpu[label][n].append(c)
        print("\n1. imports (s): -X importtime of the node module / CPU of that process")
        print(f"{'':34s}{head}")
        for label in MODULES:
            print(row(f"{label} import", own[label], "10.2f"))
            print(row(f"{label} process CPU", cpu[label], "10.2f"))

    if "replay" in args.parts:
        print("\n2. eis replay --check (s, process start-up included); x = sim s per wall s")
        print(f"{'':34s}{head}")
        for loss in GOLDEN:
            recording = ROOT / "recordings" / f"paper_fig10_{loss}.mcap"
            sim_s = sim_span_s(recording)
            for service in REPLAYED:
                wall = {n: [] for n in names}
                cpu_s = {n: [] for n in names}
                for _ in range(args.repeat):
                    for n in names:
                        r = replay(trees[n], recording, service)
                        wall[n].append(r.wall_s)
                        cpu_s[n].append(r.cpu_s)
                label = f"{loss} {service} ({sim_s:.1f} sim s)"
                print(row(f"{label} wall", wall, "10.2f"))
                print(row(f"{'':{len(label)}s} CPU", cpu_s, "10.2f"))
                speed = "  ".join(f"{n} {sim_s / min(wall[n]):5.1f}x wall "
                                  f"{sim_s / min(cpu_s[n]):5.1f}x CPU" for n in names)
                print(f"{'':34s}{speed}")

    if "up" in args.parts:
        print("\n3. eis up, paper_fig10, t_limit 60 s, lockstep, recording on (s)")
        with tempfile.TemporaryDirectory() as tmp:
            for loss in args.losses:
                runs: dict[str, list[Mission]] = {n: [] for n in names}
                loop_before_s = machine_loop_s()
                for k in range(args.up_repeat):
                    for n in names:
                        runs[n].append(up(trees[n], loss, Path(tmp) / f"{n}_{loss}_{k}"))
                print(f"loss {loss} (machine loop {loop_before_s:.3f} s before, "
                      f"{machine_loop_s():.3f} s after)")
                print(f"{'':34s}{head}")
                for field in ("wall_s", "cpu_s", "sim_s", "startup_s", "mission_s", "tail_s"):
                    print(row(f"  {field}", {n: [getattr(m, field) for m in runs[n]]
                                             for n in names}, "10.2f"))
                for n in names:
                    best = min(runs[n], key=lambda m: m.wall_s)
                    print(f"  {n}: {best.sim_s / best.wall_s:.2f}x real time whole, "
                          f"{best.sim_s / best.mission_s:.2f}x mission phase; "
                          f"{best.outcome}")
    print(f"\nmachine: the loop takes {machine_loop_s():.3f} s at the end")
    extra = f" --baseline {args.baseline}" if args.baseline else ""
    print(f"\nreproduce: python benchmarks/startup.py{extra} --parts {' '.join(args.parts)} "
          f"--repeat {args.repeat} --up-repeat {args.up_repeat} --losses {' '.join(args.losses)}")
    return 0


if __name__ == "__main__":
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]
    sys.path.insert(0, str(ROOT))
    sys.exit(main(sys.argv[1:]))
