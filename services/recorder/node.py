"""The recorder service (``eis service recorder`` / ``eis record``): every topic to one MCAP file.

Inputs: every topic of :data:`services.bus.schema.TOPICS` (or those named by ``--topics``),
subscribed raw (payloads are stored as received). Output: an MCAP file in rosbag2's layout
(:mod:`services.bus.mcap_io`); no topics.

Only genuine messages are stored: a payload larger than its type's bound
(``limits.max_payload_bytes``) is refused in the callback, one that does not decode as its
topic's type is refused by the writer thread; both are logged once per kind and topic and
counted (``Recorder.rejected``, and in ``dropped``). Each message is stored with its
publisher's identity, the GID of rmw_zenoh's attachment (a channel per topic and publisher,
``publisher_gid`` in the channel's metadata; at most :data:`MAX_PUBLISHERS_PER_TOPIC`).
The GID is what the publisher declares, not an authenticated identity: Zenoh's samples carry
no authenticated sender (``Sample.source_info`` is empty unless the publisher sets it).

Every stored message is also kept in memory and served to a restarted service
(:mod:`services.bus.mission_log`). Zenoh callbacks only put samples on a queue; one writer
thread owns the file.

A recorder restarted after a crash (``--continue``, or ``EIS_RECOVER=1`` as ``eis up``'s
Supervisor starts it) never overwrites what was recorded: it continues in the next segment file
(``NAME.1.mcap``, ``NAME.2.mcap``, ... beside ``NAME.mcap``; ``mcap_io.next_segment_path``) and
serves the log from every segment. Its subscribers first ask each publisher's cache for its
last samples (``mission_log.recovery_depth``): a sample it finds already stored in an earlier
segment is skipped (:class:`Continuation`), one published before it subscribed (and at most
:data:`RECOVERED_MAX_AGE_S` before), or arriving behind a later sample of its publisher
(published while the subscription was on its way), is stored at its publish time, where the
lost life would have put it (or just after its publisher's earlier samples, if a lagging life
stored one of them later than that: :class:`PublisherOrder`), and a gap in a publisher's
sequence numbers (what no cache still held) is counted and logged as lost. The node declares
its liveliness token (``recorder``) once every subscriber is declared, so a launcher that waits
for it loses no message. SIGINT/SIGTERM stop it: the queue is drained (for at most
:data:`DRAIN_S`), the file finalised with its summary, and a one-line summary logged.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import logging
import os
import queue
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from services.bus import codec, schema
from services.bus.cli_args import add_bus_args, bus_config
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.limits import max_payload_bytes
from services.bus.mcap_io import (
    CHUNK_SPAN_NS,
    McapRecordingWriter,
    next_segment_path,
    recording_segments,
)
from services.bus.mission_log import LogEntry, LogServer, entries_from_recording, recovery_depth
from services.bus.node_runner import RECOVER_ENV, Rejections
from services.bus.schema import Topic
from services.bus.zenoh_bus import Bus, Received

log = logging.getLogger("recorder")

NODE_NAME = "recorder"
DRAIN_S = 1.0  # at a stop, time allowed to write what is queued (exit within 2 s)
MAX_BACKLOG_BYTES = 512 * 1024 * 1024  # queued payloads beyond this are dropped and counted
POLL_S = 0.1  # writer thread wake-up, to close chunks that have waited CHUNK_SPAN_NS
MAX_PUBLISHERS_PER_TOPIC = 16  # channels per topic; messages of further publishers are refused
# a sample published at most this long before the recorder subscribed came from a cache
RECOVERED_MAX_AGE_S = 120.0
_SEQ_MOD = 2**32  # MCAP stores sequence numbers in 32 bits


_EMPTY = object()  # the queue had nothing within POLL_S


@dataclass(frozen=True)
class Sample:
    """One received message as the writer thread needs it."""

    topic: Topic
    payload: bytes
    receive_ns: int
    source_ts_ns: int | None
    seq: int | None
    publisher: str = ""  # hex GID from the attachment ("" without one)


class PublisherOrder:
    """Where each publisher's samples were stored (log times by sequence number), so a sample
    stored late is put after every earlier sample of its publisher (pure).

    A recovered sample goes at its publish time, where a recorder that had not missed it would
    have put it; but an earlier sample of the same publisher may have been received (and
    stored at its receive time) after that instant, when the recorder was lagging before it
    was killed: then the recovered one goes just after it instead, so each topic still reads
    in its publisher's order.
    """

    def __init__(self) -> None:
        self._stored: dict[tuple[str, str], list[tuple[int, int]]] = {}

    def add(self, key: tuple[str, str], seq: int | None, log_ns: int) -> None:
        """Sample ``seq`` of publisher ``key`` (topic name, publisher GID hex) is stored at
        ``log_ns``."""
        if seq:
            self._stored.setdefault(key, []).append((seq % _SEQ_MOD, log_ns))

    def earliest_ns(self, key: tuple[str, str], seq: int | None) -> int:
        """The first log time after every stored sample of ``key`` sent before ``seq`` (0 if
        none or no sequence number)."""
        if not seq:
            return 0
        seq %= _SEQ_MOD
        before = [log_ns for s, log_ns in self._stored.get(key, ()) if s < seq]
        return max(before) + 1 if before else 0


class Continuation:
    """What a restarted recorder knows of the recording's earlier segments (pure).

    The identity of each stored message, so a copy that a publisher's cache sends again is
    not stored twice; and each publisher's last sequence number, so messages that no cache
    still held when the recorder came back (a gap before a publisher's next sample) are
    counted in ``lost`` and logged, never silently missing.
    """

    def __init__(self, stored: Iterable[LogEntry]) -> None:
        self.seen: set[tuple] = set()
        self.last_seq: dict[tuple[str, bytes], int] = {}
        self.duplicates = 0
        self.lost: Counter[str] = Counter()
        self.order = PublisherOrder()  # where the earlier segments put each publisher's samples
        for entry in stored:
            self.seen.add(entry.key())
            if entry.gid and entry.seq:
                pub = (entry.topic, entry.gid)
                self.last_seq[pub] = max(self.last_seq.get(pub, 0), entry.seq)
                self.order.add((entry.topic, entry.gid.hex()), entry.seq, entry.log_time_ns)

    def is_new(self, entry: LogEntry) -> bool:
        """Whether ``entry`` is not stored yet (a duplicate is counted); the first new sample
        of a publisher known from the earlier segments tells how many it sent in between."""
        entry = dataclasses.replace(entry, seq=None if entry.seq is None
                                    else entry.seq % _SEQ_MOD)
        if entry.key() in self.seen:
            self.duplicates += 1
            return False
        if entry.gid and entry.seq:
            last = self.last_seq.pop((entry.topic, entry.gid), None)
            if last is not None and entry.seq > last + 1:
                self.lost[entry.topic] += entry.seq - last - 1
                log.error("%d messages on %s were sent while no recorder stored them and no "
                          "publisher cache held them any more: lost (sequence %d after %d)",
                          entry.seq - last - 1, entry.topic, entry.seq, last)
        return True


class Recorder:
    """Queue between Zenoh callbacks and the thread that writes the MCAP file."""

    def __init__(self, writer: McapRecordingWriter, max_backlog_bytes: int = MAX_BACKLOG_BYTES):
        self.writer = writer
        self.max_backlog_bytes = max_backlog_bytes
        self.dropped: Counter[str] = Counter()  # backlog full, rejected, or a write failed
        self.rejected = Rejections("recorder")  # per kind: oversize, undecodable, publishers
        self.failed = threading.Event()  # the file cannot be written any more
        self._publishers: dict[str, set[str]] = {}
        self._queue: queue.SimpleQueue[Sample | None] = queue.SimpleQueue()
        self._backlog_bytes = 0
        self._unstored = 0  # queued or being written
        self._lock = threading.Lock()
        self._deadline: float | None = None
        self.discarded_at_stop = 0
        self._thread = threading.Thread(target=self._run, name="mcap-writer")
        self.log: LogServer | None = None  # serves what is stored to restarted services
        self.continuation: Continuation | None = None  # a restarted recorder's earlier segments
        self.subscribed_at_ns = 0  # wall clock when the subscriptions were declared
        self.recovered: Counter[str] = Counter()  # stored from publishers' caches
        # each publisher's newest sequence number stored in this life: a sample behind it
        # came late from the publisher's cache (see _write)
        self._newest_seq: dict[tuple[str, str], int] = {}
        self._order = PublisherOrder()  # what is stored, unless a continuation holds it

    def _publisher_order(self) -> PublisherOrder:
        """Where every segment so far stored each publisher's samples: a restarted
        recorder's continuation, which holds the earlier segments', grows with this life's."""
        return self.continuation.order if self.continuation is not None else self._order

    def settled(self) -> bool:
        """Nothing received is waiting to be stored."""
        with self._lock:
            return self._unstored == 0

    def start(self) -> None:
        """Start the writer thread."""
        self._thread.start()

    def on_message(self, received: Received) -> None:
        """Zenoh callback: queue the sample (or drop it when the backlog is full)."""
        size, topic = len(received.payload), received.topic
        if size > max_payload_bytes(topic.type):
            why = f"payload of {size} bytes exceeds the {max_payload_bytes(topic.type)} allowed"
            self._reject("oversize", topic.name, why)
            return
        with self._lock:
            if self._backlog_bytes + size > self.max_backlog_bytes or self.failed.is_set():
                self.dropped[received.topic.name] += 1  # dropped: callbacks never block
                return
            self._backlog_bytes += size
            self._unstored += 1
        meta = received.meta
        publisher = meta.gid.hex() if meta.gid else ""
        self._queue.put(Sample(received.topic, received.payload, meta.receive_ns,
                               meta.source_ts_ns, meta.seq, publisher))

    def stop(self, drain_s: float = DRAIN_S) -> None:
        """Write what is queued (for at most ``drain_s``), finalise the file, join the thread."""
        self._deadline = time.monotonic() + drain_s
        self._queue.put(None)
        self._thread.join()

    def _run(self) -> None:
        try:
            self._loop()
        except Exception:
            log.exception("writer thread failed: the recording stops here")
            self.failed.set()
        finally:
            try:
                self.writer.close()
            except Exception:
                log.exception("could not finalise %s", self.writer.path)
                self.failed.set()

    def _loop(self) -> None:
        while True:
            try:
                sample = self._queue.get(timeout=POLL_S)
            except queue.Empty:
                sample = _EMPTY
            if sample is None:
                return  # the stop sentinel: everything queued before it is handled
            if isinstance(sample, Sample):
                with self._lock:
                    self._backlog_bytes -= len(sample.payload)
                try:
                    if self._deadline is not None and time.monotonic() > self._deadline:
                        self._discard(sample)
                        continue
                    self._write(sample)
                finally:
                    with self._lock:
                        self._unstored -= 1
            pending = self.writer.pending_since_ns
            if pending is not None and time.time_ns() - pending >= CHUNK_SPAN_NS:
                self.writer.flush()  # idle or slow topics: still lose at most ~1 s on a kill

    def _discard(self, sample: Sample) -> None:
        if not self.discarded_at_stop:
            log.warning("stop: drain took over %.1f s, dropping the rest of the queue", DRAIN_S)
        self.discarded_at_stop += 1
        self._count_drop(sample.topic.name)

    def _count_drop(self, topic_name: str) -> None:
        with self._lock:  # callbacks count drops too, from Zenoh's threads
            self.dropped[topic_name] += 1

    def _reject(self, kind: str, topic_name: str, why: str) -> None:
        with self._lock:
            self.dropped[topic_name] += 1
            self.rejected.reject(kind, topic_name, why)

    def _genuine(self, sample: Sample) -> bool:
        """Whether the sample decodes as its topic's type and its publisher fits (else
        rejected): only these are stored."""
        try:
            codec.decode(sample.payload, sample.topic.type)
        except codec.CodecError as exc:
            self._reject("undecodable", sample.topic.name, str(exc))
            return False
        known = self._publishers.setdefault(sample.topic.name, set())
        if sample.publisher not in known:
            if len(known) >= MAX_PUBLISHERS_PER_TOPIC:
                self._reject("publishers", sample.topic.name,
                             f"more than {MAX_PUBLISHERS_PER_TOPIC} publishers")
                return False
            known.add(sample.publisher)
        return True

    def _write(self, sample: Sample) -> None:
        publish_ns = sample.source_ts_ns
        if publish_ns is None or not 0 <= publish_ns < 2**64:
            publish_ns = sample.receive_ns
        if not self._genuine(sample):
            return
        log_ns = sample.receive_ns
        recovered = 0 < self.subscribed_at_ns - publish_ns <= RECOVERED_MAX_AGE_S * 1e9
        # Published just after the subscriptions were declared but before they reached the
        # publisher, a sample comes only from the cache, after later live ones of the same
        # publisher: behind that publisher's newest stored sequence number, it is late too
        key = (sample.topic.name, sample.publisher)
        if sample.publisher and sample.seq:
            newest = self._newest_seq.get(key, 0)
            recovered = recovered or (sample.seq < newest and publish_ns <= log_ns)
            self._newest_seq[key] = max(newest, sample.seq)
        if recovered:  # where the recorder that missed it would have stored it, and never
            # before an earlier sample of its publisher (PublisherOrder)
            log_ns = max(publish_ns, self._publisher_order().earliest_ns(key, sample.seq))
        entry = LogEntry(sample.topic.name, sample.payload, sample.seq, sample.source_ts_ns,
                         bytes.fromhex(sample.publisher) if sample.publisher else None, log_ns)
        if self.continuation is not None and not self.continuation.is_new(entry):
            return
        try:
            self.writer.write(sample.topic, sample.payload, log_ns, publish_ns,
                              sample.seq or 0, sample.publisher)
        except ValueError as exc:  # a bad sample: count it, keep recording
            if not self.dropped[sample.topic.name]:
                log.error("dropped a message on %s: %s", sample.topic.name, exc)
            self._count_drop(sample.topic.name)
            return
        if recovered:
            self.recovered[sample.topic.name] += 1
        self._publisher_order().add(key, sample.seq, log_ns)
        if self.log is not None:
            self.log.append(entry)


def default_output(now: dt.datetime) -> Path:
    """``recordings/runs/<UTC timestamp>/recording.mcap`` for a recording started at ``now``."""
    stamp = now.astimezone(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path("recordings") / "runs" / stamp / "recording.mcap"


def select_topics(names: Sequence[str] | None) -> tuple[Topic, ...]:
    """The topics to record: all of the schema, or those named (KeyError names a bad one)."""
    if not names:
        return schema.TOPICS
    return tuple(schema.topic(name) for name in names)


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The recorder's flags."""
    parser = argparse.ArgumentParser(
        prog="eis record", description="Record every project topic to an MCAP file."
    )
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=None,
        help="MCAP file to write (default recordings/runs/<UTC timestamp>/recording.mcap)",
    )
    parser.add_argument(
        "--topics", nargs="+", default=None, metavar="TOPIC", help="record only these topics"
    )
    parser.add_argument(
        "--continue", dest="resume", action="store_true",
        help="a restarted recorder: continue the recording at --output in its next segment "
             f"(NAME.1.mcap, ...) and serve the log from every segment ({RECOVER_ENV}=1 too)",
    )
    parser.add_argument(
        "--metadata", action="append", default=[], metavar="NAME=JSON",
        help="write an MCAP metadata record NAME from a JSON object of strings (repeatable)",
    )
    add_bus_args(parser)
    return parser.parse_args(argv)


def parse_metadata(items: list[str]) -> dict[str, dict[str, str]]:
    """``NAME=JSON`` flags -> metadata records; ValueError names a bad one."""
    records: dict[str, dict[str, str]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        try:
            data = json.loads(text) if sep else None
        except json.JSONDecodeError as exc:
            raise ValueError(f"--metadata {name}: not JSON: {exc}") from None
        if not name or not isinstance(data, dict):
            raise ValueError(f"--metadata wants NAME={{json object}}, got {item[:60]!r}")
        records[name] = {str(k): v if isinstance(v, str) else json.dumps(v)
                         for k, v in data.items()}
    return records


def main(argv: list[str]) -> int:
    """Record until SIGINT/SIGTERM; 0 on a clean stop, 1 if the file could not be written."""
    args = parse_args(argv)
    setup_logging("recorder")
    stop = stop_on_signals()
    try:
        topics = select_topics(args.topics)
        metadata = parse_metadata(args.metadata)
    except KeyError as exc:
        log.error("%s", exc.args[0])
        return 2
    except ValueError as exc:
        log.error("%s", exc)
        return 2
    now = dt.datetime.now(dt.UTC)
    base: Path = args.output or default_output(now)
    started = time.monotonic()
    resume = args.resume or os.environ.get(RECOVER_ENV) == "1"
    output = next_segment_path(base) if resume else base
    earlier = [p for p in recording_segments(base) if p.exists()] if output != base else []
    entries = load_earlier(base, earlier)
    try:
        if output.exists():  # e.g. a restarted container: keep what the last run recorded
            kept = output.with_name(f"{output.stem}.{now:%Y%m%dT%H%M%SZ}{output.suffix}")
            output.rename(kept)
            log.warning("%s existed: moved it to %s", output, kept)
        writer = McapRecordingWriter(output)
        for name, data in metadata.items():
            writer.add_metadata(name, data)
        if earlier:
            writer.add_metadata("eis.segment", {"index": str(len(earlier)),
                                                "continues": json.dumps([p.name for p in earlier])})
    except OSError as exc:
        log.error("cannot write %s: %s", output, exc)
        return 1
    recorder = Recorder(writer)
    if earlier:
        recorder.continuation = Continuation(entries)
    recorder.start()
    try:
        bus = Bus(bus_config(args), NODE_NAME)
    except Exception as exc:  # a bad endpoint or config file: say so, no traceback
        log.error("cannot open the Zenoh session: %s", exc)
        recorder.stop()
        return 1
    try:
        with bus:
            recorder.log = LogServer(bus.session, bus.config.domain_id, recorder.settled,
                                     entries)
            recorder.subscribed_at_ns = time.time_ns()
            for topic in topics:  # each first asks the publishers' caches for what it missed
                bus.subscribe(topic, recorder.on_message, raw=True, history=recovery_depth(topic))
            bus.declare_alive()  # only now: a launcher waiting for us loses nothing
            if earlier:
                log.info("recorder recovered from %d logged messages of %d earlier segment(s) "
                         "in %.2f s: continuing the recording in %s", len(entries), len(earlier),
                         time.monotonic() - started, output)
            else:
                log.info("recording %d topics to %s", len(topics), output)
            while not stop.wait(0.2) and not recorder.failed.is_set():
                pass
    finally:
        recorder.stop()
    elapsed_s = time.monotonic() - started
    dropped = sum(recorder.dropped.values())
    log.info(
        "recorded %d messages (%.1f MB) in %.1f s to %s (%.1f MB on disk, %d chunks)%s",
        writer.message_count,
        writer.payload_bytes / 1e6,
        elapsed_s,
        output,
        output.stat().st_size / 1e6 if output.exists() else 0.0,
        writer.chunk_count,
        f"; dropped {dropped}: {dict(recorder.dropped)}" if dropped else "",
    )
    if recorder.rejected.counts:
        log.warning("rejected (not stored): %s", dict(recorder.rejected.counts))
    if recorder.recovered:
        log.info("recovered from publishers' caches: %s", dict(recorder.recovered))
    cont = recorder.continuation
    if cont is not None and (cont.duplicates or cont.lost):
        log.log(logging.ERROR if cont.lost else logging.INFO,
                "earlier segments: %d cached copies skipped; lost while down: %s",
                cont.duplicates, dict(cont.lost) or "none")
    return 1 if recorder.failed.is_set() else 0


def load_earlier(base: Path, earlier: list[Path]) -> list[LogEntry]:
    """The log entries of the earlier segments of ``base`` (none if there are none); what
    cannot be read is logged (``entries_from_recording``), never a crash."""
    if not earlier:
        return []
    try:
        return entries_from_recording(base)
    except OSError as exc:
        log.error("cannot read the earlier segments of %s (%s): the log starts afresh", base,
                  exc)
        return []


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
