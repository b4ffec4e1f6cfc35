"""Typed publish/subscribe over Eclipse Zenoh with rmw_zenoh's keys, attachments and graph.

Data keys are ``<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<type hash>`` with the type hash of
the configured ROS 2 distro (``EIS_ROS_DISTRO``: ``RIHS01_<sha256>`` on Jazzy and later,
``TypeHashNotSupported`` on Humble; ``services.bus.ros_graph``), and every sample carries
rmw_zenoh's 33-byte attachment (sequence, source timestamp = the wall clock at publish, GID),
so ROS 2 nodes on rmw_zenoh read our topics and we read theirs. Each session is one rmw_zenoh
node in the ROS graph: it declares rmw_zenoh's liveliness tokens for itself, each publisher
and each subscription, and a publisher's GID is derived from its token as rmw_zenoh does.
TRANSIENT_LOCAL topics use Zenoh's advanced publisher (a cache of the last ``depth`` samples,
publisher detection, sporadic heartbeats) and advanced subscriber (history of late-detected
publishers, recovery), with rmw_zenoh's settings, so a late joiner gets the last map at once.
Every other publisher is an advanced publisher too, with a cache of its last samples
(``mission_log.recovery_depth``) and no detection token nor heartbeat: a recorder restarted
after a crash asks for them (``subscribe(..., history=N)``) and loses nothing it missed.

Subscribers match ``<domain>/<topic>/**`` and accept any type hash of the expected type name
(Humble and Jazzy hashes differ); a sample of another type name, one that does not decode, or
a malformed attachment (also the key-named layout of old rmw_zenoh releases) is logged once
per topic with its size and error, counted, and dropped.

The default session is an embedded peer without multicast, listening on an ephemeral loopback
port and connecting to one hub endpoint (``tcp/127.0.0.1:7447``); ``connect`` or the
``ZENOH_CONFIG`` environment variable (a JSON5 file) selects a router instead. A session with
credentials (``EIS_ZENOH_USER`` and ``EIS_ZENOH_PASSWORD_FILE``) is a client of the hub
instead, so that every message passes the hub's access control (``services.bus.access``).

The codec (NumPy, rosbags' type store) is imported where a message is first encoded, decoded
or keyed, not with this module: the hub only routes, and without them it starts on a quarter
of the CPU (0.1 s instead of 0.4 s, at a moment of start-up when both cores are busy).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import queue
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import zenoh
import zenoh.ext

from services.bus.mission_log import recovery_depth
from services.bus.ros_graph import (
    PUBLISHER,
    SUBSCRIPTION,
    Distro,
    Entity,
    RosNode,
    ros_node_name,
)
from services.bus.schema import Topic

log = logging.getLogger(__name__)

DEFAULT_HUB = "tcp/127.0.0.1:7447"
ATTACHMENT_FORMAT = "<qqB"  # sequence number, source timestamp (ns), GID length
ATTACHMENT_SIZE = struct.calcsize(ATTACHMENT_FORMAT) + 16
ALIVE_PREFIX = "eis/@alive"
# zenoh-ext serialization of the string "sequence_number" (LEB128 length, bytes): how the
# key-named attachment of rmw_zenoh_cpp before Jazzy 0.2.4 / Humble 0.1.2 / Kilted 0.6.0 begins
OLD_ATTACHMENT_PREFIX = b"\x0fsequence_number"
# rmw_zenoh's period of the sporadic heartbeat of a RELIABLE + TRANSIENT_LOCAL publisher
# (release/jazzy/rmw_zenoh_cpp src/detail/rmw_publisher_data.cpp:49,123-131)
HEARTBEAT_S = 0.5


@dataclass(frozen=True)
class BusConfig:
    """Where a session connects, how it is addressed, and who it is.

    With ``user`` (and its ``password_file``) the session is a client of the hub: a peer
    would also link to other peers directly, past the hub's access control.
    """

    connect: tuple[str, ...] = (DEFAULT_HUB,)
    listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    mode: str = "peer"
    domain_id: int = 0
    config_file: str | None = None
    user: str | None = None
    password_file: str | None = None
    # a client waits this long for the hub (compose starts every container at once)
    connect_timeout_ms: int = 10_000
    # the ROS 2 distro of the peers: type hashes in keys and graph tokens (ros_graph); every
    # config made in a process takes EIS_ROS_DISTRO unless given one
    distro: Distro = field(default_factory=Distro.from_env)

    @classmethod
    def from_env(cls, connect: str | None = None, domain_id: int | None = None) -> BusConfig:
        """Config from CLI flags, then ``ZENOH_CONFIG`` / ``EIS_CONNECT`` / ``ROS_DOMAIN_ID``,
        the distro ``EIS_ROS_DISTRO`` (``ros_graph.DistroError`` if it cannot be spoken) and
        the credentials ``EIS_ZENOH_USER`` / ``EIS_ZENOH_PASSWORD_FILE``."""
        endpoint = connect or os.environ.get("EIS_CONNECT") or DEFAULT_HUB
        domain = domain_id if domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", 0))
        user = os.environ.get("EIS_ZENOH_USER") or None
        return cls(
            connect=tuple(e for e in endpoint.split(",") if e),
            mode="client" if user else "peer",
            domain_id=domain,
            config_file=os.environ.get("ZENOH_CONFIG") or None,
            user=user,
            password_file=os.environ.get("EIS_ZENOH_PASSWORD_FILE") or None,
            distro=Distro.from_env(),
        )

    def hub(self, endpoint: str) -> BusConfig:
        """The config of the hub (a Zenoh router) listening on ``endpoint``."""
        return BusConfig(connect=(), listen=(endpoint,), mode="router", domain_id=self.domain_id,
                         distro=self.distro)

    def zenoh_config(self) -> zenoh.Config:
        """The Zenoh configuration object for this session.

        ValueError if a user is named without a readable, non-empty password file.
        """
        if self.config_file:
            return zenoh.Config.from_file(self.config_file)
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        if self.mode == "client":
            conf.insert_json5("connect/timeout_ms", json.dumps(self.connect_timeout_ms))
        else:
            conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.user:
            auth = {"user": self.user, "password": self._password()}
            conf.insert_json5("transport/auth/usrpwd", json.dumps(auth))
        return conf

    def _password(self) -> str:
        if not self.password_file:
            raise ValueError(f"user {self.user!r} has no password file (EIS_ZENOH_PASSWORD_FILE)")
        try:
            with open(self.password_file, encoding="utf-8") as f:
                password = f.read().strip()
        except OSError as exc:
            raise ValueError(f"cannot read the password of {self.user!r}: {exc}") from None
        if not password:
            raise ValueError(f"the password file of {self.user!r} is empty: {self.password_file}")
        return password


def data_key(domain_id: int, topic_name: str, type_name: str,
             distro: Distro | None = None) -> str:
    """rmw_zenoh's data key of a topic, with the type hash of ``distro`` (default Jazzy's)
    (release/jazzy/rmw_zenoh_cpp src/detail/liveliness_utils.cpp:87-93)."""
    from services.bus import codec  # here, not at import: the module docstring's end

    name = topic_name.strip("/")
    type_hash = (distro or Distro()).type_hash(type_name)
    return f"{domain_id}/{name}/{codec.dds_type_name(type_name)}/{type_hash}"


def gid_for(node_name: str, topic_name: str) -> bytes:
    """A fixed 16-byte GID per (node, topic), for writers without a graph token (robot_io's
    cmd_vel to a robot, tests). Bus publishers carry rmw_zenoh's GID of their token instead."""
    return hashlib.sha256(f"{node_name}:{topic_name}".encode()).digest()[:16]


def pack_attachment(seq: int, source_ts_ns: int, gid: bytes) -> bytes:
    """rmw_zenoh's 33-byte attachment."""
    return struct.pack(ATTACHMENT_FORMAT, seq, source_ts_ns, 16) + gid


def unpack_attachment(raw: bytes) -> tuple[int, int, bytes]:
    """(sequence, source timestamp ns, GID) of an attachment; ValueError if malformed, with
    its own message for the key-named layout of old rmw_zenoh releases."""
    if raw.startswith(OLD_ATTACHMENT_PREFIX):
        raise ValueError("attachment in the key-named layout of rmw_zenoh_cpp before Jazzy "
                         "0.2.4 / Humble 0.1.2 / Kilted 0.6.0: not supported, upgrade the "
                         "sender's rmw_zenoh_cpp")
    if len(raw) != ATTACHMENT_SIZE:
        raise ValueError(f"attachment of {len(raw)} bytes, expected {ATTACHMENT_SIZE}")
    seq, ts_ns, gid_len = struct.unpack_from(ATTACHMENT_FORMAT, raw)
    if gid_len != 16:
        raise ValueError(f"attachment GID length {gid_len}, expected 16")
    return seq, ts_ns, raw[-16:]


@dataclass(frozen=True)
class Meta:
    """What arrived with a message besides its content."""

    topic: str
    key: str
    size: int
    receive_ns: int  # wall clock at receipt (the recorder's log_time)
    seq: int | None = None
    source_ts_ns: int | None = None
    gid: bytes | None = None


@dataclass(frozen=True)
class Received:
    """One decoded message and its metadata, as queued by an :class:`Inbox`."""

    topic: Topic
    msg: Any
    meta: Meta
    payload: bytes = field(repr=False, default=b"")


class Publisher:
    """Publishes messages of one topic, with rmw_zenoh's attachment.

    A TRANSIENT_LOCAL topic gets Zenoh's advanced publisher as rmw_zenoh declares it
    (release/jazzy/rmw_zenoh_cpp src/detail/rmw_publisher_data.cpp:118-132): a cache of the
    last ``depth`` samples, publisher detection (a liveliness token under ``@adv/pub``) and,
    when reliable, a sporadic heartbeat every 0.5 s for the subscribers' miss recovery.
    Any other topic gets an advanced publisher whose cache keeps the last
    ``mission_log.recovery_depth`` samples for a restarted recorder (sequence numbers, no
    token, no heartbeat), and a plain publisher on the same key that only tells whether
    someone listens (an advanced publisher has no matching status).
    """

    def __init__(self, session: zenoh.Session, topic: Topic, key: str, gid: bytes) -> None:
        self.topic = topic
        self.key = key
        self.gid = gid
        self._seq = 0
        self._lock = threading.Lock()
        from services.bus import codec  # once per publisher (module docstring's end)

        self._encode = codec.encode
        options: dict[str, Any] = {
            "congestion_control": (
                zenoh.CongestionControl.BLOCK if topic.qos.block else zenoh.CongestionControl.DROP
            ),
            "reliability": (
                zenoh.Reliability.RELIABLE if topic.qos.reliable else zenoh.Reliability.BEST_EFFORT
            ),
            "express": topic.qos.express,
        }
        self._advanced = topic.qos.transient_local
        self._matching: Any = None
        if self._advanced:
            miss = (zenoh.ext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=HEARTBEAT_S)
                    if topic.qos.reliable else zenoh.ext.MissDetectionConfig())
        else:  # sequence numbers only: a cache without them needs the session's timestamps
            miss = zenoh.ext.MissDetectionConfig()
            self._matching = session.declare_publisher(key, **options)
        self._pub: Any = zenoh.ext.declare_advanced_publisher(
            session, key, cache=zenoh.ext.CacheConfig(recovery_depth(topic)),
            sample_miss_detection=miss, publisher_detection=self._advanced, **options)

    def publish(self, msg: Any, source_ts_ns: int | None = None) -> bytes:
        """Encode and send ``msg``; returns the CDR payload that was sent.

        The attachment's source timestamp is the wall clock now, as rmw_zenoh's
        (``get_system_time_in_ns`` at publish, rmw_publisher_data.cpp:309), unless given.
        """
        if msg.__msgtype__ != self.topic.type:
            raise TypeError(f"{self.topic.name} carries {self.topic.type}, not {msg.__msgtype__}")
        payload = self._encode(msg)
        self.publish_raw(payload, source_ts_ns if source_ts_ns is not None else time.time_ns())
        return payload

    def matched(self) -> bool:
        """Whether Zenoh knows a subscriber of this key now (a put with none is dropped).

        An advanced publisher has no matching status; its cache serves whoever joins later.
        """
        return True if self._advanced else bool(self._matching.matching_status.matching)

    def publish_raw(self, payload: bytes, source_ts_ns: int) -> None:
        """Send an already encoded payload (replay)."""
        with self._lock:
            self._seq += 1
            attachment = pack_attachment(self._seq, source_ts_ns, self.gid)
            self._pub.put(payload, attachment=attachment)

    def undeclare(self) -> None:
        """Undeclare the Zenoh publisher (and the advanced one's cache and token)."""
        self._pub.undeclare()
        if self._matching is not None:
            self._matching.undeclare()


class Bus:
    """One Zenoh session of a node: typed publishers, subscribers, liveliness, ROS graph.

    Unless it is a router (the hub), the session is one rmw_zenoh node of the ROS graph,
    named after its authenticated identity (``config.user``; the only name the hub's access
    control lets it declare) or else ``node_name``: its node token is declared now, a
    publisher's or subscription's token with the endpoint (``graph`` lists them).

    Use as a context manager (or call :meth:`close`): an unclosed session keeps the
    interpreter alive at exit.
    """

    def __init__(self, config: BusConfig, node_name: str) -> None:
        self.config = config
        self.node_name = node_name
        self.decode_errors: Counter[str] = Counter()
        self._logged_errors: set[str] = set()
        self._session = zenoh.open(config.zenoh_config())
        self._subscribers: list[Any] = []
        self._publishers: dict[str, Publisher] = {}
        self._tokens: list[Any] = []
        self._closed = False
        self._codec: Any = None  # services.bus.codec, from the first subscribe
        self.ros: RosNode | None = None
        self.graph: list[Entity] = []  # the tokens this session declared, in order
        if config.mode != "router":
            zid = str(self._session.info.zid())
            name = ros_node_name(config.user or node_name)
            self.ros = RosNode(config.domain_id, zid, name, config.distro)
            self._declare_token(self.ros.node)

    def _declare_token(self, entity: Entity) -> None:
        self._tokens.append(self._session.liveliness().declare_token(entity.key))
        self.graph.append(entity)

    def _endpoint(self, kind: str, topic: Topic) -> Entity | None:
        return self.ros.endpoint(kind, topic) if self.ros is not None else None

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session (for the recorder's raw subscription)."""
        return self._session

    def publisher(self, topic: Topic) -> Publisher:
        """The publisher of ``topic`` (one per topic per bus)."""
        if topic.name not in self._publishers:
            key = data_key(self.config.domain_id, topic.name, topic.type, self.config.distro)
            entity = self._endpoint(PUBLISHER, topic)
            gid = entity.gid if entity else gid_for(self.node_name, topic.name)
            self._publishers[topic.name] = Publisher(self._session, topic, key, gid)
            if entity is not None:  # the token after the publisher, as rmw_zenoh (:161-165)
                self._declare_token(entity)
        return self._publishers[topic.name]

    def publish(self, topic: Topic, msg: Any, source_ts_ns: int | None = None) -> bytes:
        """Publish ``msg`` on ``topic``."""
        return self.publisher(topic).publish(msg, source_ts_ns)

    def subscribe(
        self, topic: Topic, callback: Callable[[Received], None], *, raw: bool = False,
        history: int = 0,
    ) -> None:
        """Call ``callback`` with each valid message of ``topic`` (in Zenoh's thread).

        With ``raw``, the message is not decoded (``Received.msg`` is None) but the type
        name is still checked; the recorder uses this. With ``history``, the publishers'
        caches are first asked for up to that many samples each (a restarted recorder gets
        what it missed). The subscription's graph token follows the subscriber, as rmw_zenoh
        (rmw_subscription_data.cpp:239-261).
        """
        from services.bus import codec

        self._codec = codec  # what _receive decodes with, per sample
        prefix = f"{self.config.domain_id}/{topic.key_name}/"
        expected_type = codec.dds_type_name(topic.type)

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                received = self._receive(topic, prefix, expected_type, sample, raw)
            except Exception as exc:  # never let a bad sample reach (or kill) the node
                self._bad_sample(topic, sample, exc)
                return
            if received is not None:
                callback(received)

        self._subscribers.append(self._declare_subscriber(topic, f"{prefix}**", on_sample,
                                                          history))
        entity = self._endpoint(SUBSCRIPTION, topic)
        if entity is not None:
            self._declare_token(entity)

    def _declare_subscriber(
        self, topic: Topic, key: str, on_sample: Callable[[zenoh.Sample], None],
        history_samples: int = 0,
    ) -> Any:
        """A plain subscriber, or for a TRANSIENT_LOCAL topic Zenoh's advanced subscriber as
        rmw_zenoh declares it (release/jazzy/rmw_zenoh_cpp src/detail/
        rmw_subscription_data.cpp:192-208): subscriber detection, the history of every
        publisher it detects (late joiners get the cached samples), heartbeat recovery when
        reliable. With ``history_samples``, an advanced subscriber that first asks every
        publisher's cache for that many samples."""
        if not topic.qos.transient_local:
            if history_samples <= 0:
                return self._session.declare_subscriber(key, on_sample)
            return zenoh.ext.declare_advanced_subscriber(
                self._session, key, on_sample,
                history=zenoh.ext.HistoryConfig(max_samples=history_samples))
        history = zenoh.ext.HistoryConfig(detect_late_publishers=True,
                                          max_samples=max(topic.qos.depth, history_samples))
        recovery = (zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True)
                    if topic.qos.reliable else None)
        return zenoh.ext.declare_advanced_subscriber(
            self._session, key, on_sample, history=history, recovery=recovery,
            subscriber_detection=True)

    def _receive(
        self, topic: Topic, prefix: str, expected_type: str, sample: zenoh.Sample, raw: bool
    ) -> Received | None:
        codec = self._codec
        key = str(sample.key_expr)
        rest = key[len(prefix) :].split("/")
        if len(rest) != 2:
            return None  # a longer topic sharing our prefix (e.g. /camera/image_raw/compressed)
        if rest[0] != expected_type:
            raise codec.CodecError(f"type {rest[0]} on a topic of {expected_type}")
        payload = sample.payload.to_bytes()
        seq = ts_ns = gid = None
        if sample.attachment is not None:
            seq, ts_ns, gid = unpack_attachment(sample.attachment.to_bytes())
        msg = None if raw else codec.decode(payload, topic.type)
        meta = Meta(topic.name, key, len(payload), time.time_ns(), seq, ts_ns, gid)
        return Received(topic, msg, meta, payload)

    def _bad_sample(self, topic: Topic, sample: zenoh.Sample, exc: Exception) -> None:
        self.decode_errors[topic.name] += 1
        count = self.decode_errors[topic.name]
        size = len(sample.payload.to_bytes())
        if topic.name not in self._logged_errors or count in (10, 100, 1000):
            self._logged_errors.add(topic.name)
            log.error(
                "dropped sample on %s (key %s, %d bytes): %s [%d dropped on this topic]",
                topic.name,
                sample.key_expr,
                size,
                exc,
                count,
            )

    def declare_alive(self) -> None:
        """Announce this node with a liveliness token (``eis/@alive/<node>``)."""
        self._tokens.append(self._session.liveliness().declare_token(self._alive_key()))

    def _alive_key(self, node: str | None = None) -> str:
        return f"{ALIVE_PREFIX}/{self.config.domain_id}/{node or self.node_name}"

    def alive_nodes(self, timeout_s: float = 1.0) -> set[str]:
        """Names of the nodes whose liveliness tokens are visible now."""
        names: set[str] = set()
        replies = self._session.liveliness().get(
            f"{ALIVE_PREFIX}/{self.config.domain_id}/*", timeout=timeout_s
        )
        for reply in replies:
            if reply.ok is not None:
                names.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        return names

    def wait_for_nodes(
        self, names: Iterable[str], timeout_s: float, stop: threading.Event | None = None
    ) -> set[str]:
        """Wait until every node in ``names`` is alive; returns those still missing."""
        wanted = set(names)
        deadline = time.monotonic() + timeout_s
        while True:
            missing = wanted - self.alive_nodes()
            if not missing or time.monotonic() > deadline or (stop and stop.is_set()):
                return missing
            time.sleep(0.05)

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for token in self._tokens:
            token.undeclare()
        for sub in self._subscribers:
            sub.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        self._session.close()


class Inbox:
    """A FIFO of received messages from several topics, consumed by the node's own loop.

    Zenoh calls back on its own threads; an inbox keeps the callbacks short and lets the
    node process messages one at a time, in arrival order.
    """

    def __init__(self, bus: Bus, topics: Iterable[Topic], maxsize: int = 0) -> None:
        self._queue: queue.Queue[Received] = queue.Queue(maxsize)
        for topic in topics:
            bus.subscribe(topic, self._queue.put)

    def get(self, timeout_s: float | None = None) -> Received | None:
        """The next message, or None after ``timeout_s``."""
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def drain(self) -> list[Received]:
        """Every message queued now."""
        items: list[Received] = []
        while True:
            try:
                items.append(self._queue.get_nowait())
            except queue.Empty:
                return items
