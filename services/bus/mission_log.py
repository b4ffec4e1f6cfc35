"""The mission's log as a service that restarts reads it: every message recorded so far.

The recording is the mission's durable log, but a file being written holds its last chunk in
memory. So the recorder also keeps what it stored in memory and answers a Zenoh query on
``eis/@log/<domain>/<identity>/**`` with the messages of the topics that identity reads or
publishes (``services.bus.schema``), in recording order, in batches of about
``BATCH_BYTES`` (reply ``k`` on ``.../<identity>/<k>``). Only that identity's own key may be
queried (``services.bus.access``), so a service gets nothing it could not subscribe to.
Before answering, the recorder lets what it has received but not yet stored land (up to
``SETTLE_S``), so a restarted service that subscribed before asking misses nothing: what
reaches both its live subscription and the log is recognised by (topic, publisher, sequence,
payload) and handled once (``services.bus.node_runner``).

A recorder that is restarted after a crash (``eis up``'s Supervisor) continues the recording
in a new segment and serves the log from every segment (:func:`entries_from_recording`), so a
service restarted later rebuilds from the whole mission. What its first life had received but
not yet stored (the chunk in progress, its queue), and what was published while no recorder
ran, it gets from the publishers: every publisher keeps its last :func:`recovery_depth`
samples (Zenoh's advanced publisher cache) and the restarted recorder's subscribers ask for
them (advanced subscriber history); meanwhile a lockstep robot holds still
(:class:`services.bus.node_runner.RecorderWatch`), so little is published.
"""

from __future__ import annotations

import bisect
import hashlib
import logging
import os
import struct
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from services.bus import schema

log = logging.getLogger(__name__)

LOG_PREFIX = "eis/@log"
BATCH_BYTES = 4 * 1024 * 1024
SETTLE_S = 1.0
_FRAME = struct.Struct("<HIqq16s")  # name length, payload length, seq, source ts, gid
_NONE = -1

# Samples every publisher keeps for a restarted recorder (Zenoh's advanced publisher cache),
# per type: what the recorder may lose on a kill -9 is its chunk in progress (at most
# mcap_io.CHUNK_SPAN_NS = 1 s of log time, or 4 MiB: two images) and its queue, plus what is
# sent before a lockstep robot notices and holds. Measured peaks of a lockstep paper_fig10
# mission on 2 cores (per wall second): 113 scans, /tf, /odom and /clock, 6 images and depth
# images, 11 maps, 5 commands (4 of them heartbeats), so each depth covers several seconds
# at several times those rates; memory: 16 x 2.1 MB of images in robot_io.
RECOVERY_DEPTH = 1024
RECOVERY_DEPTH_BY_TYPE = {"sensor_msgs/msg/Image": 16, "nav_msgs/msg/OccupancyGrid": 64}


def recovery_depth(topic: schema.Topic) -> int:
    """How many of its last samples each publisher of ``topic`` keeps for the recorder."""
    return max(RECOVERY_DEPTH_BY_TYPE.get(topic.type, RECOVERY_DEPTH), topic.qos.depth)


@dataclass(frozen=True)
class LogEntry:
    """One recorded message: its topic name, CDR payload and attachment fields."""

    topic: str
    payload: bytes
    seq: int | None = None
    source_ts_ns: int | None = None
    gid: bytes | None = None
    # where the recording puts it (the recorder's order); not sent to clients
    log_time_ns: int = field(default=0, compare=False)

    def key(self) -> tuple:
        """What identifies this very message on a live subscription too."""
        return (self.topic, self.gid, self.seq, hashlib.blake2b(self.payload,
                                                                digest_size=16).digest())


def pack(entries: Iterable[LogEntry]) -> bytes:
    """Entries as one blob (frames of header, topic name, payload)."""
    out = bytearray()
    for e in entries:
        name = e.topic.encode()
        out += _FRAME.pack(len(name), len(e.payload), _NONE if e.seq is None else e.seq,
                           _NONE if e.source_ts_ns is None else e.source_ts_ns,
                           (e.gid or b"").ljust(16, b"\0")[:16])
        out += name + e.payload
    return bytes(out)


def unpack(blob: bytes) -> list[LogEntry]:
    """The entries of a blob; ValueError if it is cut short."""
    entries, i = [], 0
    while i < len(blob):
        if i + _FRAME.size > len(blob):
            raise ValueError("log blob cut inside a frame header")
        n_name, n_payload, seq, ts, gid = _FRAME.unpack_from(blob, i)
        i += _FRAME.size
        if i + n_name + n_payload > len(blob):
            raise ValueError("log blob cut inside a frame")
        name = blob[i:i + n_name].decode()
        payload = bytes(blob[i + n_name:i + n_name + n_payload])
        i += n_name + n_payload
        entries.append(LogEntry(name, payload, None if seq == _NONE else seq,
                                None if ts == _NONE else ts, None if gid == bytes(16) else gid))
    return entries


def topics_of(identity: str) -> set[str]:
    """The topics a restarted ``identity`` needs: what it reads and what it published."""
    return {t.name for t in (*schema.read_by(identity), *schema.owned_by(identity))}


def batches(entries: list[LogEntry], limit: int = BATCH_BYTES) -> list[bytes]:
    """Entries packed into blobs of about ``limit`` bytes (at least one entry each)."""
    out, current, size = [], [], 0
    for e in entries:
        if current and size + len(e.payload) > limit:
            out.append(pack(current))
            current, size = [], 0
        current.append(e)
        size += len(e.payload) + _FRAME.size + len(e.topic)
    if current:
        out.append(pack(current))
    return out


def entries_from_recording(path: str | os.PathLike[str]) -> list[LogEntry]:
    """Every message of the recording at ``path`` (all its segments, a file cut short by a
    crash included) as log entries, in recording order: what a restarted recorder serves.

    A segment that is not MCAP is left out and corruption found while reading ends the list
    there, each one logged error: the log keeps what could be read.
    """
    from services.bus.mcap_io import RecordingError, merge_segments, read_file, recording_segments

    streams = []
    for segment in recording_segments(path):
        try:
            streams.append(read_file(segment, warn=False))
        except RecordingError as exc:
            log.error("left out of the log: %s", exc)
    entries: list[LogEntry] = []
    try:
        for s in merge_segments(streams):
            m = s.message
            entries.append(LogEntry(m.topic.name, m.payload, s.sequence or None,
                                    m.publish_time_ns, bytes.fromhex(s.publisher)
                                    if _is_gid(s.publisher) else None, m.log_time_ns))
    except RecordingError as exc:
        log.error("the log of %s stops at message %d: %s", path, len(entries), exc)
    return entries


def _is_gid(text: str) -> bool:
    try:
        return len(bytes.fromhex(text)) == 16
    except ValueError:
        return False


class LogServer:
    """The recorder's side: keeps every stored message, answers restarted services.

    ``entries`` are those of earlier segments (a restarted recorder); an entry whose log time
    is before the last one's (a sample recovered from a publisher's cache, stored at its
    publish time) is put in log-time order.
    """

    def __init__(self, session: zenoh.Session, domain_id: int,
                 settled: Callable[[], bool] = lambda: True,
                 entries: Iterable[LogEntry] = ()) -> None:
        self._entries: list[LogEntry] = list(entries)
        self._lock = threading.Lock()
        self._settled = settled
        self._prefix = f"{LOG_PREFIX}/{domain_id}"
        self._queryable = session.declare_queryable(f"{self._prefix}/**", self._on_query)
        self.served: dict[str, int] = {}

    def append(self, entry: LogEntry) -> None:
        """A message the recording now holds."""
        with self._lock:
            if self._entries and entry.log_time_ns < self._entries[-1].log_time_ns:
                bisect.insort_right(self._entries, entry, key=lambda e: e.log_time_ns)
            else:
                self._entries.append(entry)

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)

    def _on_query(self, query: Any) -> None:
        key = str(query.key_expr)
        identity = key[len(self._prefix) + 1:].split("/", 1)[0]
        if identity not in schema.IDENTITIES:
            log.warning("log query for unknown identity %r ignored", identity)
            return
        deadline = time.monotonic() + SETTLE_S
        while not self._settled() and time.monotonic() < deadline:
            time.sleep(0.02)
        wanted = topics_of(identity)
        with self._lock:
            entries = [e for e in self._entries if e.topic in wanted]
        for k, blob in enumerate(batches(entries) or [b""]):  # an empty log is an answer
            query.reply(f"{self._prefix}/{identity}/{k}", blob)
        self.served[identity] = self.served.get(identity, 0) + 1
        log.info("served %d logged messages to a restarted %s", len(entries), identity)

    def close(self) -> None:
        """Undeclare the queryable."""
        self._queryable.undeclare()


def fetch(session: zenoh.Session, domain_id: int, identity: str,
          timeout_s: float = 30.0) -> list[LogEntry] | None:
    """Every logged message ``identity`` needs, in recording order; None if no recorder
    answered (nothing to recover from)."""
    replies = session.get(f"{LOG_PREFIX}/{domain_id}/{identity}/**",
                          consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout_s)
    parts: list[tuple[int, bytes]] = []
    answered = False
    for reply in replies:
        if reply.ok is None:
            log.error("log query failed: %s", reply.err.payload.to_string())
            continue
        answered = True
        index = int(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        parts.append((index, reply.ok.payload.to_bytes()))
    if not answered:
        return None
    return [e for _, blob in sorted(parts) for e in unpack(blob)]
