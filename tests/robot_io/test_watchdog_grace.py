"""robot_io's watchdog tells a silent commander from a robot_io that was itself busy: when the
silence has passed ``--watchdog-s``, contact already on its way (queued by Zenoh's threads
once robot_io waits) keeps the action going; only silence through the grace fails it."""

from __future__ import annotations

import queue
import threading
import time
from types import SimpleNamespace

from services.bus import schema
from services.robot_io.node import WATCHDOG_GRACE_S, _Interrupt


class Inbox:
    """The two calls _Interrupt makes on robot_io's inbox, over a real queue."""

    def __init__(self) -> None:
        self.q: queue.Queue = queue.Queue()

    def get(self, timeout_s: float | None = None):
        try:
            return self.q.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def drain(self) -> list:
        out = []
        while not self.q.empty():
            out.append(self.q.get_nowait())
        return out


def busy_io(silent_s: float) -> SimpleNamespace:
    """A robot_io whose last contact was ``silent_s`` ago (watchdog 0.3 s, no hold)."""
    return SimpleNamespace(inbox=Inbox(), last_contact=time.monotonic() - silent_s,
                           watchdog_s=0.3, hold_s=0.0, stop=threading.Event(), pending=[])


HEARTBEAT = SimpleNamespace(topic=schema.ROBOT_COMMAND, msg=SimpleNamespace(action="heartbeat"))


def test_a_heartbeat_on_its_way_keeps_the_action_going() -> None:
    io = busy_io(1.0)  # robot_io itself stalled for a second
    threading.Timer(WATCHDOG_GRACE_S / 5, io.inbox.q.put, (HEARTBEAT,)).start()
    interrupt = _Interrupt(io)
    assert not interrupt() and not interrupt.reason
    assert time.monotonic() - io.last_contact < 0.3  # contact counted


def test_silence_through_the_grace_fails_the_action() -> None:
    io = busy_io(1.0)
    t0 = time.monotonic()
    interrupt = _Interrupt(io)
    assert interrupt() and "watchdog" in interrupt.reason
    assert time.monotonic() - t0 >= WATCHDOG_GRACE_S * 0.9  # it waited the grace, no more
    io.inbox.q.put(HEARTBEAT)  # too late: the reason stays
    assert interrupt() and "watchdog" in interrupt.reason


def test_no_wait_while_contact_is_fresh() -> None:
    io = busy_io(0.0)
    waits: list = []
    io.inbox.get = lambda timeout_s=None: waits.append(timeout_s)  # the grace's only call
    assert not _Interrupt(io)() and not waits  # the grace is only spent at the limit
