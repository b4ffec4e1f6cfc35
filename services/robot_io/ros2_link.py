"""The ros2 backend's Zenoh side: robot subscriptions, the cmd_vel publisher, discovery.

One Zenoh session (on ``EIS_ROS2_CONNECT``, by default robot_io's own endpoint) subscribes to
each configured robot stream and hands every sample, untouched, to a callback (the backend
queues it for :class:`~services.robot_io.ros2_intake.Ros2Intake`). Velocity commands are put
on one exact key with rmw_zenoh's 33-byte attachment (sequence, source timestamp, GID), which
rmw_zenoh subscribers require. A matching listener on that publisher tells whether anything
subscribes to it: when the robot's driver goes away (or listens on a key with another type
hash) the backend stops and reports it.

Type-hash discovery (``EIS_ROS2_TYPE_HASH=auto``): rmw_zenoh announces every subscription with
a liveliness token ``@ros2_lv/<domain>/.../MS/.../<mangled topic>/<dds type>/<hash>/<qos>``
(topic slashes replaced by ``%``). We watch those tokens and publish with the hash of the
robot's own cmd_vel subscriber, so Humble (``TypeHashNotSupported``), Jazzy and any other
distro match without configuration.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

from services.bus import codec
from services.bus.zenoh_bus import BusConfig, gid_for, pack_attachment
from services.robot_io import ros2_convert as conv
from services.robot_io.ros2_config import Ros2Config
from services.robot_io.ros2_intake import RawSample

log = logging.getLogger("robot_io.ros2")

LIVELINESS_PREFIX = "@ros2_lv"


def mangle(topic: str) -> str:
    """rmw_zenoh's liveliness spelling of a topic name (``/a/b`` -> ``%a%b``)."""
    return topic.replace("/", "%")


def subscriber_hash(token_key: str, domain: int, topic: str, type_name: str) -> str | None:
    """The type hash of a rmw_zenoh subscription token for ``topic`` of ``type_name``, if it is
    one (tolerant of the token layout differences between rmw_zenoh releases)."""
    parts = token_key.split("/")
    if len(parts) < 6 or parts[0] != LIVELINESS_PREFIX or parts[1] != str(domain):
        return None
    if "MS" not in parts[2:6]:
        return None
    dds, name = codec.dds_type_name(type_name), mangle(topic)
    for i in range(1, len(parts) - 1):
        if parts[i] == dds and parts[i - 1] == name:
            hash_seg = parts[i + 1]
            if hash_seg.startswith("RIHS01_") or hash_seg == "TypeHashNotSupported":
                return hash_seg
    return None


class Ros2Link:
    """Zenoh I/O with the robot (see the module docstring)."""

    def __init__(self, config: Ros2Config, on_sample: Callable[[RawSample], None]) -> None:
        self.config = config
        self.gid = gid_for("robot_io", config.robot_topic("cmd_vel"))
        self._session = zenoh.open(BusConfig(connect=config.connect).zenoh_config())
        self._lock = threading.Lock()
        self._seq = 0
        self._discovered: dict[str, str] = {}  # token key -> hash
        self._subs: list[object] = []
        self._pub: zenoh.Publisher | None = None
        self._listener: object | None = None
        self._matching = threading.Event()
        self.key = ""
        for stream in config.streams:
            self._subs.append(
                self._session.declare_subscriber(
                    config.subscribe_key(stream), self._callback(stream, on_sample)
                )
            )
        if config.key_format == "rmw_zenoh" and config.type_hash == "auto":
            self._subs.append(
                self._session.liveliness().declare_subscriber(
                    f"{LIVELINESS_PREFIX}/{config.domain}/**", self._on_token, history=True
                )
            )
        self._declare(config.resolve_hash(self.discovered_hash()))

    def _callback(
        self, stream: str, on_sample: Callable[[RawSample], None]
    ) -> Callable[[zenoh.Sample], None]:
        def on_zenoh(sample: zenoh.Sample) -> None:
            try:
                attachment = sample.attachment.to_bytes() if sample.attachment else None
                on_sample(
                    RawSample(
                        stream,
                        str(sample.key_expr),
                        sample.payload.to_bytes(),
                        attachment,
                        time.monotonic(),
                    )
                )
            except Exception:  # never let a bad sample kill Zenoh's thread
                log.exception("robot sample on %s could not be queued", sample.key_expr)

        return on_zenoh

    # --- cmd_vel -------------------------------------------------------------------------
    def _declare(self, type_hash: str) -> None:
        key = self.config.cmd_vel_key(type_hash)
        with self._lock:
            if key == self.key and self._pub is not None:
                return
            if self._pub is not None:
                self._pub.undeclare()
            self._matching.clear()
            self._pub = self._session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.DROP,
                reliability=zenoh.Reliability.RELIABLE,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
            )
            self._listener = self._pub.declare_matching_listener(self._on_matching)
            if self._pub.matching_status.matching:
                self._matching.set()
            self.key = key
        log.info("velocity commands go to %s", key)

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        if status.matching:
            self._matching.set()
        else:
            self._matching.clear()
            log.warning("nothing subscribes to %s any more", self.key)

    @property
    def matching(self) -> bool:
        """Whether a subscriber (the robot's driver) matches our cmd_vel key now."""
        return self._matching.is_set()

    def wait_matching(self, timeout_s: float) -> bool:
        return self._matching.wait(timeout_s)

    def publish_twist(self, v_m_s: float, w_rad_s: float, stamp_ns: int) -> None:
        """Send one velocity command (with rmw_zenoh's attachment)."""
        c = self.config
        msg = conv.twist_message(c.cmd_vel_type, v_m_s, w_rad_s, stamp_ns, c.base_frame)
        payload = codec.encode(msg)
        with self._lock:
            self._seq += 1
            if self._pub is not None:
                self._pub.put(
                    payload, attachment=pack_attachment(self._seq, time.time_ns(), self.gid)
                )

    # --- discovery ---------------------------------------------------------------------
    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        c = self.config
        found = subscriber_hash(key, c.domain, c.robot_topic("cmd_vel"), c.cmd_vel_type)
        if found is None:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._discovered.pop(key, None)
            else:
                self._discovered[key] = found
        log.info(
            "robot cmd_vel subscriber %s: %s",
            "gone" if sample.kind == zenoh.SampleKind.DELETE else "found",
            key,
        )

    def discovered_hash(self) -> str | None:
        """The type hash of a discovered robot cmd_vel subscriber (None if none)."""
        with self._lock:
            hashes = sorted(set(self._discovered.values()))
        if len(hashes) > 1:
            log.warning("cmd_vel subscribers with different type hashes: %s", hashes)
        return hashes[0] if hashes else None

    def refresh(self) -> None:
        """Re-key cmd_vel to the discovered subscriber's hash (auto mode), if it changed."""
        if self.config.type_hash == "auto" and self.config.key_format == "rmw_zenoh":
            self._declare(self.config.resolve_hash(self.discovered_hash()))

    def close(self) -> None:
        """Undeclare everything and close the session."""
        for sub in self._subs:
            try:
                sub.undeclare()  # type: ignore[attr-defined]
            except Exception:  # closing must not fail on a half-declared session
                pass
        with self._lock:
            if self._pub is not None:
                self._pub.undeclare()
                self._pub = None
        self._session.close()
