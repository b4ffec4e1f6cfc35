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
"""

from __future__ import annotations

import hashlib
import logging
import struct
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import zenoh

from services.bus import schema

log = logging.getLogger(__name__)

LOG_PREFIX = "eis/@log"
BATCH_BYTES = 4 * 1024 * 1024
SETTLE_S = 1.0
_FRAME = struct.Struct("<HIqq16s")  # name length, payload length, seq, source ts, gid
_NONE = -1


@dataclass(frozen=True)
class LogEntry:
    """One recorded message: its topic name, CDR payload and attachment fields."""

    topic: str
    payload: bytes
    seq: int | None = None
    source_ts_ns: int | None = None
    gid: bytes | None = None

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


class LogServer:
    """The recorder's side: keeps every stored message, answers restarted services."""

    def __init__(self, session: zenoh.Session, domain_id: int,
                 settled: Callable[[], bool] = lambda: True) -> None:
        self._entries: list[LogEntry] = []
        self._lock = threading.Lock()
        self._settled = settled
        self._prefix = f"{LOG_PREFIX}/{domain_id}"
        self._queryable = session.declare_queryable(f"{self._prefix}/**", self._on_query)
        self.served: dict[str, int] = {}

    def append(self, entry: LogEntry) -> None:
        """A message the recording now holds."""
        with self._lock:
            self._entries.append(entry)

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
