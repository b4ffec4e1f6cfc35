"""viewer service: the running stack, live in the Foxglove app (``eis up --view``).

Inputs: every topic of the contract (``services.bus.schema.TOPICS``), subscribed raw: the CDR
bytes are forwarded as received, never decoded and re-encoded. Outputs: none on the bus (its
identity ``viewer`` may only subscribe, ``services.bus.access``); a Foxglove WebSocket server
(``foxglove-sdk``) on ``--host``:``--port`` with one channel per contract topic, named as the
topic, schema name the ROS 2 type (``sensor_msgs/msg/LaserScan``), schema encoding ``ros2msg``
with the concatenated ``.msg`` text (as in our MCAP files), message encoding ``cdr``.

Time: like foxglove_bridge with ``use_sim_time``, the server announces the ``time`` capability
and broadcasts ``/clock``; messages are logged at the newest sim time (wall time before the
first ``/clock``). A TRANSIENT_LOCAL topic's last message is logged again when a client
subscribes to it, so a late viewer sees the map at once, as a late ROS 2 subscriber does.

Also three channels of its own that the committed layout draws (``services.viewer.derived``):
``/viewer/robot_path`` (``nav_msgs/Path``), ``/viewer/plan_markers``
(``visualization_msgs/MarkerArray``) and ``/viewer/deadline`` (JSON: elapsed vs ``t_limit``).
Open it: ``https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://localhost:8765`` and
import ``services/viewer/foxglove_layout.json``.
"""

from __future__ import annotations

import argparse
import logging
import queue
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import Capability

from services.bus import codec, schema, stamps
from services.bus.cli_args import add_bus_args, bus_config
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.zenoh_bus import Bus, Received
from services.mission.load import add_mission_args, mission_from_args
from services.viewer.derived import DEADLINE_SCHEMA, Deadline, RobotPath, plan_markers

log = logging.getLogger("viewer")

NAME = schema.VIEWER
DEFAULT_PORT = 8765
PATH_TOPIC, PLAN_TOPIC, DEADLINE_TOPIC = ("/viewer/robot_path", "/viewer/plan_markers",
                                          "/viewer/deadline")
DEADLINE_EVERY_NS = 200_000_000  # the gauge is refreshed at most this often (sim time)
# payload bytes waiting to be forwarded; beyond, the newest are dropped and counted (the
# server itself drops the oldest message of a client that falls 1024 messages behind)
MAX_QUEUED_BYTES = 64 * 1024 * 1024
DRAIN_S = 1.0  # at a stop, time allowed to forward what was queued before it


def ros2_channel(topic: str, type_name: str, context: foxglove.Context) -> Channel:
    """A Foxglove channel carrying CDR of ``type_name`` with its ros2msg schema."""
    definition = codec.msgdef(type_name).encode()
    return Channel(topic, schema=Schema(name=type_name, encoding="ros2msg", data=definition),
                   message_encoding="cdr", context=context)


@dataclass(frozen=True)
class _Resend:
    """A client subscribed to a channel: log a latched topic's last message again."""

    channel_id: int


class _Listener:
    """foxglove-sdk's server listener: hands subscriptions to the viewer's loop."""

    def __init__(self, events: queue.Queue) -> None:
        self._events = events

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._events.put(_Resend(channel.id))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        return None


class Viewer:
    """Forwards the bus to a Foxglove WebSocket server (see the module docstring)."""

    def __init__(self, t_limit_s: float, loss: str) -> None:
        self.context = foxglove.Context()
        self.events: queue.Queue = queue.Queue()
        self.channels = {t.name: ros2_channel(t.name, t.type, self.context)
                         for t in schema.TOPICS}
        self.by_id = {ch.id(): name for name, ch in self.channels.items()}
        self.latched: dict[str, bytes] = {}
        self.path_channel = ros2_channel(PATH_TOPIC, "nav_msgs/msg/Path", self.context)
        self.plan_channel = ros2_channel(PLAN_TOPIC, "visualization_msgs/msg/MarkerArray",
                                         self.context)
        self.deadline_channel = Channel(DEADLINE_TOPIC, schema=DEADLINE_SCHEMA,
                                        context=self.context)
        self.path = RobotPath()
        self.deadline = Deadline(t_limit_s, loss)
        self.sim_ns: int | None = None
        self._deadline_sent_ns = -DEADLINE_EVERY_NS
        self.forwarded = 0
        self.dropped = 0
        self.bad_topics: set[str] = set()
        self._queued_bytes = 0
        self._lock = threading.Lock()

    def on_message(self, received: Received) -> None:
        """Zenoh callback: queue the raw sample (never block Zenoh's thread)."""
        with self._lock:
            if self._queued_bytes + len(received.payload) > MAX_QUEUED_BYTES:
                self.dropped += 1
                return
            self._queued_bytes += len(received.payload)
        self.events.put(received)

    def now_ns(self) -> int:
        """Log time: the newest sim time, else the wall clock."""
        return self.sim_ns if self.sim_ns is not None else time.time_ns()

    def handle(self, event: Received | _Resend, server: Any) -> None:
        """Forward one sample (and update the derived channels), or resend a latched one."""
        if isinstance(event, Received):
            with self._lock:
                self._queued_bytes -= len(event.payload)
        if isinstance(event, _Resend):
            name = self.by_id.get(event.channel_id)
            if name in self.latched:
                self.channels[name].log(self.latched[name], log_time=self.now_ns())
            return
        topic = event.topic
        self.channels[topic.name].log(event.payload, log_time=self.now_ns())
        self.forwarded += 1
        if topic.qos.transient_local:
            self.latched[topic.name] = event.payload
        if topic is schema.CLOCK:
            self.sim_ns = stamps.to_ns(codec.decode(event.payload, topic.type).clock)
            server.broadcast_time(self.sim_ns)
        self._derive(topic, event.payload)

    def _derive(self, topic: schema.Topic, payload: bytes) -> None:
        """The robot path, plan markers and deadline gauge from the topics they come from."""
        now = self.now_ns()
        if topic is schema.TF and self.path.add_tf(codec.decode(payload, topic.type)):
            self.path_channel.log(codec.encode(self.path.message()), log_time=now)
        elif topic is schema.PLAN:
            plan = codec.decode(payload, topic.type)
            self.plan_channel.log(codec.encode(plan_markers(plan, self.path.robot)), log_time=now)
            self.deadline.on_plan(plan)
            self._send_deadline(force=True)
        elif topic is schema.CLOCK:
            self.deadline.on_clock(now)
            self._send_deadline()

    def _send_deadline(self, force: bool = False) -> None:
        now = self.now_ns()
        if force or now - self._deadline_sent_ns >= DEADLINE_EVERY_NS:
            self.deadline_channel.log(self.deadline.message(), log_time=now)
            self._deadline_sent_ns = now


def _safely(viewer: Viewer, event: Received | _Resend, server: Any) -> None:
    """Handle one event; a sample that does not decode is logged once per topic and skipped
    (it was forwarded already: Foxglove shows what the bus carries)."""
    try:
        viewer.handle(event, server)
    except codec.CodecError as exc:
        name = getattr(getattr(event, "topic", None), "name", "?")
        if name not in viewer.bad_topics:
            viewer.bad_topics.add(name)
            log.error("cannot derive the view from a %s message: %s", name, exc)


def _drain(viewer: Viewer, server: Any, budget_s: float = DRAIN_S) -> None:
    """At a stop: forward what was queued before it (for at most ``budget_s``), so the
    clients see the stack's last messages (the /summary) too."""
    deadline = time.monotonic() + budget_s
    while time.monotonic() < deadline:
        try:
            event = viewer.events.get_nowait()
        except queue.Empty:
            return
        _safely(viewer, event, server)


def t_limit_of(args: argparse.Namespace) -> float:
    """The deadline the planner plans against: ``--t-limit`` or the mission's (as the
    planner resolves it, ``services/planner/node.py``)."""
    if args.t_limit is not None:
        return float(args.t_limit)
    return float(mission_from_args(args).planner.t_limit_s)


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The viewer's flags."""
    p = argparse.ArgumentParser(prog="eis service viewer", description=__doc__.split("\n")[0])
    p.add_argument("--host", default="127.0.0.1",
                   help="address the Foxglove WebSocket server binds (compose: 0.0.0.0)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="its port (0: any free)")
    add_mission_args(p, default="paper_fig10")
    p.add_argument("--t-limit", type=float, default=None, help="deadline t_limit in s")
    p.add_argument("--loss", default=None,
                   help="the mission's loss, until a plan names it (default: the mission's)")
    add_bus_args(p)
    return p.parse_args(argv)


def serve(viewer: Viewer, args: argparse.Namespace, stop: threading.Event) -> int:
    """Run the server and the bus until ``stop``."""
    server = foxglove.start_server(
        name="eis-testbed", host=args.host, port=args.port, context=viewer.context,
        capabilities=[Capability.Time], server_listener=_Listener(viewer.events))
    try:
        with Bus(bus_config(args), NAME) as bus:
            for topic in schema.TOPICS:
                bus.subscribe(topic, viewer.on_message, raw=True)
            bus.declare_alive()
            log.info("Foxglove WebSocket server on ws://%s:%d (%d topics): open %s",
                     args.host, server.port, len(schema.TOPICS), server.app_url())
            while not stop.is_set():
                try:
                    event = viewer.events.get(timeout=0.2)
                except queue.Empty:
                    continue
                _safely(viewer, event, server)
            _drain(viewer, server)
    finally:
        server.stop()
    log.info("forwarded %d messages (%d dropped: the clients were slower)", viewer.forwarded,
             viewer.dropped)
    return 0


def main(argv: list[str]) -> int:
    """Entry point of ``eis service viewer``."""
    args = parse_args(argv)
    setup_logging(NAME)
    stop = stop_on_signals()
    try:
        loss = args.loss if args.loss is not None else mission_from_args(args).planner.loss
        viewer = Viewer(t_limit_of(args), loss)
    except Exception as exc:  # a bad mission: one line, exit 1
        log.error("cannot start: %s", exc)
        return 1
    try:
        return serve(viewer, args, stop)
    except RuntimeError as exc:  # foxglove-sdk: the port is taken
        log.error("cannot serve on %s:%d: %s", args.host, args.port, exc)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
