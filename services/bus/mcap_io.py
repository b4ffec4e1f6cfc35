"""MCAP recordings in rosbag2's layout: writing, reading (also after a kill -9), and a summary.

Layout, as rosbag2 writes it, so Foxglove, ``ros2 bag`` and ``rosbags`` open our files: profile
``ros2``; one schema per message type, name ``pkg/msg/Type``, encoding ``ros2msg``, data the
concatenated ``.msg`` text (:func:`codec.msgdef`); one channel per topic, topic the ROS name
(``/scan``), message encoding ``cdr``, metadata ``offered_qos_profiles`` and
``topic_type_hash``; log_time = receive time (ns), publish_time = source stamp (ns). A message
whose publisher is known (the GID of rmw_zenoh's attachment) goes to the channel of its
(topic, publisher), whose metadata also holds ``publisher_gid``: a topic written by two
publishers has two channels (MCAP and rosbag2 readers merge them by topic).

When the writer closes it adds rosbag2's own metadata record, as rosbag2_storage_mcap does
(``MCAPStorage::update_metadata``, ros2/rosbag2 ``rosbag2_storage_mcap/src/mcap_storage.cpp``:
a Metadata record named ``rosbag2`` whose ``serialized_metadata`` is the YAML of
``rosbag2_storage::BagMetadata`` version 9, as ``rosbag2_storage/yaml.hpp`` encodes it, plus
``ROS_DISTRO``): storage id, duration, start, message counts per topic with type, QoS and
type hash, the file, and the ROS distro of the bus (``EIS_ROS_DISTRO``).

Chunks are zstd-compressed and closed when they hold :data:`CHUNK_SIZE_BYTES` of messages or
span :data:`CHUNK_SPAN_NS` of log time, whichever comes first, and the file is flushed after
each chunk, so a process killed with SIGKILL loses at most the chunk in progress (under a
second of data). :func:`read_recording` reads such a file: it finds no summary section, warns
once, and returns every complete message, including those in the complete zstd blocks of a
partly written last chunk.

A recorder restarted after a crash continues the recording in a new *segment* file next to the
first: ``NAME.mcap``, then ``NAME.1.mcap``, ``NAME.2.mcap``, ... (:func:`next_segment_path`).
Every reader here opens a recording as all its segments (:func:`recording_segments`): their
messages merged in log-time order, a message stored in two segments (its topic, publisher GID
and sequence, or without a publisher its payload and publish time) yielded once, from the
segment that comes first in that order. A path that names one segment (``NAME.1.mcap``)
reads that file alone.

Channels whose topic is not in :mod:`services.bus.schema` (or whose schema name differs from
the table's type) are *yielded*, with an ad-hoc :class:`Topic` built from the channel topic and
the schema name (one warning per channel), so tools can show and replay foreign recordings;
callers that only want contract topics filter with ``topic in schema.TOPICS`` or ``topics=``.
Channels that cannot hold ROS 2 messages (no schema, or an encoding other than ``cdr`` /
``ros2msg``) are skipped with one warning each.
"""

from __future__ import annotations

import hashlib
import heapq
import io
import logging
import os
import re
import struct
import zlib
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, NamedTuple

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.writer import CompressionType, Writer

from services.bus import codec, schema
from services.bus.ros_graph import Distro, DistroError
from services.bus.schema import Topic

log = logging.getLogger(__name__)

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
LIBRARY = "eis-testbed recorder (mcap-python)"

# At the testbed's heaviest load (100 Hz LaserScan of 1081 beams + 10 Hz 640x480 rgb8 images,
# ~10 MB/s) a 4 MiB chunk closes every ~0.4 s; the span limit bounds the loss at low rates.
# zstd's window at its default level is 2-8 MiB, so larger chunks would not compress better.
CHUNK_SIZE_BYTES = 4 * 1024 * 1024
CHUNK_SPAN_NS = 1_000_000_000

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, two times
_UINT64 = 2**64
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)


class RecordingError(Exception):
    """A file that is not a readable MCAP recording (missing, garbage, or corrupt)."""


def qos_profiles_yaml(topic: Topic) -> str:
    """rosbag2's ``offered_qos_profiles`` channel metadata for ``topic`` (one profile).

    Durations are 0/0 (``RMW_DURATION_UNSPECIFIED``); history keep-last, depth 10, durability
    volatile, liveliness automatic, as rmw_zenoh offers by default.
    """
    reliability = 1 if topic.qos.reliable else 2  # RELIABLE / BEST_EFFORT
    zero = "\n    sec: 0\n    nsec: 0"
    return (
        "- history: 1\n  depth: 10\n"
        f"  reliability: {reliability}\n  durability: 2\n"
        f"  deadline:{zero}\n  lifespan:{zero}\n  liveliness: 1\n"
        f"  liveliness_lease_duration:{zero}\n  avoid_ros_namespace_conventions: false"
    )


ROSBAG2_RECORD = "rosbag2"  # rosbag2_storage_mcap's metadata record name
ROSBAG2_METADATA_VERSION = 9  # rosbag2_storage BagMetadata::version on Jazzy


def _yaml(value: object, indent: int = 0) -> str:
    """A small YAML emitter for rosbag2's metadata: dicts, lists, str, int, bool."""
    pad = " " * indent
    if isinstance(value, dict):
        if not value:
            return " {}\n"
        return "\n" + "".join(f"{pad}{k}:{_yaml(v, indent + 2)}" for k, v in value.items())
    if isinstance(value, list):
        if not value:
            return " []\n"
        items = ""
        for item in value:
            body = _yaml(item, indent + 2)
            if body.startswith("\n"):  # a mapping: its first key follows the dash
                items += f"{pad}- " + body[1 + indent + 2:]
            else:
                items += f"{pad}-{body}"
        return "\n" + items
    if isinstance(value, bool):
        return f" {str(value).lower()}\n"
    if isinstance(value, int):
        return f" {value}\n"
    return " " + '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"\n'


def _qos_v9(topic: Topic) -> dict[str, object]:
    """One offered QoS profile as rosbag2 9 writes it (``rosbag2_storage/src/qos.cpp``)."""
    zero = {"sec": 0, "nsec": 0}
    return {"history": "keep_last", "depth": topic.qos.depth,
            "reliability": "reliable" if topic.qos.reliable else "best_effort",
            "durability": "transient_local" if topic.qos.transient_local else "volatile",
            "deadline": zero, "lifespan": zero, "liveliness": "automatic",
            "liveliness_lease_duration": zero, "avoid_ros_namespace_conventions": False}


def rosbag2_metadata(file_name: str, topics: list[tuple[Topic, int]], start_ns: int,
                     end_ns: int, ros_distro: str) -> str:
    """rosbag2's ``serialized_metadata`` YAML (``convert<BagMetadata>::encode``)."""
    duration = {"nanoseconds": max(0, end_ns - start_ns)}
    start = {"nanoseconds_since_epoch": start_ns}
    count = sum(n for _, n in topics)
    entries = [{"topic_metadata": {"name": t.name, "type": t.type,
                                   "serialization_format": MESSAGE_ENCODING,
                                   "offered_qos_profiles": [_qos_v9(t)],
                                   "type_description_hash": codec.type_hash(t.type)},
                "message_count": n} for t, n in topics]
    node = {"version": ROSBAG2_METADATA_VERSION, "storage_identifier": "mcap",
            "duration": duration, "starting_time": start, "message_count": count,
            "topics_with_message_count": entries, "compression_format": "",
            "compression_mode": "", "relative_file_paths": [file_name],
            "files": [{"path": file_name, "starting_time": start, "duration": duration,
                       "message_count": count}],
            "custom_data": {}, "ros_distro": ros_distro}
    return _yaml(node).lstrip("\n")


def _bus_distro() -> str:
    """The distro of the bus configuration (``EIS_ROS_DISTRO``), as the recorder runs."""
    try:
        return Distro.from_env().name
    except DistroError:
        return Distro().name


class McapRecordingWriter:
    """Writes CDR payloads of contract topics to an MCAP file in rosbag2's layout.

    Schemas and channels are registered on a topic's first message. Use as a context manager
    or call :meth:`close`, which writes the summary section (statistics, chunk and message
    indexes) that seeking readers need.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size_bytes: int = CHUNK_SIZE_BYTES,
        chunk_span_ns: int = CHUNK_SPAN_NS,
    ) -> None:
        if chunk_size_bytes <= 0 or chunk_span_ns <= 0:
            raise ValueError("chunk_size_bytes and chunk_span_ns must be positive")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        # the mcap writer never closes a chunk itself: we do, and flush the file each time
        self._mcap = Writer(self._file, chunk_size=2**62, compression=CompressionType.ZSTD)
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._file.flush()  # a header on disk: a recorder killed at once leaves a valid stub
        self._chunk_size_bytes = chunk_size_bytes
        self._chunk_span_ns = chunk_span_ns
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[tuple[str, str], int] = {}
        self._chunk_bytes = 0
        self._chunk_start_ns: int | None = None
        self._closed = False
        self.message_count = 0
        self.payload_bytes = 0
        self.chunk_count = 0
        # for the rosbag2 record: messages per topic, first and last log time
        self._counts: dict[str, tuple[Topic, int]] = {}
        self._span_ns: tuple[int, int] | None = None

    def __enter__(self) -> McapRecordingWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType
    ) -> None:
        self.close()

    @property
    def pending_since_ns(self) -> int | None:
        """Log time of the first message of the chunk in progress (None if it is empty)."""
        return self._chunk_start_ns

    def write(
        self,
        topic: Topic,
        payload: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int,
        sequence: int = 0,
        publisher: str = "",
    ) -> None:
        """Append one message; ValueError (nothing written) on a closed writer or bad input.

        ``sequence`` is stored modulo 2**32 (MCAP's field is 32 bits); ``publisher`` (e.g. the
        hex GID) selects the topic's channel of that publisher ("" = unknown).
        """
        if self._closed:
            raise ValueError(f"{self.path}: write after close")
        if not isinstance(topic, Topic):
            raise ValueError(f"topic must be a schema.Topic, not {type(topic).__name__}")
        if not isinstance(payload, bytes | bytearray | memoryview):
            raise ValueError(f"{topic.name}: payload must be bytes, not {type(payload).__name__}")
        for name, value in (("log_time_ns", log_time_ns), ("publish_time_ns", publish_time_ns)):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < _UINT64:
                raise ValueError(f"{topic.name}: {name}={value!r} is not an uint64 of ns")
        if isinstance(sequence, bool) or not isinstance(sequence, int):
            raise ValueError(f"{topic.name}: sequence={sequence!r} is not an int")
        channel_id = self._channel_id(topic, publisher)
        data = bytes(payload)
        self._mcap.add_message(
            channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=publish_time_ns,
            sequence=sequence % 2**32,
        )
        self.message_count += 1
        self.payload_bytes += len(data)
        self._counts[topic.name] = (topic, self._counts.get(topic.name, (topic, 0))[1] + 1)
        first, last = self._span_ns or (log_time_ns, log_time_ns)
        self._span_ns = (min(first, log_time_ns), max(last, log_time_ns))
        self._chunk_bytes += len(data) + _MESSAGE_OVERHEAD
        if self._chunk_start_ns is None:
            self._chunk_start_ns = log_time_ns
        if (
            self._chunk_bytes >= self._chunk_size_bytes
            or log_time_ns - self._chunk_start_ns >= self._chunk_span_ns
        ):
            self.flush()

    def _channel_id(self, topic: Topic, publisher: str = "") -> int:
        key = (topic.name, publisher)
        if key in self._channel_ids:
            return self._channel_ids[key]
        try:
            definition = codec.msgdef(topic.type)
            type_hash = codec.type_hash(topic.type)
        except Exception as exc:  # rosbags raises assorted errors for unknown types
            raise ValueError(f"{topic.name}: no message definition for {topic.type}") from exc
        if topic.type not in self._schema_ids:
            self._schema_ids[topic.type] = self._mcap.register_schema(
                name=topic.type, encoding=SCHEMA_ENCODING, data=definition.encode()
            )
        metadata = {"offered_qos_profiles": qos_profiles_yaml(topic), "topic_type_hash": type_hash}
        if publisher:
            metadata["publisher_gid"] = publisher
        self._channel_ids[key] = self._mcap.register_channel(
            topic=topic.name,
            message_encoding=MESSAGE_ENCODING,
            schema_id=self._schema_ids[topic.type],
            metadata=metadata,
        )
        return self._channel_ids[key]

    def _add_rosbag2_record(self) -> None:
        """rosbag2's metadata record of everything written (see the module docstring)."""
        start_ns, end_ns = self._span_ns or (0, 0)
        text = rosbag2_metadata(self.path.name, sorted(self._counts.values(),
                                                       key=lambda tc: tc[0].name),
                                start_ns, end_ns, _bus_distro())
        self._mcap.add_metadata(ROSBAG2_RECORD, {"serialized_metadata": text,
                                                 "ROS_DISTRO": _bus_distro()})

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write an MCAP metadata record (e.g. how each service was started) at once."""
        if self._closed:
            raise ValueError(f"{self.path}: add_metadata after close")
        self._mcap.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._file.flush()

    def flush(self) -> None:
        """Close the chunk in progress (if any) and flush it to the OS."""
        if self._closed or self._chunk_start_ns is None:
            return
        self._mcap.flush()
        self.chunk_count += 1
        self._chunk_bytes = 0
        self._chunk_start_ns = None

    def close(self) -> None:
        """Write the last chunk and the summary section, and close the file (idempotent)."""
        if self._closed:
            return
        try:
            self._add_rosbag2_record()
            self._mcap.finish()
            if self._chunk_start_ns is not None:
                self.chunk_count += 1
        finally:
            self._closed = True
            self._chunk_start_ns = None
            self._file.close()


class RecordedMessage(NamedTuple):
    """One message of a recording; unpacks as ``(topic, payload, log_time_ns, publish_time_ns)``."""

    topic: Topic
    payload: bytes
    log_time_ns: int
    publish_time_ns: int


class StoredMessage(NamedTuple):
    """A recorded message and what identifies it across a recording's segments."""

    message: RecordedMessage
    publisher: str  # hex GID of its publisher (the channel's ``publisher_gid``; "" unknown)
    sequence: int  # the publisher's sequence number, mod 2**32 (0: unknown)

    def key(self) -> tuple:
        """The same for every copy of this message: (topic, publisher, sequence), or without
        a known publisher and sequence (topic, publish time, payload digest)."""
        m = self.message
        if self.publisher and self.sequence:
            return (m.topic.name, self.publisher, self.sequence)
        return (m.topic.name, "", m.publish_time_ns,
                hashlib.blake2b(m.payload, digest_size=16).digest())


@dataclass
class TopicInfo:
    """What a recording holds on one channel."""

    topic: str
    type: str
    count: int
    serialization_format: str


@dataclass
class RecordingInfo:
    """The facts ``eis info`` prints about a recording (one file, or all its segments)."""

    path: Path
    size_bytes: int
    complete: bool  # has a summary section (closed cleanly); of segments: all have
    message_count: int
    start_ns: int | None
    end_ns: int | None
    profile: str
    library: str
    chunk_count: int
    topics: list[TopicInfo] = field(default_factory=list)
    problem: str = ""  # why it is incomplete
    segments: list[RecordingInfo] = field(default_factory=list)  # per file, if more than one
    duplicates: int = 0  # messages stored in two segments, counted once

    @property
    def duration_ns(self) -> int:
        """End minus start log time (0 without messages)."""
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns


_SEGMENT_INDEX = re.compile(r"\.([1-9][0-9]*)$")


def recording_segments(path: str | os.PathLike[str]) -> list[Path]:
    """The files of the recording at ``path`` (``NAME.mcap``): that file, then the segments a
    restarted recorder continued in (``NAME.1.mcap``, ``NAME.2.mcap``, ...), those that
    exist, in index order. Any other path (``NAME.1.mcap`` included) is that file alone."""
    path = Path(path)
    found: list[tuple[int, Path]] = []
    if path.suffix == ".mcap" and path.parent.is_dir():
        for other in path.parent.iterdir():
            if other.suffix != path.suffix or not other.stem.startswith(path.stem + "."):
                continue
            match = _SEGMENT_INDEX.fullmatch(other.stem[len(path.stem):])
            if match and other.is_file():
                found.append((int(match.group(1)), other))
    segments = [p for _, p in sorted(found)]
    return ([path] if path.exists() or not segments else []) + segments


def next_segment_path(path: str | os.PathLike[str]) -> Path:
    """Where a restarted recorder continues the recording at ``path``: ``path`` itself if
    nothing was recorded there yet, else ``NAME.<k>.mcap`` after the last segment."""
    path = Path(path)
    segments = [p for p in recording_segments(path) if p.exists()]
    if not segments:
        return path
    last = _SEGMENT_INDEX.search(segments[-1].stem) if segments[-1] != path else None
    index = int(last.group(1)) + 1 if last else 1
    return path.with_name(f"{path.stem}.{index}{path.suffix}")


def read_recording(
    path: str | os.PathLike[str], topics: Iterable[Topic | str] | None = None
) -> Iterator[RecordedMessage]:
    """Messages of an MCAP recording (all its segments) in log-time order, optionally only of
    ``topics``.

    Every file is checked now (missing, empty or not MCAP: :class:`RecordingError`);
    corruption found while reading also raises :class:`RecordingError`. A file without a
    summary (the writer was killed) is read linearly, with one warning.
    """
    return (stored.message for stored in read_stored(path, topics))


def read_stored(
    path: str | os.PathLike[str], topics: Iterable[Topic | str] | None = None,
    *, warn: bool = True,
) -> Iterator[StoredMessage]:
    """:func:`read_recording` with each message's publisher and sequence: the segments of
    the recording merged in log-time order, a message stored twice yielded once."""
    segments = recording_segments(path)
    # an earlier segment is cut short by the crash its recorder was restarted after: no news
    streams = [read_file(p, topics, warn=warn and p == segments[-1]) for p in segments]
    return streams[0] if len(streams) == 1 else merge_segments(streams)


def merge_segments(streams: Sequence[Iterable[StoredMessage]]) -> Iterator[StoredMessage]:
    """The messages of several segments (each in log-time order) in log-time order, ties in
    segment order, each message once (the first copy: :meth:`StoredMessage.key`)."""
    seen: set[tuple] = set()
    for s in heapq.merge(*streams, key=lambda s: s.message.log_time_ns):
        key = s.key()
        if key not in seen:
            seen.add(key)
            yield s


def read_file(
    path: str | os.PathLike[str], topics: Iterable[Topic | str] | None = None,
    *, warn: bool = True,
) -> Iterator[StoredMessage]:
    """The messages of one file, segment or not (checked now, read when iterated)."""
    path = Path(path)
    names = None if topics is None else {t.name if isinstance(t, Topic) else t for t in topics}
    stream = _open_recording(path)
    try:
        header = _read_header(stream, path)
        footer = _footer(stream)
    except BaseException:
        stream.close()
        raise
    return _iter_messages(path, stream, header, footer, names, warn)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """Every metadata record of a recording by name (also of a truncated file); of several
    segments, the first segment's record of each name."""
    found: dict[str, dict[str, str]] = {}
    for segment in recording_segments(path):
        for name, data in _file_metadata(segment).items():
            found.setdefault(name, data)
    return found


def _file_metadata(path: Path) -> dict[str, dict[str, str]]:
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    found: dict[str, dict[str, str]] = {}
    with _open_recording(path) as stream:
        _read_header(stream, path)
        stream.seek(0)
        try:  # metadata is never inside a chunk: chunks are skipped, not decompressed
            for record in StreamReader(stream, skip_magic=False, emit_chunks=True).records:
                if isinstance(record, Metadata):
                    found[record.name] = dict(record.metadata)
        except Exception as exc:  # a cut or damaged tail: keep what was read before it
            log.warning("%s: metadata read stopped at a damaged record: %s", path, exc)
    return found


def recording_info(path: str | os.PathLike[str]) -> RecordingInfo:
    """Size, duration, counts and per-topic facts of a recording (complete or truncated);
    of a recording in several segments, of all of them as one (messages counted once)."""
    segments = recording_segments(path)
    infos = [file_info(p) for p in segments]
    if len(infos) == 1:
        return infos[0]
    counts: Counter[tuple[str, str]] = Counter()
    start_ns = end_ns = None
    total = 0
    for stored in read_stored(path, warn=False):
        m = stored.message
        counts[(m.topic.name, m.topic.type)] += 1
        start_ns = m.log_time_ns if start_ns is None else min(start_ns, m.log_time_ns)
        end_ns = m.log_time_ns if end_ns is None else max(end_ns, m.log_time_ns)
        total += 1
    read = {(t.topic, t.type) for i in infos for t in i.topics}
    return RecordingInfo(
        path=Path(path),
        size_bytes=sum(i.size_bytes for i in infos),
        complete=all(i.complete for i in infos),
        message_count=total,
        start_ns=start_ns,
        end_ns=end_ns,
        profile=infos[0].profile,
        library=infos[0].library,
        chunk_count=sum(i.chunk_count for i in infos),
        topics=[TopicInfo(name, type_, counts[(name, type_)], MESSAGE_ENCODING)
                for name, type_ in sorted(read | set(counts))],
        problem="; ".join(f"{i.path.name}: {i.problem}" for i in infos if not i.complete),
        segments=infos,
        duplicates=sum(i.message_count for i in infos) - total,
    )


def file_info(path: str | os.PathLike[str]) -> RecordingInfo:
    """:func:`recording_info` of one file (segment or not)."""
    path = Path(path)
    with _open_recording(path) as stream:
        size = os.fstat(stream.fileno()).st_size
        header = _read_header(stream, path)
        footer = _footer(stream)
        if footer is not None and footer.summary_start:
            return _info_from_summary(path, stream, size, header)
        scan = _LinearScan(path, stream, size)
        return RecordingInfo(
            path=path,
            size_bytes=size,
            complete=scan.problem == "",
            message_count=sum(scan.counts.values()),
            start_ns=scan.start_ns,
            end_ns=scan.end_ns,
            profile=header.profile,
            library=header.library,
            chunk_count=len(scan.units),
            topics=_topic_infos(scan.channels, scan.schemas, scan.counts),
            problem=scan.problem,
        )


def rewrite_recording(
    src: str | os.PathLike[str], dst: str | os.PathLike[str]
) -> tuple[int, str]:
    """Write every complete message of ``src`` (which may be cut short: no footer, a
    truncated chunk) to a new, complete file ``dst``, with the same schemas, channels
    (and their metadata), message times and sequences, and metadata records.

    Returns (messages written, what was wrong with ``src``: "" if it was complete); a file
    damaged elsewhere than at its end raises :class:`RecordingError`.
    """
    src = Path(src)
    metadata = _file_metadata(src)
    with _open_recording(src) as stream:
        header = _read_header(stream, src)
        scan = _LinearScan(src, stream, os.fstat(stream.fileno()).st_size)
        with open(dst, "wb") as out:
            writer = Writer(out, compression=CompressionType.ZSTD)
            writer.start(profile=header.profile or PROFILE, library=header.library or LIBRARY)
            ids = _copy_channels(writer, scan)
            count = 0
            for channel_id, message in scan.messages():
                if channel_id not in ids:
                    continue  # its channel record was lost with the tail
                writer.add_message(ids[channel_id], log_time=message.log_time,
                                   data=message.data, publish_time=message.publish_time,
                                   sequence=message.sequence)
                count += 1
            for name, data in metadata.items():
                writer.add_metadata(name, data)
            writer.finish()
    return count, scan.problem


def _copy_channels(writer: Writer, scan: _LinearScan) -> dict[int, int]:
    """Register the scanned schemas and channels with ``writer``: old -> new channel id."""
    schema_ids: dict[int, int] = {0: 0}
    for old_id, rec in scan.schemas.items():
        schema_ids[old_id] = writer.register_schema(rec.name, rec.encoding, rec.data)
    ids: dict[int, int] = {}
    for old_id, channel in scan.channels.items():
        if channel.schema_id in schema_ids:
            ids[old_id] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_ids[channel.schema_id],
                dict(channel.metadata),
            )
    return ids


def _open_recording(path: Path) -> IO[bytes]:
    """The file, positioned after a checked MCAP magic."""
    try:
        stream = open(path, "rb")  # noqa: SIM115 - the caller owns it
    except OSError as exc:
        raise RecordingError(f"{path}: cannot open: {exc.strerror or exc}") from None
    magic = stream.read(len(MAGIC))
    if magic != MAGIC:
        stream.close()
        what = "is empty" if not magic else f"is not an MCAP file (starts with {magic[:8]!r})"
        raise RecordingError(f"{path}: {what}")
    return stream


def _read_header(stream: IO[bytes], path: Path) -> Header:
    """The Header record that must follow the magic."""
    stream.seek(len(MAGIC))
    head = stream.read(9)
    if len(head) < 9:
        return Header(profile="", library="")  # truncated inside the header: no messages
    opcode, length = struct.unpack("<BQ", head)
    if opcode != Opcode.HEADER:
        raise RecordingError(f"{path}: corrupt: first record has opcode {opcode:#x}, not Header")
    body = stream.read(min(length, 1 << 20))
    try:
        return Header.read(ReadDataStream(io.BytesIO(body)))
    except Exception:
        return Header(profile="", library="")


def _footer(stream: IO[bytes]) -> Footer | None:
    """The Footer when the file ends with one (a cleanly closed file), else None."""
    size = os.fstat(stream.fileno()).st_size
    if size < len(MAGIC) * 2 + _FOOTER_SIZE:
        return None
    stream.seek(size - len(MAGIC) - _FOOTER_SIZE)
    tail = stream.read(_FOOTER_SIZE + len(MAGIC))
    if tail[-len(MAGIC) :] != MAGIC or tail[0] != Opcode.FOOTER:
        return None
    if struct.unpack_from("<Q", tail, 1)[0] != _FOOTER_SIZE - 9:
        return None
    summary_start, summary_offset_start, crc = struct.unpack_from("<QQI", tail, 9)
    if summary_start >= size:
        return None
    return Footer(
        summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
    )


def _stored(topic: Topic, channel: Channel, message: Message) -> StoredMessage:
    return StoredMessage(RecordedMessage(topic, message.data, message.log_time,
                                         message.publish_time),
                         channel.metadata.get("publisher_gid", ""), message.sequence)


def _iter_messages(
    path: Path,
    stream: IO[bytes],
    header: Header,
    footer: Footer | None,
    names: set[str] | None,
    warn: bool = True,
) -> Iterator[StoredMessage]:
    with stream:
        if header.profile not in (PROFILE, ""):
            log.warning("%s: profile %r, not %r: reading it anyway", path, header.profile, PROFILE)
        resolver = _TopicResolver(path)
        if footer is not None and footer.summary_start:
            yield from _seeking_messages(path, stream, names, resolver)
            return
        scan = _LinearScan(path, stream, os.fstat(stream.fileno()).st_size)
        if scan.problem and warn:
            log.warning(
                "%s is incomplete (%s): reading the %d complete messages of %d chunks",
                path,
                scan.problem,
                sum(scan.counts.values()),
                len(scan.units),
            )
        for channel_id, message in scan.messages():
            channel = scan.channels.get(channel_id)
            if channel is None:
                raise RecordingError(f"{path}: corrupt: message on unknown channel {channel_id}")
            if names is not None and channel.topic not in names:
                continue
            topic = resolver.topic(channel, scan.schemas.get(channel.schema_id))
            if topic is not None:
                yield _stored(topic, channel, message)


def _seeking_messages(
    path: Path, stream: IO[bytes], names: set[str] | None, resolver: _TopicResolver
) -> Iterator[StoredMessage]:
    """Messages of a complete file, through mcap's indexed reader (exact log-time order)."""
    stream.seek(0)
    try:
        reader = SeekingReader(stream, validate_crcs=True)
        for schema_rec, channel, message in reader.iter_messages(
            topics=None if names is None else sorted(names), log_time_order=True
        ):
            topic = resolver.topic(channel, schema_rec)
            if topic is not None:
                yield _stored(topic, channel, message)
    except RecordingError:
        raise
    except Exception as exc:  # mcap raises McapError, zstd, struct, KeyError... on bad data
        raise RecordingError(f"{path}: corrupt: {type(exc).__name__}: {exc}") from None


class _TopicResolver:
    """Maps channels to contract topics (or ad-hoc ones), warning once per odd channel."""

    def __init__(self, path: Path) -> None:
        self._path = path
        self._cache: dict[int, Topic | None] = {}

    def topic(self, channel: Channel, schema_rec: Schema | None) -> Topic | None:
        if channel.id not in self._cache:
            self._cache[channel.id] = self._resolve(channel, schema_rec)
        return self._cache[channel.id]

    def _resolve(self, channel: Channel, schema_rec: Schema | None) -> Topic | None:
        if (
            schema_rec is None
            or schema_rec.encoding != SCHEMA_ENCODING
            or channel.message_encoding != MESSAGE_ENCODING
        ):
            log.warning(
                "%s: skipping channel %s: schema %s, message encoding %r (not a ROS 2 %s topic)",
                self._path,
                channel.topic,
                "none" if schema_rec is None else f"{schema_rec.name!r} ({schema_rec.encoding})",
                channel.message_encoding,
                MESSAGE_ENCODING,
            )
            return None
        known = schema.BY_NAME.get(channel.topic)
        if known is not None and known.type == schema_rec.name:
            return known
        why = "not in the schema" if known is None else f"the schema says {known.type}"
        log.warning(
            "%s: channel %s (%s) is %s: yielded as a foreign topic",
            self._path,
            channel.topic,
            schema_rec.name,
            why,
        )
        return Topic(name=channel.topic, type=schema_rec.name, doc="foreign: not in the schema")


@dataclass
class _Unit:
    """A chunk (or a lone message) found by the linear scan: where, and its first log time."""

    start_ns: int
    offset: int  # of the record's body in the file
    length: int
    is_chunk: bool = True  # else a Message record outside any chunk
    partial: list[Message] | None = None  # complete messages of a truncated last chunk


class _LinearScan:
    """One pass over a file without a summary: schemas, channels, chunks, counts, problem.

    Stops at the first incomplete record (the writer was killed); a record that is complete but
    does not parse, an unknown opcode or a CRC mismatch raises :class:`RecordingError`.
    """

    def __init__(self, path: Path, stream: IO[bytes], size: int) -> None:
        self.path = path
        self.stream = stream
        self.size = size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.units: list[_Unit] = []
        self.counts: Counter[int] = Counter()
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.problem = ""
        self._scan()

    def _scan(self) -> None:
        pos = len(MAGIC)
        self.stream.seek(pos)
        footer_seen = False
        while not footer_seen:
            head = self.stream.read(9)
            if len(head) < 9:
                self.problem = (
                    "no footer: still being written, or the writer was killed"
                    if not head
                    else f"cut inside a record header at byte {pos}"
                )
                return
            opcode, length = struct.unpack("<BQ", head)
            body_at = pos + 9
            if opcode not in _KNOWN_OPCODES and opcode < 0x80:
                raise RecordingError(
                    f"{self.path}: corrupt: unknown record opcode {opcode:#x} at byte {pos}"
                )
            if body_at + length > self.size:
                self.problem = f"cut inside a {_opcode_name(opcode)} record at byte {pos}"
                if opcode == Opcode.CHUNK:
                    self._partial_chunk(body_at)
                return
            if opcode == Opcode.CHUNK:
                self._chunk(body_at, length)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                self._standalone(opcode, body_at, length)
            footer_seen = opcode == Opcode.FOOTER
            pos = body_at + length
            self.stream.seek(pos)

    def _chunk(self, body_at: int, length: int) -> None:
        body = self.stream.read(length)
        records, chunk = _chunk_records(self.path, body, body_at, complete=True)
        unit = _Unit(chunk.message_start_time, body_at, length)
        self._take(records, unit)

    def _partial_chunk(self, body_at: int) -> None:
        body = self.stream.read()
        try:
            records, chunk = _chunk_records(self.path, body, body_at, complete=False)
        except RecordingError as exc:
            log.debug("unrecoverable partial chunk: %s", exc)
            return
        messages = [r for r in records if isinstance(r, Message)]
        if messages:
            start = min(m.log_time for m in messages)
            self._take(records, _Unit(start, body_at, len(body), partial=messages))
            self.problem += f" ({len(messages)} messages recovered from the partial chunk)"
        else:
            self._take(records, None)

    def _standalone(self, opcode: int, body_at: int, length: int) -> None:
        body = self.stream.read(length)
        record = _parse_record(self.path, opcode, body, body_at)
        unit = (
            _Unit(record.log_time, body_at, length, is_chunk=False)
            if isinstance(record, Message)
            else None
        )
        self._take([record], unit)

    def _take(self, records: list[object], unit: _Unit | None) -> None:
        has_message = False
        for record in records:
            if isinstance(record, Schema):
                self.schemas[record.id] = record
            elif isinstance(record, Channel):
                self.channels[record.id] = record
            elif isinstance(record, Message):
                has_message = True
                self.counts[record.channel_id] += 1
                t = record.log_time
                self.start_ns = t if self.start_ns is None else min(self.start_ns, t)
                self.end_ns = t if self.end_ns is None else max(self.end_ns, t)
        if unit is not None and has_message:
            self.units.append(unit)

    def messages(self) -> Iterator[tuple[int, Message]]:
        """(channel id, message) of every complete message, in log-time order.

        Chunks are expanded in order of their first log time and their messages merged on a
        heap, so only overlapping chunks are held in memory.
        """
        heap: list[tuple[int, int, int, object]] = []
        for i, unit in enumerate(self.units):
            heap.append((unit.start_ns, 0, i, unit))
        heapq.heapify(heap)
        counter = len(self.units)
        while heap:
            _, kind, _, item = heapq.heappop(heap)
            if kind == 1:
                assert isinstance(item, Message)
                yield item.channel_id, item
                continue
            assert isinstance(item, _Unit)
            for message in self._unit_messages(item):
                counter += 1
                heapq.heappush(heap, (message.log_time, 1, counter, message))

    def _unit_messages(self, unit: _Unit) -> list[Message]:
        if unit.partial is not None:
            return unit.partial
        self.stream.seek(unit.offset)
        body = self.stream.read(unit.length)
        if len(body) != unit.length:
            raise RecordingError(f"{self.path}: changed while being read (byte {unit.offset})")
        if not unit.is_chunk:
            return [_parse_record(self.path, Opcode.MESSAGE, body, unit.offset)]
        records, _ = _chunk_records(self.path, body, unit.offset, complete=True)
        return [r for r in records if isinstance(r, Message)]


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"opcode {opcode:#x}"


def _parse_record(path: Path, opcode: int, body: bytes, at: int) -> object:
    """Parse one complete record body with mcap's record classes."""
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if opcode == Opcode.MESSAGE:
            return Message.read(stream, len(body))
        if opcode == Opcode.SCHEMA:
            return Schema.read(stream)
        if opcode == Opcode.CHANNEL:
            return Channel.read(stream)
        if opcode == Opcode.CHUNK:
            return Chunk.read(stream)
    except Exception as exc:  # mcap raises EndOfFile, struct.error, UnicodeDecodeError...
        raise RecordingError(
            f"{path}: corrupt {_opcode_name(opcode)} record at byte {at}: "
            f"{type(exc).__name__}: {exc}"
        ) from None
    return None


def _chunk_records(
    path: Path, body: bytes, at: int, *, complete: bool
) -> tuple[list[object], Chunk]:
    """The records inside a chunk body; a partial body gives those of its complete prefix."""
    chunk = _parse_record(path, Opcode.CHUNK, body, at)
    assert isinstance(chunk, Chunk)
    if chunk.compression == "zstd":
        try:
            if complete:
                data = zstandard.ZstdDecompressor().decompress(
                    chunk.data, max_output_size=chunk.uncompressed_size
                )
            else:
                data = zstandard.ZstdDecompressor().decompressobj().decompress(chunk.data)
        except zstandard.ZstdError as exc:
            raise RecordingError(f"{path}: corrupt chunk at byte {at}: zstd: {exc}") from None
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise RecordingError(
            f"{path}: chunk at byte {at}: unsupported compression {chunk.compression!r}"
        )
    if complete:
        if len(data) != chunk.uncompressed_size:
            raise RecordingError(f"{path}: corrupt chunk at byte {at}: size mismatch")
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise RecordingError(f"{path}: corrupt chunk at byte {at}: CRC mismatch")
    return _records(path, data, at, complete=complete), chunk


def _records(path: Path, data: bytes, at: int, *, complete: bool = True) -> list[object]:
    """Schema, Channel and Message records of a decompressed chunk (others skipped)."""
    records: list[object] = []
    pos = 0
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        end = pos + 9 + length
        if end > len(data):
            break
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
            records.append(_parse_record(path, opcode, data[pos + 9 : end], at))
        pos = end
    if complete and pos != len(data):
        raise RecordingError(f"{path}: corrupt chunk at byte {at}: records overrun the chunk")
    return records


def _info_from_summary(path: Path, stream: IO[bytes], size: int, header: Header) -> RecordingInfo:
    stream.seek(0)
    try:
        summary = SeekingReader(stream).get_summary()
    except Exception as exc:  # as above: whatever mcap raises on a damaged summary
        raise RecordingError(f"{path}: corrupt summary: {type(exc).__name__}: {exc}") from None
    if summary is None or summary.statistics is None:
        raise RecordingError(f"{path}: the summary section has no statistics")
    stats = summary.statistics
    counts = Counter(stats.channel_message_counts)
    has_messages = stats.message_count > 0
    return RecordingInfo(
        path=path,
        size_bytes=size,
        complete=True,
        message_count=stats.message_count,
        start_ns=stats.message_start_time if has_messages else None,
        end_ns=stats.message_end_time if has_messages else None,
        profile=header.profile,
        library=header.library,
        chunk_count=stats.chunk_count,
        topics=_topic_infos(summary.channels, summary.schemas, counts),
    )


def _topic_infos(
    channels: dict[int, Channel], schemas: dict[int, Schema], counts: Counter[int]
) -> list[TopicInfo]:
    """One entry per (topic, type, encoding): the channels of several publishers merged."""
    infos: dict[tuple[str, str, str], TopicInfo] = {}
    for channel_id, channel in sorted(channels.items(), key=lambda kv: kv[1].topic):
        schema_rec = schemas.get(channel.schema_id)
        type_name = schema_rec.name if schema_rec is not None else ""
        key = (channel.topic, type_name, channel.message_encoding)
        info = infos.setdefault(key, TopicInfo(channel.topic, type_name, 0, key[2]))
        info.count += counts.get(channel_id, 0)
    return list(infos.values())
