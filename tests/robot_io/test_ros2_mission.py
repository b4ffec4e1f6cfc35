"""A whole mission on the ROS 2 robot emulator from a mission file, without the simulator.

``eis up --backend ros2 --mission tests/ros2_emulator/mission.toml``: the hub, recorder,
robot_io (ros2 backend, its link on the robot's own Zenoh router where the emulator runs),
mapper, perception and planner as processes, configured by the mission file alone (an unknown
room, a catalog from photos with its own appearance model). The mission ends with a summary,
and every one of those processes reports (``EIS_MODULES_REPORT``: the modules it had loaded
when it ended) that it never loaded the simulator: no ``sim`` module, no ``pybullet``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from services.bus.mcap_io import read_metadata
from services.bus.schema import SERVICES
from services.bus.zenoh_bus import Bus, BusConfig
from services.cli import MODULES_REPORT_ENV
from tests.conftest import free_tcp_port
from tests.ros2_emulator.rig import TEST_ENV

MISSION = Path(__file__).resolve().parents[1] / "ros2_emulator" / "mission.toml"


def _sim_modules(report: Path) -> list[str]:
    names = report.read_text().split()
    return [n for n in names if n == "sim" or n.startswith("sim.") or n == "pybullet"]


def test_a_mission_on_the_ros2_robot_from_a_mission_file(tmp_path: Path) -> None:
    robot_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    reports = tmp_path / "modules"
    base = {**os.environ, **TEST_ENV, "PYTHONUNBUFFERED": "1"}
    with Bus(BusConfig().hub(robot_endpoint), "robot-router"):  # the robot's own router
        with open(tmp_path / "emulator.log", "wb") as log:
            emulator = subprocess.Popen(
                [sys.executable, "-m", "tests.ros2_emulator"], stdin=subprocess.DEVNULL,
                stdout=log, stderr=subprocess.STDOUT,
                env={**base, "EIS_CONNECT": robot_endpoint})
        try:
            out = tmp_path / "run"
            proc = subprocess.run(
                [sys.executable, "-m", "services.cli", "up", "--backend", "ros2",
                 "--mission", str(MISSION), "--clock", "realtime", "--port", "0", "--quiet",
                 "--out", str(out), "--timeout-s", "240"],
                env={**base, "EIS_ROS2_CONNECT": robot_endpoint,
                     MODULES_REPORT_ENV: str(reports)},
                capture_output=True, text=True, timeout=300)
        finally:
            emulator.terminate()
            emulator.wait(10)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] and summary["verified"] == [] and summary["plans"]
    assert summary["total_time_s"] > 0
    assert summary.get("scenario") == "ros2_emulator"  # the mission's name
    # every process of the stack, each checked from its own list of loaded modules
    by_process = {p.name.split(".")[0]: p for p in reports.glob("*.modules")}
    expected = {f"service-{name}" for name in SERVICES} | {"up", "hub"}
    assert expected <= set(by_process), sorted(by_process)
    for name in expected:
        assert _sim_modules(by_process[name]) == [], name
    # the services were configured by the file: the recorded flags name it, no scenario
    started = read_metadata(out / "recording.mcap")["eis.services"]
    for name in ("mapper", "perception", "planner"):
        argv = json.loads(started[name]) if isinstance(started[name], str) else started[name]
        assert argv[argv.index("--mission") + 1] == str(MISSION) and "--scenario" not in argv
    robot_io = started["robot_io"]
    assert "--scenario" not in (json.loads(robot_io) if isinstance(robot_io, str) else robot_io)
