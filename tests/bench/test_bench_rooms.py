"""End to end: ``eis bench rooms`` on 3 generated rooms (hard loss, eis), locally and on Ray.

The local sweep runs once per module (``local_sweep``): one test checks every CSV row
against that run's summary.json, the room file and the oracle; the Ray test runs the same
sweep as Ray tasks on a local Ray (2 CPUs) and expects the same CSV, wall-time columns aside.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from services.bench import metrics, report, rooms
from services.bench.oracle import oracle_utility
from services.bench.run import Job, run_job
from sim.random_room import generate_room
from sim.scenario import load_scenario

pytestmark = pytest.mark.timeout(400)

ROOT = Path(__file__).resolve().parents[2]
N_ROOMS = 3
ARGS = ["rooms", "--n", str(N_ROOMS), "--workers", "2", "--losses", "hard",
        "--planners", "eis", "--t-limit", "60"]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """(output folder, stdout) of one local ``eis bench rooms`` run."""
    out = tmp_path_factory.mktemp("bench_local")
    proc = subprocess.run([sys.executable, "-m", "services.cli", "bench", *ARGS, "-o", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=360)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out, proc.stdout


def _close(a: str, b: float) -> bool:
    x = float(a)
    return (math.isnan(x) and math.isnan(b)) or x == pytest.approx(b, rel=1e-9, abs=1e-9)


def test_rows_match_summaries_and_rooms(local_sweep: tuple[Path, str]) -> None:
    out, stdout = local_sweep
    rows = report.read_csv(out / "results.csv")
    seeds = list(rooms.BENCH_SEEDS[:N_ROOMS])
    names = [rooms.room_name(s) for s in seeds]
    assert [(r["room"], r["planner"]) for r in rows] == [
        (n, p) for n in names for p in ("eis", "oracle")]
    for row in rows:
        seed = int(row["seed"])
        assert row["room"] == rooms.room_name(seed) and seed in seeds
        scenario = load_scenario(out / "rooms" / f"{row['room']}.toml")
        assert replace(scenario, source="") == generate_room(seed, name=row["room"])
        assert (row["loss"], float(row["t_limit"]), row["status"]) == ("hard", 60.0, "ok")
        assert int(row["true_objects"]) == len(scenario.objects)
        if row["planner"] == "oracle":
            res = oracle_utility(scenario, "hard", 60.0, scenario.planner.k_limit)
            assert _close(row["utility"], res.utility) and _close(row["value"], res.value)
            assert int(row["verified"]) == len(res.order)
            continue
        run = out / "runs" / f"{row['room']}_eis_hard"
        assert (run / "recording.mcap").stat().st_size > 0
        summary = json.loads((run / "summary.json").read_text())
        expected = metrics.score_summary(summary, scenario, "hard", 60.0)
        for key, value in expected.items():
            got = row[key]
            assert (got == value) if isinstance(value, str) else _close(got, value), key
        assert _close(row["total_time_s"], summary["total_time_s"])
        assert int(row["verified"]) + int(row["missed"]) == len(scenario.objects)
        assert int(row["verified"]) <= len(summary["verified"])
        late = float(row["total_time_s"]) >= 60.0
        assert (float(row["utility"]) == 0.0) or not late
        assert float(row["wall_s"]) > 0 and float(row["sim_per_wall"]) > 0
    md = (out / "report.md").read_text()
    for png in ("utility_by_loss.png", "percent_of_oracle.png", "overshoot_hard.png",
                "time_vs_limit.png"):
        assert (out / png).stat().st_size > 0 and png in md
    assert "% oracle" in stdout and "hard" in stdout


@pytest.mark.slow  # CI's 20-minute budget: run with -m slow
def test_ray_gives_the_same_csv(local_sweep: tuple[Path, str], tmp_path: Path) -> None:
    import ray  # in the test extra: this test must run in CI, not skip

    from services.bench import main

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert main.main([*ARGS, "--ray", "auto", "-o", str(tmp_path)]) == 0
    finally:
        ray.shutdown()
    local = report.read_csv(local_sweep[0] / "results.csv")
    remote = report.read_csv(tmp_path / "results.csv")

    def strip(rows: list[dict[str, str]]) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k not in report.WALL_COLUMNS} for r in rows]

    assert strip(remote) == strip(local)


def test_no_ray_import_without_the_flag() -> None:
    code = "import sys, services.bench.main; sys.exit('ray' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def test_ray_auto_starts_a_local_ray_when_none_runs() -> None:
    code = ("import ray; from services.bench import rooms; "
            "assert rooms._ray_init('auto', 1); "
            "assert ray.cluster_resources()['CPU'] == 1; ray.shutdown()")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, timeout=120,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]


def _job(local_sweep: tuple[Path, str], tmp_path: Path, **kw: object) -> Job:
    room = rooms.room_name(rooms.BENCH_SEEDS[0])
    base = {"room": room, "seed": rooms.BENCH_SEEDS[0], "planner": "eis", "loss": "hard",
            "t_limit_s": 60.0, "scenario_path": str(local_sweep[0] / "rooms" / f"{room}.toml"),
            "out_dir": str(tmp_path / "run"), "timeout_s": 600.0}
    return Job(**{**base, **kw})  # type: ignore[arg-type]


def _running(out_dir: Path) -> list[str]:
    """Command lines of live processes that mention out_dir."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            text = cmdline.read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if str(out_dir) in text:
            found.append(text)
    return found


def test_hung_run_is_killed_and_still_a_row(local_sweep: tuple[Path, str], tmp_path: Path
                                             ) -> None:
    row = run_job(_job(local_sweep, tmp_path, timeout_s=4.0))
    assert (row["status"], row["value"], row["utility"]) == ("timeout", 0.0, 0.0)
    assert "killed" in row["error"] and row["missed"] == row["true_objects"]
    assert _running(tmp_path / "run") == []


def test_crashed_run_is_a_row_with_the_reason(local_sweep: tuple[Path, str], tmp_path: Path
                                              ) -> None:
    row = run_job(_job(local_sweep, tmp_path, planner="nosuch"))
    assert (row["status"], row["utility"]) == ("crashed", 0.0)
    assert "exit code 2" in row["error"] and "nosuch" in row["error"]


@pytest.mark.slow  # CI's 20-minute budget: run with -m slow
def test_a_run_with_a_random_kill_ends_as_the_undisturbed_one(local_sweep: tuple[Path, str],
                                                              tmp_path: Path) -> None:
    """--kill-random: the room's seed picks the service and the moment; eis up restarts it
    and the lockstep mission scores as the same room's undisturbed run."""
    from services.bench.run import kill_plan

    job = _job(local_sweep, tmp_path, kill_random=True)
    row = run_job(job)
    undisturbed = next(r for r in report.read_csv(local_sweep[0] / "results.csv")
                       if r["room"] == job.room and r["planner"] == "eis")
    assert row["status"] == "ok", row["error"]
    assert row["killed"] == kill_plan(job.seed).service and row["kill_at"]
    assert row["restarts"] == 1 and not math.isnan(row["serving_after_s"])  # it came back
    for key in ("verified", "total_time_s", "utility", "ghosts", "stop_reason"):
        assert str(row[key]) == undisturbed[key] or _close(undisturbed[key], row[key]), key
