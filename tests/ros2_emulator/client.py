"""Test-side helpers: watch the emulator's ground truth, talk to robot_io over the contract.

:class:`Watch` holds one contract :class:`~services.bus.zenoh_bus.Bus` (domain 0) that
subscribes to robot_io's outputs and sends commands (the rig's heartbeat process keeps them
alive), plus the emulator's ``emu/truth`` / ``emu/cmd`` keys and its control channel.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import defaultdict
from typing import Any

from services.bus import codec, schema
from services.bus.zenoh_bus import Bus, BusConfig, Received

DONE, FAILED = 2, 3


class Watch:
    """Everything a ros2-backend test observes and sends (see the module docstring)."""

    # heartbeats come from the rig's own heartbeat process (Rig.heartbeats), not from here:
    # this process's garbage collection of what it received (0.15 s measured late in the
    # suite) must not look like a dead commander to robot_io's 0.3 s watchdog
    def __init__(self, endpoint: str) -> None:
        self.bus = Bus(BusConfig(connect=(endpoint,)), "ros2-test")
        self.lock = threading.Lock()
        self.received: dict[str, list[Received]] = defaultdict(list)
        self.truth: dict[str, Any] = {}
        self.cmds: list[dict[str, Any]] = []
        for topic in (schema.ROBOT_STATUS, schema.SCAN, schema.TF, schema.ODOM, schema.IMAGE,
                      schema.DEPTH, schema.CAMERA_INFO, schema.CLOCK, schema.MAP):
            self.bus.subscribe(topic, self._on_received)
        session = self.bus.session
        self._subs = [
            session.declare_subscriber("emu/truth", self._on_truth),
            session.declare_subscriber("emu/cmd", self._on_cmd),
        ]
        self._control = session.declare_publisher("emu/control")
        self.next_id = 100

    def _on_received(self, r: Received) -> None:
        with self.lock:
            self.received[r.topic.name].append(r)

    def _on_truth(self, sample: Any) -> None:
        data = json.loads(sample.payload.to_bytes())
        with self.lock:
            self.truth = data

    def _on_cmd(self, sample: Any) -> None:
        data = json.loads(sample.payload.to_bytes())
        with self.lock:
            self.cmds.append(data)

    # --- queries -------------------------------------------------------------------------
    def messages(self, topic: schema.Topic) -> list[Received]:
        with self.lock:
            return list(self.received[topic.name])

    def statuses(self, cid: int) -> list[Any]:
        return [r.msg for r in self.messages(schema.ROBOT_STATUS) if r.msg.command_id == cid]

    def pose(self) -> tuple[float, float, float]:
        """The emulator's ground-truth pose (waits for the first one)."""
        wait_until(lambda: bool(self.truth), 10.0, "emulator truth")
        with self.lock:
            return self.truth["x_m"], self.truth["y_m"], self.truth["yaw_rad"]

    def truth_now(self) -> dict[str, Any]:
        with self.lock:
            return dict(self.truth)

    def cmds_since(self, wall_ns: int) -> list[dict[str, Any]]:
        with self.lock:
            return [c for c in self.cmds if c["wall_ns"] >= wall_ns]

    # --- actions -------------------------------------------------------------------------
    def command(self, action: str, **fields: Any) -> int:
        """Send a /robot/command; returns its id."""
        cid = self.next_id
        self.next_id += 1
        fields.setdefault("yaw_rad", math.nan)
        msg = codec.make(schema.ROBOT_COMMAND.type, command_id=cid, action=action, **fields)
        self.bus.publish(schema.ROBOT_COMMAND, msg)
        return cid

    def move(self, path: list[tuple[float, float]], yaw_rad: float = math.nan) -> int:
        return self.command("move", path_x_m=[p[0] for p in path], path_y_m=[p[1] for p in path],
                            yaw_rad=yaw_rad)

    def wait_final(self, cid: int, timeout_s: float = 30.0) -> Any:
        """The DONE or FAILED status of command ``cid``."""
        found: list[Any] = []

        def final() -> bool:
            found[:] = [s for s in self.statuses(cid) if s.state in (DONE, FAILED)]
            return bool(found)

        wait_until(final, timeout_s, f"final status of command {cid}")
        return found[0]

    def control(self, **op: Any) -> None:
        """Inject a fault into the emulator (see ``tests.ros2_emulator.node``)."""
        self._control.put(json.dumps(op))

    def estop(self, engaged: bool) -> None:
        self.bus.publish(schema.ESTOP, codec.make(schema.ESTOP.type, data=engaged))

    def close(self) -> None:
        self.bus.close()


def wait_until(pred: Any, timeout_s: float, what: str) -> None:
    """Poll ``pred`` until true; TimeoutError naming ``what`` otherwise."""
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(0.02)
