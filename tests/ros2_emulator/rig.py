"""A test rig: a private Zenoh hub, the ROS 2 emulator, robot_io (ros2 backend), optionally
the mapper, a heartbeat process (``tests.ros2_emulator.commander`` without a path: what
keeps the test's commands alive, as a planner's heartbeats do), each as its own process, and
a :class:`~tests.ros2_emulator.client.Watch`.

Used by tests/robot_io/test_ros2_*.py (module-scoped, so several tests share one rig).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from services.bus.zenoh_bus import Bus, BusConfig
from tests.conftest import free_tcp_port
from tests.ros2_emulator.client import Watch

ROOM_MISSION = str(Path(__file__).with_name("room_mission.toml"))
# robot side on domain 1 (ours stays on 0), fast limits so that tests are short
TEST_ENV = {
    "EIS_ROS2_DOMAIN": "1",
    "EIS_ROS2_DEPTH": "/camera/depth",
    "EIS_ROS2_V_MAX_M_S": "0.5",
    "EIS_ROS2_W_MAX_RAD_S": "1.5",
    "EIS_ROS2_A_MAX_M_S2": "1.0",
    "EIS_ROS2_ALPHA_MAX_RAD_S2": "3.0",
    "EIS_ROS2_STARTUP_S": "20",
}


class Rig:
    """See the module docstring; ``close`` stops everything."""

    def __init__(
        self,
        log_dir: Path,
        emulator_args: tuple[str, ...] = (),
        env: dict[str, str] | None = None,
        *,
        watchdog_s: float = 0.3,
        robot_io_args: tuple[str, ...] = (),
        mapper: bool = False,
        wait: bool = True,
    ) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.log_dir = log_dir
        log_dir.mkdir(parents=True, exist_ok=True)
        self.hub = Bus(BusConfig().hub(self.endpoint), "test-hub")
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.env = {
            **os.environ,
            "EIS_CONNECT": self.endpoint,
            "PYTHONUNBUFFERED": "1",
            **TEST_ENV,
            **(env or {}),
        }
        self.watch = Watch(self.endpoint)
        self.start("heartbeat", "tests.ros2_emulator.commander", "--heartbeat-hz", "20")
        self.start("emulator", "tests.ros2_emulator", *emulator_args)
        self.start("robot_io", "services.cli", "service", "robot_io", "--backend", "ros2",
                   "--watchdog-s", str(watchdog_s), *robot_io_args)
        if mapper:
            self.start("mapper", "services.cli", "service", "mapper", "--mission",
                       ROOM_MISSION)
        if wait:
            nodes = ["robot_io", "heartbeat", "mapper"] if mapper else ["robot_io", "heartbeat"]
            missing = self.watch.bus.wait_for_nodes(nodes, 40.0)
            if missing:
                logs = "\n".join(self.output(n)[-3000:] for n in self.procs)
                self.close()
                raise RuntimeError(f"{sorted(missing)} did not come up:\n{logs}")
            self.watch.pose()

    def start(self, name: str, module: str, *args: str) -> subprocess.Popen[bytes]:
        with open(self.log_dir / f"{name}.log", "wb") as log:
            proc = subprocess.Popen([sys.executable, "-m", module, *args], env=self.env,
                                    stdin=subprocess.DEVNULL, stdout=log,
                                    stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def heartbeats(self, on: bool) -> None:
        """Pause (SIGSTOP) or resume (SIGCONT) the heartbeat process."""
        self.procs["heartbeat"].send_signal(signal.SIGCONT if on else signal.SIGSTOP)

    def output(self, name: str) -> str:
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def close(self) -> None:
        self.heartbeats(True)  # a stopped process would not see the SIGTERM
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs.values():
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.watch.close()
        self.hub.close()
