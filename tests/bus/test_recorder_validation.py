"""The recorder keeps only genuine messages, with their publisher; broken files are repaired.

- Payloads beyond their type's bound (refused in the callback) and payloads that do not decode
  as their topic's type (refused by the writer) are counted and logged once, never stored.
- Each message goes to the channel of its (topic, publisher GID); ``publisher_gid`` is in the
  channel metadata.
- ``eis info --repair`` turns a file cut short by a crash into one rosbags' AnyReader opens.
- ``eis replay --check`` on a file with a corrupt message: an error line and exit code 2.
"""

from __future__ import annotations

import json
import logging
import shutil
import signal
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from services.bus import codec, limits, schema
from services.bus.mcap_io import McapRecordingWriter, read_metadata, read_recording
from services.bus.zenoh_bus import Bus, BusConfig, Meta, Received
from services.recorder import info, node
from services.recorder.loadgen import scan_message
from services.replay import main as replay
from tests.conftest import Procs

GID_A, GID_B = bytes(range(16)), bytes(range(16, 32))
SCAN = codec.encode(scan_message(0, 500))


def _received(topic: schema.Topic, payload: bytes, gid: bytes | None = GID_A) -> Received:
    meta = Meta(topic.name, "k", len(payload), 1_000, seq=1, source_ts_ns=500, gid=gid)
    return Received(topic, None, meta, payload)


def _channels(path: Path) -> list[tuple[str, str]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return sorted((c.topic, c.metadata.get("publisher_gid", "")) for c in
                  summary.channels.values())


def test_only_genuine_messages_are_stored_with_their_publisher(tmp_path: Path, caplog) -> None:
    path = tmp_path / "r.mcap"
    recorder = node.Recorder(McapRecordingWriter(path))
    status = codec.encode(codec.make(schema.ROBOT_STATUS.type, action="move"))
    with caplog.at_level(logging.ERROR, logger="recorder"):
        recorder.on_message(_received(schema.SCAN, SCAN))
        recorder.on_message(_received(schema.SCAN, SCAN, GID_B))
        recorder.on_message(_received(schema.SCAN, SCAN, None))  # no attachment: unknown
        for junk in (b"\x00\x01\x00\x00garbage", SCAN[:-9], status):  # status: wrong type
            recorder.on_message(_received(schema.SCAN, junk))
        recorder.on_message(_received(schema.ROBOT_STATUS, status[:7]))
        recorder.on_message(_received(schema.SCAN, b"\x00\x01\x00\x00" + bytes(2 * limits.MIB)))
        recorder.start()
        recorder.stop()
    assert len(list(read_recording(path))) == 3
    assert recorder.rejected["undecodable"] == 4 and recorder.rejected["oversize"] == 1
    assert recorder.dropped == {"/scan": 4, "/robot/status": 1}
    assert _channels(path) == [("/scan", ""), ("/scan", GID_A.hex()), ("/scan", GID_B.hex())]
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 3  # once per (kind, topic)
    assert sum("undecodable on /scan" in line for line in lines) == 1
    with AnyReader([path]) as reader:  # rosbags merges the channels of the topic
        assert sum(c.msgcount for c in reader.connections if c.topic == "/scan") == 3


def test_oversize_is_refused_before_it_is_queued(tmp_path: Path) -> None:
    recorder = node.Recorder(McapRecordingWriter(tmp_path / "r.mcap"), max_backlog_bytes=100)
    recorder.on_message(_received(schema.SCAN, bytes(2 * limits.MIB)))
    assert recorder.rejected["oversize"] == 1 and recorder._backlog_bytes == 0
    recorder.start()
    recorder.stop()


def test_publishers_beyond_the_cap_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    recorder = node.Recorder(McapRecordingWriter(path))
    for k in range(node.MAX_PUBLISHERS_PER_TOPIC + 3):
        recorder.on_message(_received(schema.SCAN, SCAN, k.to_bytes(16, "little")))
    recorder.start()
    recorder.stop()
    assert len(_channels(path)) == node.MAX_PUBLISHERS_PER_TOPIC
    assert recorder.rejected["publishers"] == 3


def test_recorder_process_rejects_junk_from_the_bus(procs: Procs, tmp_path: Path) -> None:
    path = tmp_path / "rec.mcap"
    rec = procs.module("services.recorder.node", "-o", str(path), "--topics", "/scan")
    with Bus(BusConfig(connect=(procs.endpoint,)), "foreign") as bus:
        assert not bus.wait_for_nodes(["recorder"], 60)
        time.sleep(0.5)
        pub = bus.publisher(schema.SCAN)
        for payload in (SCAN, b"\x00\x01\x00\x00junk", bytes(20 * limits.MIB), SCAN):
            pub.publish_raw(payload, 500)
        time.sleep(1.0)
    rec.send_signal(signal.SIGTERM)
    assert rec.wait(timeout=20) == 0, procs.output(rec)
    assert len(list(read_recording(path))) == 2
    # the publisher's GID: rmw_zenoh's, derived from its graph token
    assert [gid for _, gid in _channels(path)] == [pub.gid.hex()]
    out = procs.output(rec)
    assert "rejected undecodable on /scan" in out and "rejected oversize on /scan" in out


# --- repair ------------------------------------------------------------------------------
@pytest.fixture
def cut_short(tmp_path: Path) -> tuple[Path, int]:
    """A recording as a killed recorder leaves it (chunks on disk, no summary, no footer),
    and the number of messages in its complete chunks."""
    live = tmp_path / "live.mcap"
    writer = McapRecordingWriter(live)
    writer.add_metadata("eis.services", {"mapper": json.dumps(["--scenario", "paper_fig10"])})
    for i in range(30):
        writer.write(schema.SCAN, codec.encode(scan_message(i, 1000 + i)), 2000 + i, 1000 + i,
                     i, GID_A.hex())
        if i % 10 == 9:
            writer.flush()
    cut = tmp_path / "recording.mcap"
    shutil.copyfile(live, cut)
    writer.close()
    return cut, 30


@pytest.mark.parametrize("cut_bytes", [0, 300], ids=["no_footer", "cut_in_last_chunk"])
def test_repair_makes_a_cut_file_open_in_rosbags(cut_short, cut_bytes: int, capsys) -> None:
    path, written = cut_short
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - cut_bytes])
    with pytest.raises(Exception):  # noqa: B017 - whatever rosbags raises on a cut file
        with AnyReader([path]) as reader:
            list(reader.messages())
    assert info.main(["--repair", str(path)]) == 0
    assert "repaired" in capsys.readouterr().out
    with AnyReader([path]) as reader:
        got = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert len(got) == (written if not cut_bytes else 20)  # the cut chunk is lost
    assert [m.header.stamp.nanosec for m in got] == [1000 + i for i in range(len(got))]
    assert read_metadata(path)["eis.services"]["mapper"]
    assert _channels(path) == [("/scan", GID_A.hex())]
    assert path.with_name("recording.mcap.truncated").read_bytes() == data[: len(data) - cut_bytes]
    assert info.main(["--repair", str(path)]) == 0  # now complete: nothing to do
    assert "nothing to repair" in capsys.readouterr().out


def test_repair_of_garbage_is_one_error_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a recording")
    assert info.main(["--repair", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "cannot repair" in err and "Traceback" not in err
    assert bad.read_bytes() == b"not a recording"


# --- replay --check ------------------------------------------------------------------------
def test_replay_check_reports_a_corrupt_message(tmp_path: Path, capsys) -> None:
    path = tmp_path / "corrupt.mcap"
    with McapRecordingWriter(path) as writer:  # the writer stores whatever it is given
        writer.add_metadata("eis.services", {"mapper": json.dumps(["--scenario", "paper_fig10"])})
        writer.write(schema.SCAN, SCAN, 10, 5)
        writer.write(schema.SCAN, b"\x00\x01\x00\x00 not a scan", 20, 6)
    assert replay.main([str(path), "--service", "mapper", "--check"]) == 2
    err = capsys.readouterr().err
    assert "eis replay:" in err and "corrupt" in err and "/scan" in err
    assert "does not decode" in err


def test_a_sample_the_cache_delivers_after_later_ones_is_stored_in_order(tmp_path: Path) -> None:
    """A restarted recorder's subscription reaches a publisher a moment after it was declared:
    what was published meanwhile arrives only from the publisher's cache, after later samples
    of that publisher. It is stored at its publish time, so every topic reads in order."""
    path = tmp_path / "r.mcap"
    recorder = node.Recorder(McapRecordingWriter(path))
    recorder.subscribed_at_ns = 1_000  # both were published after the subscriptions
    scans = [codec.encode(scan_message(t_ns, 500)) for t_ns in (0, 1)]
    for seq, publish_ns, receive_ns, payload in ((2, 2_100, 2_200, scans[1]),
                                                 (1, 2_000, 2_300, scans[0])):
        meta = Meta(schema.SCAN.name, "k", len(payload), receive_ns, seq=seq,
                    source_ts_ns=publish_ns, gid=GID_A)
        recorder.on_message(Received(schema.SCAN, None, meta, payload))
    recorder.start()
    recorder.stop()
    stored = list(read_recording(path))
    assert [r.payload for r in stored] == scans
    assert [r.log_time_ns for r in stored] == [2_000, 2_200]
    assert recorder.recovered == {"/scan": 1}
