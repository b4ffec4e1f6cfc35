"""MCAP writing and reading in rosbag2's layout, checked with independent readers.

mcap's own reader checks the layout (profile, schemas, channels, times); rosbags decodes every
message with a typestore built only from the schemas in the file; files cut at every offset
(a killed writer) still read; garbage and corrupt files raise RecordingError.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from rosbags.highlevel import AnyReader

from services.bus import codec, schema, stamps
from services.bus.mcap_io import (
    McapRecordingWriter,
    RecordingError,
    read_recording,
    recording_info,
)
from tests.bus.sample_messages import sample

T0_NS = 1_700_000_000_000_000_000
MS = 1_000_000


def scan_payload(i: int) -> bytes:
    """Scan ``i``: ranges all equal to ``i`` metres, stamped T0 + 10 ms * i."""
    msg = codec.make(
        schema.SCAN.type,
        header=stamps.header(T0_NS + 10 * MS * i, "laser"),
        ranges=np.full(1081, float(i), np.float32),
    )
    return codec.encode(msg)


def write_scans(path: Path, count: int, **writer_kw: int) -> list[bytes]:
    """``count`` scans, 10 ms apart, received 1 ms after their stamp; returns the payloads."""
    payloads = [scan_payload(i) for i in range(count)]
    with McapRecordingWriter(path, **writer_kw) as writer:
        for i, payload in enumerate(payloads):
            t = T0_NS + 10 * MS * i
            writer.write(schema.SCAN, payload, t + MS, t, sequence=i + 1)
    return payloads


def test_layout_is_rosbag2s(tmp_path: Path) -> None:
    path = tmp_path / "all.mcap"
    with McapRecordingWriter(path) as writer:
        for k, topic in enumerate(schema.TOPICS):
            writer.write(topic, codec.encode(sample(topic)), T0_NS + k, T0_NS - k, sequence=7)
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == len(schema.TOPICS)
        types = {t.type for t in schema.TOPICS}
        assert sorted(s.name for s in summary.schemas.values()) == sorted(types)  # one per type
        for s in summary.schemas.values():
            assert s.encoding == "ros2msg" and s.data.decode() == codec.msgdef(s.name)
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert summary.schemas[ch.schema_id].name == schema.topic(ch.topic).type
            assert ch.metadata["topic_type_hash"] == codec.type_hash(schema.topic(ch.topic).type)
            assert "reliability" in ch.metadata["offered_qos_profiles"]
        assert {ch.topic for ch in summary.channels.values()} == {t.name for t in schema.TOPICS}
        for k, (_, ch, msg) in enumerate(reader.iter_messages(log_time_order=True)):
            assert ch.topic == schema.TOPICS[k].name
            assert (msg.log_time, msg.publish_time, msg.sequence) == (T0_NS + k, T0_NS - k, 7)


def test_rosbags_decodes_every_type_from_the_file_schemas(tmp_path: Path) -> None:
    path = tmp_path / "all.mcap"
    with McapRecordingWriter(path) as writer:
        for k, topic in enumerate(schema.TOPICS):
            writer.write(topic, codec.encode(sample(topic)), T0_NS + k, T0_NS)
    with AnyReader([path]) as reader:  # rosbags opens a bare .mcap (no metadata.yaml)
        assert "eis_msgs/msg/Plan" in reader.typestore.types  # registered from the file
        seen = {}
        for conn, log_time_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            again = bytes(reader.typestore.serialize_cdr(msg, conn.msgtype))
            seen[conn.topic] = (conn.msgtype, again, log_time_ns)
    assert set(seen) == {t.name for t in schema.TOPICS}
    for k, topic in enumerate(schema.TOPICS):
        msgtype, again, log_time_ns = seen[topic.name]
        assert msgtype == topic.type and log_time_ns == T0_NS + k
        # decoded and re-encoded by rosbags' own typestore: the payload we wrote, bit for bit
        assert again == codec.encode(sample(topic)), topic.name


def test_reads_in_log_time_order_with_filter(tmp_path: Path) -> None:
    path = tmp_path / "order.mcap"
    log_times = [50, 10, 40, 20, 30, 5, 60]  # out of order, and across 3-message chunks
    with McapRecordingWriter(path, chunk_size_bytes=3 * 4400) as writer:
        for i, t in enumerate(log_times):
            topic = schema.SCAN if i % 2 == 0 else schema.ODOM
            payload = scan_payload(i) if topic is schema.SCAN else codec.encode(sample(topic))
            writer.write(topic, payload, T0_NS + t, T0_NS + i)
    got = [m.log_time_ns - T0_NS for m in read_recording(path)]
    assert got == sorted(log_times)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-1])  # no valid footer: the linear reader
    assert [m.log_time_ns - T0_NS for m in read_recording(cut)] == sorted(log_times)
    scans = list(read_recording(path, topics=[schema.SCAN]))
    assert [m.publish_time_ns - T0_NS for m in scans] == sorted(
        [0, 2, 4, 6], key=lambda i: log_times[i]
    )
    assert all(m.topic is schema.SCAN for m in scans)
    topic, payload, log_ns, pub_ns = scans[0]  # unpacks as the 4-tuple
    assert (topic, payload, log_ns, pub_ns) == (schema.SCAN, scan_payload(4), T0_NS + 30, T0_NS + 4)


def test_chunks_close_by_size_and_by_span(tmp_path: Path) -> None:
    # 100 scans of ~4.4 kB, 10 ms apart: 44 kB chunks every ~10 scans, or 1 s span
    with McapRecordingWriter(tmp_path / "a.mcap", chunk_size_bytes=44_000) as by_size:
        for i in range(100):
            by_size.write(schema.SCAN, scan_payload(i), T0_NS + 10 * MS * i, T0_NS)
    assert by_size.chunk_count == 10
    with McapRecordingWriter(tmp_path / "b.mcap", chunk_span_ns=250 * MS) as by_span:
        for i in range(100):
            by_span.write(schema.SCAN, scan_payload(i), T0_NS + 10 * MS * i, T0_NS)
    assert by_span.chunk_count == 4  # 0-250, 260-510, 520-770, 780-990 ms
    assert recording_info(tmp_path / "b.mcap").chunk_count == 4


def test_cut_at_every_offset_reads_the_complete_messages(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    full = tmp_path / "full.mcap"
    payloads = write_scans(full, 40, chunk_size_bytes=5 * 4400)
    data = full.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    previous = 0
    for cut in range(8, len(data), 53):
        cut_path.write_bytes(data[:cut])
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="services.bus.mcap_io"):
            got = list(read_recording(cut_path))
        assert len([r for r in caplog.records if r.levelno >= logging.WARNING]) == 1
        assert len(got) >= previous  # more file, never fewer messages
        previous = len(got)
        assert [m.payload for m in got] == payloads[: len(got)]  # each one whole and right
        info = recording_info(cut_path)
        assert not info.complete and info.message_count == len(got)
    assert previous == len(payloads)  # cut only in the summary: every message is there


def test_partial_last_chunk_gives_its_complete_messages(tmp_path: Path) -> None:
    # incompressible images make a big chunk whose cut leaves whole zstd blocks to recover
    rng = np.random.default_rng(3)
    path = tmp_path / "img.mcap"
    payloads = []
    with McapRecordingWriter(path, chunk_size_bytes=64 * 1024 * 1024) as writer:
        for i in range(8):
            img = codec.make(
                schema.IMAGE.type,
                header=stamps.header(T0_NS + i, "camera"),
                height=100,
                width=100,
                encoding="rgb8",
                step=300,
                data=rng.integers(0, 256, 30_000, dtype=np.uint8),
            )
            payloads.append(codec.encode(img))
            writer.write(schema.IMAGE, payloads[-1], T0_NS + i, T0_NS + i)
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    cut_path.write_bytes(data[: len(data) // 2])  # inside the single chunk
    got = [m.payload for m in read_recording(cut_path)]
    assert 1 <= len(got) < len(payloads) and got == payloads[: len(got)]
    assert "recovered from the partial chunk" in recording_info(cut_path).problem


@pytest.mark.parametrize(
    "content",
    [b"", b"hello, not a recording\n", bytes(range(256)) * 4, b"\x89MCAP0\r\n" + b"\xff" * 64],
    ids=["empty", "text", "binary", "magic-then-garbage"],
)
def test_garbage_raises_recording_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=str(path)):
        list(read_recording(path))
    with pytest.raises(RecordingError):
        recording_info(path)


def test_missing_file_raises_recording_error(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="cannot open"):
        read_recording(tmp_path / "nope.mcap")  # raised at the call, before iterating


def _middle_chunk_byte(data: bytes) -> int:
    """An offset in the compressed data of the middle chunk (found record by record: the
    file's tail, rosbag2's metadata record and the summary, is not chunk data)."""
    chunks, pos = [], 8  # after the magic
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:  # Chunk
            chunks.append((pos, length))
        pos += 9 + length
    start, length = chunks[len(chunks) // 2]
    return start + 9 + length - length // 4


@pytest.mark.parametrize("complete", [True, False], ids=["complete", "truncated"])
def test_corrupt_chunk_raises_recording_error(tmp_path: Path, complete: bool) -> None:
    path = tmp_path / "rec.mcap"
    write_scans(path, 30, chunk_size_bytes=10 * 4400)
    data = bytearray(path.read_bytes())
    data[_middle_chunk_byte(data)] ^= 0xFF  # inside the compressed data of a middle chunk
    if not complete:
        data = data[: len(data) * 2 // 3]
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="corrupt"):
        list(read_recording(path))


def test_writer_rejects_bad_input_and_keeps_the_file_valid(tmp_path: Path) -> None:
    path = tmp_path / "w.mcap"
    payload = scan_payload(0)
    with McapRecordingWriter(path) as writer:
        bad_calls = [
            (schema.SCAN, payload, -1, 0),
            (schema.SCAN, payload, 2**64, 0),
            (schema.SCAN, payload, 1.5, 0),
            (schema.SCAN, payload, 1, float("nan")),
            (schema.SCAN, "text", 1, 0),
            ("/scan", payload, 1, 0),
            (schema.Topic("/x", "no_pkg/msg/Nothing"), payload, 1, 0),
        ]
        for args in bad_calls:
            with pytest.raises(ValueError):
                writer.write(*args)
        writer.write(schema.SCAN, payload, 5, 4, sequence=2**40 + 3)  # sequence wraps
    with pytest.raises(ValueError, match="after close"):
        writer.write(schema.SCAN, payload, 6, 6)
    got = list(read_recording(path))
    assert [(m.payload, m.log_time_ns, m.publish_time_ns) for m in got] == [(payload, 5, 4)]


def test_foreign_channels_yielded_or_skipped(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        s_id = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        ros = w.register_channel("/chatter", "cdr", s_id)
        wrong = w.register_channel("/scan", "cdr", s_id)  # a contract topic with another type
        j_id = w.register_schema("Thing", "jsonschema", b"{}")
        js = w.register_channel("/json", "json", j_id)
        text = codec.encode(codec.make("std_msgs/msg/String", data="hi"))
        w.add_message(ros, log_time=1, data=text, publish_time=1)
        w.add_message(wrong, log_time=2, data=text, publish_time=2)
        w.add_message(js, log_time=3, data=b"{}", publish_time=3)
        w.finish()
    with caplog.at_level(logging.WARNING, logger="services.bus.mcap_io"):
        got = list(read_recording(path))
    assert [(m.topic.name, m.topic.type) for m in got] == [
        ("/chatter", "std_msgs/msg/String"),
        ("/scan", "std_msgs/msg/String"),
    ]
    assert got[0].topic not in schema.TOPICS and got[1].topic is not schema.SCAN
    assert "skipping channel /json" in caplog.text and "foreign topic" in caplog.text


def test_info_counts(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    write_scans(path, 25)
    info = recording_info(path)
    assert info.complete and info.message_count == 25 and info.profile == "ros2"
    assert info.start_ns == T0_NS + MS and info.duration_ns == 240 * MS
    assert [(t.topic, t.type, t.count, t.serialization_format) for t in info.topics] == [
        ("/scan", schema.SCAN.type, 25, "cdr")
    ]


def test_flipped_bytes_never_crash(tmp_path: Path) -> None:
    """Any single damaged byte: the file reads, or RecordingError; nothing else escapes."""
    path = tmp_path / "rec.mcap"
    write_scans(path, 30, chunk_size_bytes=10 * 4400)
    data = path.read_bytes()
    rng = np.random.default_rng(0)
    damaged = tmp_path / "damaged.mcap"
    outcomes = {"read": 0, "error": 0}
    logging.disable(logging.WARNING)
    try:
        for _ in range(300):
            flipped = bytearray(data)
            flipped[int(rng.integers(0, len(data)))] ^= int(rng.integers(1, 256))
            damaged.write_bytes(bytes(flipped))
            for attempt in (lambda: list(read_recording(damaged)), lambda: recording_info(damaged)):
                try:
                    attempt()
                    outcomes["read"] += 1
                except RecordingError:
                    outcomes["error"] += 1
    finally:
        logging.disable(logging.NOTSET)
    assert outcomes["read"] > 0 and outcomes["error"] > 0
