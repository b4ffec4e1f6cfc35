"""`eis up`: a service that dies stops the stack, and the launcher names it and its last
log lines (exit 1); the launcher and compose start the same services."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from services.bus.schema import SERVICES
from services.launch.up import parse_args, service_argv
from services.mission.load import MISSION_DIR


def test_a_dying_service_stops_the_stack(tmp_path: Path) -> None:
    # a good mission (the launcher checks it first: a bad one is exit 2) in a broken world,
    # which only the simulator (robot_io) reads
    bad = tmp_path / "broken.toml"
    bad.write_text(f"name = 'broken'\nmission = '{MISSION_DIR / 'paper_fig10.toml'}'\n"
                   "[room]\noutline_m = [[0, 0], [1, 0]]\n")
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "up", "--port", "0", "--quiet",
         "--scenario", str(bad), "--out", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=120,
    )
    assert out.returncode == 1
    assert "failed (exit code 1)" in out.stderr
    assert "last log lines of" in out.stderr and "cannot start" in out.stderr
    named = [s for s in SERVICES if f"service '{s}' failed" in out.stderr]
    assert len(named) == 1, out.stderr
    assert not (tmp_path / "run" / "summary.json").exists()  # no pretend summary
    failure = json.loads((tmp_path / "run" / "failure.json").read_text())
    assert failure["service"] in SERVICES and failure["exit_code"] == 1
    assert failure["stop_reason"].startswith(failure["service"])
    assert time.monotonic() - t0 < 60


def test_every_service_gets_a_command(tmp_path: Path) -> None:
    args = parse_args(["--loss", "soft", "--t-limit", "60", "--seed", "3"])
    argvs = {name: service_argv(name, args, tmp_path) for name in SERVICES}
    assert all(argv[:2] == ["service", name] for name, argv in argvs.items())
    assert "--metadata" in argvs["recorder"]
    assert argvs["planner"][argvs["planner"].index("--loss") + 1] == "soft"
    assert argvs["robot_io"][argvs["robot_io"].index("--seed") + 1] == "3"
