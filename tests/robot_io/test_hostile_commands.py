"""Commands that would keep robot_io busy for ever: refused, counted, and it keeps serving.

A planning charge, path or pan list beyond ``services.bus.limits`` is refused with a status
saying why (logged once per kind); an accepted charge is interrupted by stop, e-stop and
shutdown like an action; an action running past ``MAX_ACTION_S`` fails. In process with a
fake bus and backend, then once over the bus with the PyBullet robot (the issue's 1e5 s).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from services.bus import codec, limits, schema
from services.bus.tf_buffer import Pose2D
from services.bus.zenoh_bus import Meta, Received
from services.robot_io.backend import Backend, CameraModel, Command, LaserMount, PoseEvent
from services.robot_io.node import FAILED, RUNNING, Pacer, RobotIo
from tests.robot_io.harness import RobotIoUnderTest

STEP_S = 0.1


class FakeBus:
    """What RobotIo uses of a Bus: subscriptions (kept, to inject messages) and publishing."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Callable[[Received], None]] = {}
        self.published: list[tuple[schema.Topic, object]] = []

    def subscribe(self, topic: schema.Topic, callback: Callable[[Received], None]) -> None:
        self.callbacks[topic.name] = callback

    def publish(self, topic: schema.Topic, msg: object) -> None:
        self.published.append((topic, msg))

    def inject(self, topic: schema.Topic, msg: object) -> None:
        self.callbacks[topic.name](Received(topic, msg, Meta(topic.name, "", 0, 0)))

    def statuses(self) -> list[object]:
        return [m for t, m in self.published if t is schema.ROBOT_STATUS]


class FakeBackend(Backend):
    """A robot standing still whose time passes in steps of STEP_S (one pose event each)."""

    camera = CameraModel(64, 48, 50.0, 50.0, 32.0, 24.0, 1.4)
    laser = LaserMount(0.0, 0.3)
    simulated = True

    def __init__(self) -> None:
        self.t_ns = 0
        self.events = 0  # pose events taken by the node
        self.on_event: Callable[[int], None] = lambda n: None

    def now_ns(self) -> int:
        return self.t_ns

    def _steps(self, duration_s: float) -> Iterator[PoseEvent]:
        assert duration_s <= 1000, f"asked to let {duration_s} s pass"  # the old freeze
        for _ in range(round(duration_s / STEP_S)):
            self.t_ns += round(STEP_S * 1e9)
            self.events += 1
            self.on_event(self.events)
            yield PoseEvent(self.t_ns, Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0))

    def advance(self, duration_s: float) -> Iterator[PoseEvent]:
        yield from self._steps(duration_s)

    def idle(self) -> Iterator[PoseEvent]:
        return iter(())

    def check(self, command: Command) -> str | None:
        return None

    def execute(self, command: Command, interrupted: Callable[[], bool]) -> Iterator[PoseEvent]:
        for ev in self._steps(float(command.yaw_rad) if math.isfinite(command.yaw_rad) else 1):
            yield ev
            if interrupted():
                return

    def halt(self) -> Iterator[PoseEvent]:
        yield PoseEvent(self.t_ns, Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0))

    def close(self) -> None:
        pass


def _robot_io() -> tuple[RobotIo, FakeBus, FakeBackend]:
    bus, backend = FakeBus(), FakeBackend()
    io = RobotIo(backend, bus, Pacer(False), 5.0, threading.Event())  # type: ignore[arg-type]
    return io, bus, backend


def _command(cmd_id: int, action: str = "observe", **fields: object) -> Received:
    fields.setdefault("yaw_rad", math.nan)
    msg = codec.make(schema.ROBOT_COMMAND.type, command_id=cmd_id, action=action, **fields)
    return Received(schema.ROBOT_COMMAND, msg, Meta(schema.ROBOT_COMMAND.name, "", 0, 0))


N_TOO_MANY = limits.MAX_PATH_POINTS + 1
HOSTILE = [  # (kind counted, command fields, what the status says)
    ("planning_charge", {"planning_charge_s": 1e5}, "planning_charge_s"),
    ("planning_charge", {"planning_charge_s": -1.0}, "planning_charge_s"),
    ("path", {"action": "move", "path_x_m": list(np.linspace(0, 1, N_TOO_MANY)),
              "path_y_m": [0.0] * N_TOO_MANY}, "points"),
    ("path", {"action": "move", "path_x_m": [0.0, 400.0, 0.0], "path_y_m": [0.0] * 3}, "m long"),
    ("pans", {"pan_rad": [0.1] * (limits.MAX_PANS + 1)}, "pan_rad"),
]


@pytest.mark.parametrize(("kind", "fields", "says"), HOSTILE)
def test_out_of_bounds_command_is_refused_and_node_keeps_serving(
    kind: str, fields: dict, says: str, caplog
) -> None:
    io, bus, backend = _robot_io()
    with caplog.at_level(logging.WARNING, logger="robot_io"):
        for cmd_id in (1, 2):
            io.serve(_command(cmd_id, **fields))
    refused = bus.statuses()
    assert [s.state for s in refused] == [FAILED, FAILED] and backend.events == 0
    assert says in refused[0].reason and io.rejected[kind] == 2
    assert len(caplog.records) == 1 and "rejected" in caplog.records[0].getMessage()
    io.serve(_command(3, planning_charge_s=0.5))  # still serving
    assert bus.statuses()[-1].state == 2 and backend.events == 5 + 10


@pytest.mark.parametrize("stop_how", ["estop", "stop", "sigterm"])
def test_planning_charge_is_interruptible(stop_how: str) -> None:
    io, bus, backend = _robot_io()

    def interrupt(n: int) -> None:
        if n == 5 and stop_how == "estop":
            bus.inject(schema.ESTOP, codec.make(schema.ESTOP.type, data=True))
        elif n == 5 and stop_how == "stop":
            bus.inject(schema.ROBOT_COMMAND, _command(9, "stop").msg)
        elif n == 5:
            io.stop.set()

    backend.on_event = interrupt
    io.serve(_command(1, planning_charge_s=limits.MAX_PLANNING_CHARGE_S))
    final = bus.statuses()[-1]
    assert final.state == FAILED and backend.events <= 6
    assert RUNNING not in [s.state for s in bus.statuses()]
    assert {"estop": "e-stop", "stop": "stopped by command 9",
            "sigterm": "shutting down"}[stop_how] in final.reason


def test_action_running_past_its_limit_fails(monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_ACTION_S", 2.0)
    io, bus, backend = _robot_io()
    io.serve(_command(1, yaw_rad=10.0))  # the fake robot takes yaw_rad seconds
    final = bus.statuses()[-1]
    assert final.state == FAILED and "MAX_ACTION_S" in final.reason
    assert backend.events <= 2.0 / STEP_S + 2


def test_huge_planning_charge_over_the_bus(zenoh_hub: str) -> None:
    """The issue's finding: planning_charge_s = 1e5 froze robot_io and flooded the bus."""
    with RobotIoUnderTest(zenoh_hub, "--scenario", "paper_fig10") as rio:
        before = len(rio.received["/clock"])
        cid = rio.command("look_around", pan_rad=[0.0], planning_charge_s=1e5)
        status = rio.wait_done(cid, timeout_s=10)
        assert status.state == FAILED and "planning_charge_s" in status.reason
        time.sleep(0.3)
        assert len(rio.received["/clock"]) - before < 5  # no flood
        done = rio.wait_done(rio.command("look_around", pan_rad=[0.0], planning_charge_s=0.5))
        assert done.state == 2, done.reason  # still serving
        started = time.monotonic()
        assert rio.close() == 0 and time.monotonic() - started < 10  # SIGTERM obeyed
