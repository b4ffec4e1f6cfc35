"""One mission of a sweep: an ``eis up`` subprocess on one room, scored into one CSV row.

The subprocess (``python -m services.cli up ... --clock lockstep --port 0 --quiet``) runs
every service over Zenoh and records to MCAP in the run's folder; its output goes to
``bench.log`` there. A run that exits non-zero, writes no summary.json, or outlives its
wall-time budget (its process group and every descendant are then killed) is still a row,
with status ``crashed`` or ``timeout`` and the reason in ``error``.
Wall time is measured here only (``wall_s``, ``sim_per_wall``), never used in scoring.

With ``kill_random`` (``eis bench rooms --kill-random``) one service of :data:`KILLABLE` is
killed with SIGKILL once per run, at a point of the mission; both are drawn from the room's
seed (:func:`kill_plan`, its own ``random.Random``), so a sweep kills the same way every time
and the same seeds without the flag are the undisturbed baseline. ``eis up`` restarts the
service (its Supervisor) and the row says what was killed when (``killed``, ``kill_at``), how
many restarts the run had (``restarts``, counted from ``bench.log`` with or without kills)
and the wall time from the kill until the new process served again (``serving_after_s``:
its "recovered from" log line).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from services.bench import metrics
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
KILL_GRACE_S = 15.0
KILLABLE = ("mapper", "perception", "planner", "recorder")  # what eis up restarts
KILL_MAX_ACTION = 5  # the kill comes while robot command #1..#5 runs (or at the go-home plan)
_RESTART = re.compile(r"up: (\w+) exited \(code (-?\d+)\): restart \d+ of \d+")
_RUNNING = re.compile(r"\[mission\] robot: (\w+) #(\d+) running")
_LIVE: set[subprocess.Popen[bytes]] = set()
_LIVE_LOCK = threading.Lock()


@dataclass(frozen=True)
class Job:
    """One (room, planner, loss) mission."""

    room: str
    seed: int
    planner: str
    loss: str
    t_limit_s: float
    scenario_path: str
    out_dir: str
    timeout_s: float
    kill_random: bool = False  # kill -9 one service once (kill_plan)

    @property
    def key(self) -> str:
        """The run's folder name: ``<room>_<planner>_<loss>``."""
        return f"{self.room}_{self.planner}_{self.loss}"


@dataclass(frozen=True)
class KillPlan:
    """Which service a run kills, and when: while robot command ``#action`` runs, or at the
    go-home plan if the mission gets there first (a short mission is killed too)."""

    service: str
    action: int


def kill_plan(seed: int) -> KillPlan:
    """The kill of every run on the room of ``seed``: a function of the seed alone."""
    rng = random.Random(f"eis-bench-kill:{seed}")
    return KillPlan(rng.choice(KILLABLE), rng.randint(1, KILL_MAX_ACTION))


@dataclass
class KillReport:
    """What a run's kill did: the ``killed``, ``kill_at``, ``restarts`` and
    ``serving_after_s`` columns."""

    killed: str = ""
    kill_at: str = ""
    restarts: int = 0
    serving_after_s: float = math.nan
    _killed_at_s: float | None = field(default=None, repr=False)

    def columns(self) -> dict[str, Any]:
        return {"killed": self.killed, "kill_at": self.kill_at, "restarts": self.restarts,
                "serving_after_s": self.serving_after_s}


def kill_moment(plan: KillPlan, line: str) -> str:
    """The point a progress line of ``eis up`` is, if the plan kills there ("")."""
    running = _RUNNING.search(line)
    if running and int(running.group(2)) >= plan.action:
        return f"{running.group(1)} #{running.group(2)}"
    if "[mission] plan #" in line and "(go home)" in line:
        return "go-home plan #" + line.split("plan #", 1)[1].split(":", 1)[0]
    return ""


def mission_argv(job: Job) -> list[str]:
    """The ``eis up`` command line of a job (with a kill, the services' logs too: the
    restarted one says when it serves again)."""
    argv = [sys.executable, "-m", "services.cli", "up", "--scenario", job.scenario_path,
            "--loss", job.loss, "--t-limit", str(job.t_limit_s), "--planner", job.planner]
    quiet = [] if job.kill_random else ["--quiet"]
    return argv + ["--clock", "lockstep", "--port", "0", *quiet, "--out", job.out_dir]


def _stat(pid: int | str) -> tuple[int, int] | None:
    """(parent pid, start time in clock ticks) of a live process, from /proc."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(fields[1]), int(fields[19])


def _descendants(pid: int) -> list[tuple[int, int]]:
    """(pid, start ticks) of every live descendant of pid (Linux /proc)."""
    children: dict[int, list[tuple[int, int]]] = {}
    for entry in Path("/proc").glob("[0-9]*"):
        st = _stat(entry.name)
        if st is not None:
            children.setdefault(st[0], []).append((int(entry.name), st[1]))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child[0])
    return out


def _kill_tree(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM the run's process group (eis up stops its services), then SIGKILL survivors.

    Survivors are the descendants seen before the SIGTERM that still run with the same start
    time (so a recycled pid is never signalled).
    """
    tree = _descendants(proc.pid)
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(KILL_GRACE_S)
    except (ProcessLookupError, PermissionError, subprocess.TimeoutExpired):
        pass
    proc.kill()  # a no-op once it has been reaped
    for pid, start in tree:
        st = _stat(pid)
        if st is not None and st[1] == start:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
    proc.wait()


def kill_all() -> None:
    """Kill every mission still running in this process (an interrupted sweep)."""
    with _LIVE_LOCK:
        live = list(_LIVE)
    for proc in live:
        _kill_tree(proc)


def _log_tail(log: Path, n_lines: int = 3) -> str:
    lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    return " | ".join(lines[-n_lines:])[-400:]


def service_pid(root: int, name: str) -> int | None:
    """The pid of ``eis service NAME`` among the descendants of ``root`` (None: not running).
    A service forked by ``eis up`` shows its command line as one string (``setproctitle``)."""
    for pid, _ in _descendants(root):
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").split()
        except OSError:
            continue
        if b"service" in argv and name.encode() in argv:
            return pid
    return None


def _follow_log(proc: subprocess.Popen[bytes], log: IO[bytes], plan: KillPlan | None,
                report: KillReport) -> None:
    """Copy the mission's output to ``bench.log``; with ``plan``, kill its service at the
    planned point and note when the restarted one serves again."""
    assert proc.stdout is not None
    for raw in proc.stdout:
        log.write(raw)
        if plan is None:
            continue
        line = raw.decode(errors="replace")
        if not report.killed and (moment := kill_moment(plan, line)):
            pid = service_pid(proc.pid, plan.service)
            if pid is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
                report.killed, report.kill_at = plan.service, moment
                report._killed_at_s = time.perf_counter()
        elif report._killed_at_s is not None and f"{plan.service} recovered from" in line:
            report.serving_after_s = time.perf_counter() - report._killed_at_s
            report._killed_at_s = None
    log.flush()


def count_restarts(log: Path) -> int:
    """How many restarts ``eis up``'s Supervisor logged in a run's ``bench.log``."""
    try:
        return len(_RESTART.findall(log.read_text(errors="replace")))
    except OSError:
        return 0


def execute(job: Job, report: KillReport | None = None) -> tuple[str, str, float]:
    """Run the mission; (status, error, wall_s). ``report`` gets its kill (``kill_random``)
    and the restarts."""
    report = report if report is not None else KillReport()
    plan = kill_plan(job.seed) if job.kill_random else None
    out = Path(job.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "bench.log"
    t0_s = time.perf_counter()
    with log.open("wb") as f:
        proc = subprocess.Popen(mission_argv(job), stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=ROOT,
                                start_new_session=True)
        follower = threading.Thread(target=_follow_log, args=(proc, f, plan, report),
                                    name=f"log-{job.key}", daemon=True)
        follower.start()
        with _LIVE_LOCK:
            _LIVE.add(proc)
        try:
            code = proc.wait(job.timeout_s)
        except subprocess.TimeoutExpired:
            _kill_tree(proc)
            wall_s = time.perf_counter() - t0_s
            return "timeout", f"no summary after {job.timeout_s:.0f} s wall: killed", wall_s
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(proc)
            follower.join(KILL_GRACE_S)  # the pipe closes when the mission's processes end
            report.restarts = count_restarts(log)
            if plan is not None and not report.killed:
                report.kill_at = f"not reached ({plan.service} at command #{plan.action})"
    wall_s = time.perf_counter() - t0_s
    if code != 0:
        return "crashed", f"exit code {code}: {_log_tail(log)}", wall_s
    if not (out / "summary.json").is_file():
        return "crashed", f"exit code 0 but no summary.json: {_log_tail(log)}", wall_s
    return "ok", "", wall_s


def make_row(job: Job, scores: dict[str, Any], wall_s: float, status: str, error: str,
             kill: KillReport | None = None) -> dict[str, Any]:
    """A results.csv row from a job, its scores and how it ran."""
    sim_s = scores["total_time_s"]
    return {
        "room": job.room, "seed": job.seed, "planner": job.planner, "loss": job.loss,
        "t_limit": job.t_limit_s, **scores, "wall_s": wall_s,
        "sim_per_wall": sim_s / wall_s if wall_s > 0 and not math.isnan(sim_s) else math.nan,
        "status": status, "error": error, **(kill or KillReport()).columns(),
    }


def crashed_row(job: Job, error: str, wall_s: float = math.nan) -> dict[str, Any]:
    """The row of a job that could not be run or scored at all."""
    scores = metrics.failed_scores(load_scenario(job.scenario_path))
    return make_row(job, scores, wall_s, "crashed", error[:400])


def run_job(job: Job) -> dict[str, Any]:
    """Run one mission and return its results.csv row (see services.bench.metrics)."""
    scenario = load_scenario(job.scenario_path)
    kill = KillReport()
    status, error, wall_s = execute(job, kill)
    scores = metrics.failed_scores(scenario)
    if status == "ok":
        try:
            summary = json.loads((Path(job.out_dir) / "summary.json").read_text())
            scores = metrics.score_summary(summary, scenario, job.loss, job.t_limit_s)
        except Exception as exc:  # noqa: BLE001 - a bad summary is a crashed row
            scores = metrics.failed_scores(scenario)
            status, error = "crashed", f"unscorable summary.json: {exc!r}"[:400]
    return make_row(job, scores, wall_s, status, error, kill)
