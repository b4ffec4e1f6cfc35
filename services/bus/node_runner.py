"""The thin shell around a service: bus in, handler, bus out.

A service is a :class:`Handler`: it declares the topics it consumes, and turns each received
message into zero or more messages to publish. The runner owns everything else (the Zenoh
session, the inbox, liveliness, signals, periodic ticks), so the same handler runs from the
live bus or from a recording (``eis replay``), and its outputs are a function of its inputs.
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import zenoh

from services.bus import codec, mission_log, schema
from services.bus.cli_args import bus_config
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.schema import Topic
from services.bus.zenoh_bus import ALIVE_PREFIX, Bus, BusConfig, Inbox, Meta, Received

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Output:
    """One message a handler wants published."""

    topic: Topic
    msg: Any


class Handler(Protocol):
    """What a service implements; see the module docstring."""

    name: str
    inputs: tuple[Topic, ...]
    outputs: tuple[Topic, ...]
    # nodes that must be alive before start() is called (the planner waits for the others)
    requires: tuple[str, ...]

    def start(self) -> Sequence[Output]:
        """Called once, when every required node is alive."""
        ...

    def handle(self, received: Received) -> Sequence[Output]:
        """React to one input message."""
        ...

    def tick(self, wall_s: float) -> Sequence[Output]:
        """Called about every ``TICK_S`` of wall time (timeouts, heartbeats); live only."""
        ...


TICK_S = 0.1
REJECT_LOG_AGAIN_AT = (10, 100, 1000)  # a rejection kind is logged again at these counts


class Rejections:
    """Inputs a service refused, counted per kind (``node.rejected[kind]``).

    The first rejection of each kind on each topic is one error line (and again at the counts
    of :data:`REJECT_LOG_AGAIN_AT`, so a flood shows), never one line per message.
    """

    def __init__(self, logger_name: str) -> None:
        self.counts: Counter[str] = Counter()
        self._log = logging.getLogger(logger_name)
        self._logged: set[tuple[str, str]] = set()

    def __getitem__(self, kind: str) -> int:
        return self.counts[kind]

    def __repr__(self) -> str:
        return f"Rejections({dict(self.counts)})"

    def reject(self, kind: str, topic_name: str, why: str) -> None:
        """Count one rejected input of ``kind`` on ``topic_name`` and log it if due."""
        self.counts[kind] += 1
        count = self.counts[kind]
        if (kind, topic_name) not in self._logged or count in REJECT_LOG_AGAIN_AT:
            self._logged.add((kind, topic_name))
            self._log.error("rejected %s on %s: %s [%d %s rejected so far; input dropped, "
                            "service continues]", kind, topic_name, why, count, kind)


class ReactiveHandler:
    """Base of handlers that only react to messages: nothing at start, no timers."""

    def start(self) -> Sequence[Output]:
        return ()

    def tick(self, wall_s: float) -> Sequence[Output]:
        return ()


def service_main(
    name: str,
    argv: list[str],
    build_handler: Callable[[list[str]], Handler],
    parse_args: Callable[[list[str]], argparse.Namespace],
) -> int:
    """``eis service NAME``: build the handler from the flags and run it on the bus.

    A handler that cannot be built (bad scenario, missing model) is one logged line and
    exit code 1, so the launcher can name the service and its reason.
    """
    setup_logging(name)
    stop = stop_on_signals()
    try:
        handler = build_handler(argv)
    except Exception as exc:
        logging.getLogger(name).error("cannot start: %s", exc)
        return 1
    return run_handler(handler, bus_config(parse_args(argv)), stop)


def run_handler(
    handler: Handler, config: BusConfig, stop: threading.Event, wait_s: float = 120.0
) -> int:
    """Run ``handler`` on the bus until ``stop`` is set; returns an exit code."""
    with Bus(config, handler.name) as bus:
        inbox = Inbox(bus, handler.inputs)
        for topic in handler.outputs:
            bus.publisher(topic)
        bus.declare_alive()
        missing = bus.wait_for_nodes(handler.requires, wait_s, stop)
        if stop.is_set():
            return 0
        if missing:
            log.error("gave up waiting for %s after %.0f s", sorted(missing), wait_s)
            return 1
        out = _Outbox(bus)
        seen: set[tuple] = set()
        if os.environ.get(RECOVER_ENV) == "1":
            recovered = recover(handler, bus, out)
            if recovered is None:
                return 1
            seen = recovered
        else:
            out.publish(_safely(handler.name, lambda _: handler.start(), None))
        next_tick = time.monotonic() + TICK_S
        while not stop.is_set():
            item = inbox.get(timeout_s=max(0.0, next_tick - time.monotonic()))
            if item is not None and seen and _live_key(item) in seen:
                seen.discard(_live_key(item))  # had it from the log already
                item = None
            if item is not None:
                out.publish(_safely(handler.name, handler.handle, item))
            if time.monotonic() >= next_tick:
                out.publish(_safely(handler.name, handler.tick, time.monotonic()))
                next_tick = time.monotonic() + TICK_S
            if getattr(handler, "finished", False):
                # let the last messages leave before the session closes; a stop (``eis up``
                # stops the stack once the summary is in) need not wait for them
                stop.wait(0.2)
                break
    return 0


RECOVER_ENV = "EIS_RECOVER"  # "1": this process restarts a crashed service (eis up sets it)


def _is_heartbeat(out: Output) -> bool:
    return out.topic is schema.ROBOT_COMMAND and getattr(out.msg, "action", "") == "heartbeat"


class _Outbox:
    """Publishes a handler's outputs, except the first ``skip[topic]`` of each topic: what a
    restarted service's handler produces again for inputs its first life had handled
    (heartbeats are wall-clock liveness, never skipped nor counted)."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.skip: Counter[str] = Counter()

    def publish(self, outputs: Sequence[Output]) -> None:
        for o in outputs:
            if self.skip[o.topic.name] > 0 and not _is_heartbeat(o):
                self.skip[o.topic.name] -= 1
                continue
            self.bus.publish(o.topic, o.msg)


def _live_key(item: Received) -> tuple:
    return mission_log.LogEntry(item.topic.name, bytes(item.payload), item.meta.seq,
                                item.meta.source_ts_ns, item.meta.gid).key()


def recover(handler: Handler, bus: Bus, out: _Outbox) -> set[tuple] | None:
    """A restarted service: rebuild the handler's state from the mission's log before it
    rejoins (``services.bus.mission_log``): start it, feed it every logged input in
    recording order, and publish nothing it published in its first life (the log holds
    those too). Returns the keys of the logged inputs (a live copy of one is skipped), or
    None when no recorder answered."""
    identity = bus.config.user or handler.name
    t0 = time.monotonic()
    entries = mission_log.fetch(bus.session, bus.config.domain_id, identity)
    if entries is None:
        log.error("%s: no recorder answered the log query: cannot recover", handler.name)
        return None
    own = {t.name: t for t in handler.outputs}
    inputs = {t.name: t for t in handler.inputs}
    for e in entries:
        if e.topic in own and is_behaviour(own[e.topic], e.payload):
            out.skip[e.topic] += 1
    already = sum(out.skip.values())
    out.publish(_safely(handler.name, lambda _: handler.start(), None))
    seen: set[tuple] = set()
    for e in entries:
        topic = inputs.get(e.topic)
        if topic is None:
            continue
        try:
            msg = codec.decode(e.payload, topic.type)
        except codec.CodecError as exc:
            log.error("%s: logged %s does not decode (%s): skipped", handler.name, e.topic, exc)
            continue
        meta = Meta(e.topic, "", len(e.payload), 0, e.seq, e.source_ts_ns, e.gid)
        out.publish(_safely(handler.name, handler.handle, Received(topic, msg, meta, e.payload)))
        seen.add(e.key())
    log.info("%s recovered from %d logged messages in %.2f s (%d outputs it had sent made "
             "again and not re-sent, %d still to come)", handler.name, len(entries),
             time.monotonic() - t0, already - sum(out.skip.values()), sum(out.skip.values()))
    return seen


class RecorderWatch:
    """Whether the mission's recorder is up, from its liveliness token (``eis/@alive/<domain>/
    recorder``): a lockstep robot holds still while a recorder it has seen is down (killed,
    being restarted by ``eis up``), so the mission's log misses nothing
    (``services.bus.mission_log``). A stack that never had a recorder is never held."""

    def __init__(self, bus: Bus) -> None:
        self.seen = False
        self._up = threading.Event()
        key = f"{ALIVE_PREFIX}/{bus.config.domain_id}/{schema.RECORDER}"
        self._sub = bus.session.liveliness().declare_subscriber(key, self._on_token,
                                                                history=True)

    def _on_token(self, sample: Any) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.seen = True
            self._up.set()
        else:
            self._up.clear()

    def down(self) -> bool:
        """A recorder was up and is not now."""
        return self.seen and not self._up.is_set()

    def wait(self, timeout_s: float, stop: threading.Event) -> bool:
        """Wait until the recorder is back (True), ``stop`` is set or ``timeout_s`` passed;
        after a timeout it is no longer waited for until it is seen again."""
        deadline = time.monotonic() + timeout_s
        while not self._up.wait(0.05):
            if stop.is_set():
                return False
            if time.monotonic() > deadline:
                self.seen = False
                return False
        return True

    def close(self) -> None:
        """Undeclare the liveliness subscriber."""
        self._sub.undeclare()


def is_behaviour(topic: Topic, payload: bytes) -> bool:
    """False for liveness traffic (heartbeat commands) that replays and restarted services
    need not reproduce."""
    if topic.type == schema.ROBOT_COMMAND.type:
        try:
            return codec.decode(payload, topic.type).action != "heartbeat"
        except codec.CodecError:
            return True  # not a heartbeat: compared (and reported) like any output
    return True


def _safely(name: str, fn: Any, arg: Any) -> Sequence[Output]:
    """Call a handler method; an exception is logged with its input, never fatal."""
    try:
        return fn(arg) or ()
    except Exception:
        what = getattr(getattr(arg, "topic", None), "name", arg)
        log.exception("%s: error while handling %s (input dropped, service continues)", name, what)
        return ()


def _publish(bus: Bus, outputs: Sequence[Output]) -> None:
    for out in outputs:
        bus.publish(out.topic, out.msg)
