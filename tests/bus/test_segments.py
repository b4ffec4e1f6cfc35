"""A recording in segments (a recorder restarted after a kill -9 continues in a new file):
every reader opens it as one recording, the segments merged in log-time order and a message
stored in two of them yielded once; a segment cut short mid-write gives its complete
messages; a restarted recorder skips what earlier segments hold, stores a sample recovered
from a publisher's cache at its publish time, and counts what no cache held as lost."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
import zenoh

from services.bus import codec, schema
from services.bus.mcap_io import (
    McapRecordingWriter,
    RecordingError,
    next_segment_path,
    read_file,
    read_metadata,
    read_recording,
    read_stored,
    recording_info,
    recording_segments,
)
from services.bus.mission_log import LogEntry, LogServer, entries_from_recording, fetch
from services.bus.zenoh_bus import Meta, Received
from services.recorder import info, node
from services.recorder.loadgen import scan_message

GID_A, GID_B = bytes(range(16)), bytes(range(16, 32))
T0_NS = 1_700_000_000_000_000_000
MS = 1_000_000
META = {"eis.services": {"mapper": json.dumps(["--scenario", "paper_fig10"])}}


def _scan(i: int) -> bytes:
    """Scan ``i``, stamped T0 + 10 ms * i."""
    return codec.encode(scan_message(i, T0_NS + 10 * MS * i))


def _index(payload: bytes) -> int:
    stamp = codec.decode(payload, schema.SCAN.type).header.stamp
    return round((stamp.sec * 10**9 + stamp.nanosec - T0_NS) / (10 * MS))


def _write(path: Path, items: list[tuple[int, bytes]], *, cut_bytes: int = 0,
           metadata: dict[str, dict[str, str]] | None = None) -> None:
    """Scan ``i`` of publisher ``gid`` for each item (sequence i + 1, sent at T0 + 10 ms * i,
    received 1 ms later), a chunk closed every 5 messages; with ``cut_bytes``, the file as a
    kill -9 leaves it (no summary, no footer), that many bytes shorter still."""
    writer = McapRecordingWriter(path)
    for name, data in (metadata or {}).items():
        writer.add_metadata(name, data)
    for k, (i, gid) in enumerate(items):
        t = T0_NS + 10 * MS * i
        writer.write(schema.SCAN, _scan(i), t + MS, t, i + 1, gid.hex())
        if k % 5 == 4:
            writer.flush()
    writer.flush()
    live = path.read_bytes()
    writer.close()
    if cut_bytes:
        path.write_bytes(live[: len(live) - cut_bytes])


def _seen(path: Path) -> list[tuple[str, int]]:
    """(publisher, scan index) of every message read from ``path``, in reading order."""
    return [(s.publisher, _index(s.message.payload)) for s in read_stored(path)]


def test_segments_are_named_after_the_first_file(tmp_path: Path) -> None:
    base = tmp_path / "recording.mcap"
    assert next_segment_path(base) == base  # nothing recorded yet
    assert recording_segments(base) == [base]
    _write(base, [(0, GID_A)])
    assert next_segment_path(base) == tmp_path / "recording.1.mcap"
    for name in ("recording.1.mcap", "recording.10.mcap", "recording.2.mcap",
                 "recording.20250304T050607Z.mcap", "recording.mcap.truncated",
                 "recording.0.mcap", "recording.01.mcap", "other.1.mcap"):
        (tmp_path / name).write_bytes(b"")
    assert recording_segments(base) == [base] + [tmp_path / f"recording.{k}.mcap"
                                                 for k in (1, 2, 10)]
    assert next_segment_path(base) == tmp_path / "recording.11.mcap"
    one = tmp_path / "recording.2.mcap"
    assert recording_segments(one) == [one]  # naming a segment reads that file alone


def test_a_segment_cut_mid_write_gives_its_complete_messages(tmp_path: Path, caplog) -> None:
    path = tmp_path / "recording.mcap"
    _write(path, [(i, GID_A) for i in range(12)], cut_bytes=60)  # into the last chunk
    with caplog.at_level(logging.WARNING, logger="services.bus.mcap_io"):
        got = [i for _, i in _seen(path)]
    assert got == list(range(10))  # two whole chunks; the cut one's messages are gone
    assert any("incomplete" in r.getMessage() for r in caplog.records)
    facts = recording_info(path)
    assert not facts.complete and facts.message_count == 10 and not facts.segments


@pytest.fixture
def split(tmp_path: Path) -> Path:
    """A recording whose first segment a kill -9 cut (A's scans 0-9 kept of 0-11) and whose
    second holds what the publishers' caches still had (A's 6-11, 6-9 already stored), then
    the rest of the mission (A's 12-19, B's 20-22)."""
    base = tmp_path / "recording.mcap"
    _write(base, [(i, GID_A) for i in range(12)], cut_bytes=60, metadata=META)
    _write(tmp_path / "recording.1.mcap",
           [(i, GID_A) for i in range(6, 20)] + [(i, GID_B) for i in range(20, 23)],
           metadata={**META, "eis.segment": {"index": "1"}})
    return base


def test_segments_merge_in_log_time_order_each_message_once(split: Path) -> None:
    assert _seen(split) == [(GID_A.hex(), i) for i in range(20)] + [
        (GID_B.hex(), i) for i in range(20, 23)]
    assert [m.log_time_ns for m in read_recording(split)] == [
        T0_NS + 10 * MS * i + MS for i in range(23)]
    assert len(list(read_recording(split, ["/tf"]))) == 0
    # a segment named alone is that file alone
    assert [i for _, i in _seen(split.with_name("recording.1.mcap"))] == list(range(6, 23))


def test_info_and_metadata_describe_one_recording(split: Path, capsys) -> None:
    facts = recording_info(split)
    assert facts.message_count == 23 and facts.duplicates == 4
    assert [(t.topic, t.count) for t in facts.topics] == [("/scan", 23)]
    assert [s.path.name for s in facts.segments] == ["recording.mcap", "recording.1.mcap"]
    assert not facts.complete and facts.problem.startswith("recording.mcap: ")
    assert facts.start_ns == T0_NS + MS and facts.end_ns == T0_NS + 220 * MS + MS
    metadata = read_metadata(split)
    assert metadata["eis.services"] == META["eis.services"] and "eis.segment" in metadata
    assert info.main([str(split)]) == 0
    out = capsys.readouterr().out
    assert str(split.with_name("recording.1.mcap")) in out and "Segments:" in out
    assert "Count: 23" in out
    assert info.main(["--repair", str(split)]) == 0  # the cut segment only
    out = capsys.readouterr().out
    assert "recording.mcap: repaired" in out and "recording.1.mcap: complete" in out
    repaired = recording_info(split)
    assert repaired.complete and repaired.message_count == 23


def test_a_corrupt_segment_is_an_error_not_a_crash(split: Path, caplog) -> None:
    bad = split.with_name("recording.2.mcap")
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordingError, match="recording.2.mcap"):
        read_recording(split)
    with pytest.raises(RecordingError, match="recording.2.mcap"):
        recording_info(split)
    with caplog.at_level(logging.ERROR, logger="services.bus.mission_log"):
        entries = entries_from_recording(split)  # a restarted recorder serves what it can
    assert len(entries) == 23 and any("recording.2.mcap" in r.getMessage()
                                      for r in caplog.records)


def _sample(i: int, gid: bytes, receive_ns: int) -> Received:
    payload = _scan(i)
    meta = Meta(schema.SCAN.name, "k", len(payload), receive_ns, seq=i + 1,
                source_ts_ns=T0_NS + 10 * MS * i, gid=gid)
    return Received(schema.SCAN, None, meta, payload)


def test_a_restarted_recorder_stores_what_it_missed_once(tmp_path: Path, caplog) -> None:
    """Earlier segment: A's scans 0-9, B's 0-2. The restarted recorder subscribes at T0 +
    200 ms; the caches send A's 5-14 (5-9 stored already) and B's 6-7 (B's 3-5 no cache
    held any more); then A's 30 arrives live."""
    base = tmp_path / "recording.mcap"
    _write(base, [(i, GID_A) for i in range(10)] + [(i, GID_B) for i in range(3)])
    entries = entries_from_recording(base)
    assert [(e.seq, e.gid) for e in entries[:2]] == [(1, GID_A), (1, GID_B)]
    recorder = node.Recorder(McapRecordingWriter(next_segment_path(base)))
    recorder.continuation = node.Continuation(entries)
    recorder.subscribed_at_ns = T0_NS + 200 * MS
    late_ns = T0_NS + 900 * MS  # when the caches' copies arrive
    with caplog.at_level(logging.ERROR, logger="recorder"):
        for i in range(5, 15):
            recorder.on_message(_sample(i, GID_A, late_ns))
        for i in (6, 7):
            recorder.on_message(_sample(i, GID_B, late_ns))
        recorder.on_message(_sample(30, GID_A, T0_NS + 301 * MS))
        recorder.start()
        recorder.stop()
    cont = recorder.continuation
    assert cont.duplicates == 5 and cont.lost == {"/scan": 3}
    assert sum("lost" in r.getMessage() for r in caplog.records) == 1
    assert recorder.recovered == {"/scan": 7}
    segment = [(s.publisher, _index(s.message.payload), s.message.log_time_ns)
               for s in read_file(base.with_name("recording.1.mcap"))]
    recovered = [(GID_A.hex(), i) for i in range(10, 15)] + [(GID_B.hex(), i) for i in (6, 7)]
    assert segment == sorted([(p, i, T0_NS + 10 * MS * i) for p, i in recovered]
                             + [(GID_A.hex(), 30, T0_NS + 301 * MS)], key=lambda x: x[2])
    merged = [(p, i) for p, i in _seen(base)]
    assert sorted(merged, key=lambda x: x[1]) == merged  # recovered ones where they belong
    assert sorted(merged) == sorted([(GID_A.hex(), i) for i in [*range(15), 30]]
                                    + [(GID_B.hex(), i) for i in (0, 1, 2, 6, 7)])


@pytest.fixture
def session() -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    with zenoh.open(conf) as s:
        yield s


def test_the_log_of_a_restarted_recorder_serves_every_segment(split: Path,
                                                              session: zenoh.Session) -> None:
    server = LogServer(session, 0, entries=entries_from_recording(split))
    try:
        late = LogEntry(schema.SCAN.name, _scan(40), 41, T0_NS + 400 * MS, GID_B,
                        T0_NS + 10 * MS * 40 + MS)
        recovered = LogEntry(schema.SCAN.name, _scan(25), 26, T0_NS + 250 * MS, GID_B,
                             T0_NS + 250 * MS)  # from a cache: stored at its publish time
        server.append(late)
        server.append(recovered)
        got = fetch(session, 0, "mapper", timeout_s=10.0)
    finally:
        server.close()
    assert got is not None
    assert [_index(e.payload) for e in got] == [*range(23), 25, 40]
    assert got[-1] == late and got[0].gid == GID_A and got[0].seq == 1


def test_a_recovered_sample_is_stored_after_its_publishers_earlier_ones(tmp_path: Path) -> None:
    """The killed recorder was lagging: A's scan 9 (sent at T0 + 90 ms) reached it only at
    T0 + 140 ms, after scan 10 was sent (T0 + 100 ms), which it never got. The restarted
    recorder gets scan 10 from the cache; stored at its publish time it would read before
    scan 9, so it goes just after scan 9 instead, and the topic reads in order."""
    base = tmp_path / "recording.mcap"
    writer = McapRecordingWriter(base)
    for i in range(10):
        t = T0_NS + 10 * MS * i
        writer.write(schema.SCAN, _scan(i), t + (50 * MS if i == 9 else MS), t, i + 1,
                     GID_A.hex())
    writer.close()
    recorder = node.Recorder(McapRecordingWriter(next_segment_path(base)))
    recorder.continuation = node.Continuation(entries_from_recording(base))
    recorder.subscribed_at_ns = T0_NS + 200 * MS
    for i in (10, 11):
        recorder.on_message(_sample(i, GID_A, T0_NS + 900 * MS))
    recorder.start()
    recorder.stop()
    assert recorder.recovered == {"/scan": 2}
    stored = [(_index(s.message.payload), s.message.log_time_ns) for s in read_stored(base)]
    assert [i for i, _ in stored] == list(range(12))
    assert stored[-2:] == [(10, T0_NS + 140 * MS + 1), (11, T0_NS + 140 * MS + 2)]


def test_a_late_sample_within_one_life_also_follows_its_publishers_earlier_ones() -> None:
    order = node.PublisherOrder()
    key = (schema.SCAN.name, GID_A.hex())
    assert order.earliest_ns(key, 5) == 0 and order.earliest_ns(key, None) == 0
    for seq, log_ns in ((1, 100), (2, 250), (4, 300)):
        order.add(key, seq, log_ns)
    assert order.earliest_ns(key, 3) == 251  # after 1 and 2, whatever 4's log time
    assert order.earliest_ns(key, 1) == 0
    assert order.earliest_ns((schema.SCAN.name, GID_B.hex()), 3) == 0
    order.add(key, 2**32 + 6, 400)  # sequence numbers as MCAP keeps them (32 bits)
    assert order.earliest_ns(key, 7) == 401
