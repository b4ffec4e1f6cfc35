"""Drive a real robot_io process over the bus from a test: send commands, await statuses."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from collections import defaultdict
from typing import Any

from services.bus import codec, schema, stamps
from services.bus.zenoh_bus import Bus, BusConfig, Received

DONE, FAILED = 2, 3
TERMINAL = (DONE, FAILED)


class RobotIoUnderTest:
    """A robot_io service process plus a client session that records everything it gets."""

    def __init__(
        self, endpoint: str, *args: str, timeout_s: float = 90.0, heartbeat: bool = True
    ) -> None:
        env = {**os.environ, "EIS_CONNECT": endpoint}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "services.cli", "service", "robot_io", *args],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.bus = Bus(BusConfig(connect=(endpoint,)), "robot-io-test")
        self.received: dict[str, list[Received]] = defaultdict(list)
        for topic in schema.TOPICS:
            if topic is not schema.ROBOT_COMMAND:
                self.bus.subscribe(topic, lambda r: self.received[r.topic.name].append(r))
        missing = self.bus.wait_for_nodes(["robot_io"], timeout_s)
        if missing:
            self.close()
            raise RuntimeError(f"robot_io did not come up: {self.stderr()}")
        time.sleep(0.3)
        self.next_id = 1
        self._stop = threading.Event()
        self.silent = False  # True: the commander is away (no heartbeats)
        self._beat = threading.Thread(target=self._heartbeats, daemon=True)
        if heartbeat:
            self._beat.start()

    def _heartbeats(self) -> None:
        """What a live commander does: a heartbeat every 0.2 s (the watchdog's food)."""
        while not self._stop.wait(0.2):
            if self.silent:
                continue
            msg = codec.make(schema.ROBOT_COMMAND.type, command_id=0, action="heartbeat")
            self.bus.publish(schema.ROBOT_COMMAND, msg)

    def command(self, action: str, **fields: Any) -> int:
        """Send a command; returns its id."""
        cid = self.next_id
        self.next_id += 1
        fields.setdefault("yaw_rad", math.nan)
        msg = codec.make(schema.ROBOT_COMMAND.type, command_id=cid, action=action, **fields)
        self.bus.publish(schema.ROBOT_COMMAND, msg)
        return cid

    def statuses(self, cid: int) -> list[Any]:
        return [r.msg for r in list(self.received["/robot/status"]) if r.msg.command_id == cid]

    def wait_done(self, cid: int, timeout_s: float = 60.0) -> Any:
        """The terminal status (done or failed) of command ``cid``, once every sensor
        message the action produced is here too.

        Topics may arrive out of order with each other (RobotStatus.msg): the last image of
        a look-around can come after its DONE. Like the services, the harness waits for
        the status's ``last_scan_stamp`` / ``last_image_stamp`` on their topics (depth is
        paired with the image), and for the pose (``/odom``, ``/tf``) the status reports: at
        its stamp when the action is done, else at its last sensor message's.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            final = [s for s in self.statuses(cid) if s.state in TERMINAL]
            if final and self._caught_up(final[0]):
                return final[0]
            time.sleep(0.02)
        raise TimeoutError(f"command {cid} did not finish: {self.stderr()}")

    def _caught_up(self, status: Any) -> bool:
        """Whether each topic has a message stamped at or after what ``status`` declares."""
        pose = status.header.stamp if status.state == DONE else status.last_sensor_stamp
        pose_ns = stamps.to_ns(pose)
        wanted = {
            schema.SCAN.name: stamps.to_ns(status.last_scan_stamp),
            schema.IMAGE.name: stamps.to_ns(status.last_image_stamp),
            schema.DEPTH.name: stamps.to_ns(status.last_image_stamp),
            schema.ODOM.name: pose_ns,
            schema.TF.name: pose_ns,
        }
        return all(stamp_ns == 0 or self._latest_ns(name) >= stamp_ns
                   for name, stamp_ns in wanted.items())

    def _latest_ns(self, topic_name: str) -> int:
        got = self.received[topic_name]
        if not got:
            return -1
        msg = got[-1].msg
        header = msg.transforms[-1].header if topic_name == schema.TF.name else msg.header
        return stamps.to_ns(header.stamp)

    def payloads(self, topic: schema.Topic) -> list[bytes]:
        return [r.payload for r in list(self.received[topic.name])]

    def stderr(self) -> str:
        if self.proc.poll() is None:
            return "(running)"
        return (self.proc.stderr.read() if self.proc.stderr else "")[-2000:]

    def close(self) -> int:
        self._stop.set()
        if self._beat.is_alive():
            self._beat.join()
        self.proc.terminate()
        try:
            code = self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        self.bus.close()
        return code

    def __enter__(self) -> RobotIoUnderTest:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
