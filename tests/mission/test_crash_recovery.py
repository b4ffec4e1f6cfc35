"""kill -9 of a service mid-mission: eis up restarts it, it rebuilds its state from the
mission's log (services.bus.mission_log), and the mission ends as the undisturbed one did:
the same verified objects, candidates and decision of every plan, at the same sim time."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.bench.run import service_pid
from tests.mission.conftest import T_LIMIT_S

ROOT = Path(__file__).resolve().parents[2]
POINTS = {"early": "plan #1", "middle": "plan #2", "late": "plan #4"}  # eis up's progress


def _kill_service(root: int, name: str) -> bool:
    pid = service_pid(root, name)
    if pid is not None:
        os.kill(pid, signal.SIGKILL)
    return pid is not None


def _decisions(summary: dict) -> tuple:
    return (round(summary["total_time_s"], 6), [v["id"] for v in summary["verified"]],
            [c["id"] for c in summary["candidates"]], summary["stop_reason"],
            [(p["next_action"], p["groups"]) for p in summary["plans"]])


@pytest.mark.slow
@pytest.mark.parametrize("point", list(POINTS))
@pytest.mark.parametrize("service", ["mapper", "perception", "planner"])
def test_a_killed_service_comes_back_and_the_mission_ends_the_same(
        missions: dict, tmp_path: Path, service: str, point: str) -> None:
    _, undisturbed = missions["none"]
    cmd = [sys.executable, "-m", "services.cli", "up", "--port", "0", "--loss", "none",
           "--t-limit", str(T_LIMIT_S), "--clock", "lockstep", "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT)
    killed, lines, killed_at = False, [], 0.0
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line)
        if not killed and POINTS[point] in line:
            killed, killed_at = _kill_service(proc.pid, service), time.monotonic()
        elif killed_at and f"{service} recovered from" in line:
            print(f"{service} killed at {point}: serving again after "
                  f"{time.monotonic() - killed_at:.1f} s wall")  # shown with pytest -s
            killed_at = 0.0
    assert proc.wait(timeout=600) == 0, "".join(lines[-60:])
    assert killed, f"{service} was not found to kill"
    text = "".join(lines)
    assert f"{service} exited (code -9): restart 1 of 3" in text
    assert f"{service} recovered from" in text
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert _decisions(summary) == _decisions(undisturbed)
