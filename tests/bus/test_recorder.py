"""The recorder as an OS process: N of N messages from another process, clean and hard stops.

A load generator process (``services.recorder.loadgen``) publishes 100 Hz LaserScans (1081
beams) and 10 Hz 640x480 rgb8 Images whose content is a pure function of (index, stamp); the
recording is then opened with rosbags (an independent reader with its own typestore, built from
the schemas in the file) and every message is compared with the one the generator built.
"""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from services.bus import codec, schema, stamps
from services.bus.mcap_io import read_recording
from services.recorder import node
from services.recorder.loadgen import image_message, scan_message
from tests.conftest import Procs

RECORDER = "services.recorder.node"
LOADGEN = "services.recorder.loadgen"
STOP_LIMIT_S = 2.0  # the recorder exits within this after SIGTERM


def start_recording(procs: Procs, path: Path, duration_s: float) -> tuple:
    """Start the recorder, then the generator (which waits for the recorder's token)."""
    recorder = procs.module(RECORDER, "-o", str(path))
    loadgen = procs.module(LOADGEN, "--duration-s", str(duration_s))
    return recorder, loadgen


def wait_for_size(path: Path, size_bytes: int, timeout_s: float) -> None:
    """Poll until ``path`` holds at least ``size_bytes`` (chunks written so far)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size >= size_bytes:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {size_bytes} bytes in {timeout_s} s")


def stop_within(proc: subprocess.Popen[bytes], limit_s: float) -> int:
    """SIGTERM ``proc``; its exit code, failing if it takes longer than ``limit_s``."""
    proc.send_signal(signal.SIGTERM)
    return proc.wait(timeout=limit_s)


def check_against_generator(path: Path, report: dict) -> None:
    """rosbags reads every message; each equals what the generator built for its index."""
    published = report["published"]
    t0_ns, periods = report["t0_ns"], report["periods_ns"]
    counts = {name: 0 for name in published}
    with AnyReader([path]) as reader:
        assert reader.typestore is not codec.typestore()
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            i = counts[conn.topic]
            stamp_ns = t0_ns + i * periods[conn.topic]
            assert stamps.to_ns(msg.header.stamp) == stamp_ns, (conn.topic, i)
            if conn.topic == schema.SCAN.name:
                want = scan_message(i, stamp_ns)
                assert np.array_equal(msg.ranges, want.ranges)
                assert np.array_equal(msg.intensities, want.intensities)
            else:
                want = image_message(i, stamp_ns)
                assert (msg.width, msg.height, msg.encoding) == (640, 480, "rgb8")
                assert np.array_equal(msg.data, want.data)
            counts[conn.topic] += 1
    assert counts == published  # N of N, in order on each topic
    for m in read_recording(path):
        assert m.log_time_ns >= m.publish_time_ns  # received after it was stamped and sent


@pytest.mark.parametrize(
    "duration_s",
    [pytest.param(2.0, id="2s"), pytest.param(10.0, id="10s")],
)
def test_records_every_message(procs: Procs, tmp_path: Path, duration_s: float) -> None:
    path = tmp_path / "rec.mcap"
    recorder, loadgen = start_recording(procs, path, duration_s)
    assert loadgen.wait(timeout=duration_s + 60) == 0, procs.output(loadgen)
    report = json.loads(procs.output(loadgen).strip().splitlines()[-1])
    expected = {"/scan": round(100 * duration_s), "/camera/image_raw": round(10 * duration_s)}
    assert report["published"] == expected
    assert stop_within(recorder, STOP_LIMIT_S) == 0, procs.output(recorder)
    total = sum(expected.values())
    assert f"recorded {total} messages" in procs.output(recorder)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()  # finalised: summary with statistics
    assert summary is not None and summary.statistics.message_count == total
    check_against_generator(path, report)


def test_sigterm_mid_recording_finalises_the_file(procs: Procs, tmp_path: Path) -> None:
    path = tmp_path / "rec.mcap"
    recorder, _ = start_recording(procs, path, 3.0)
    wait_for_size(path, 4_000_000, 20)  # a few chunks in: the stream is flowing
    assert stop_within(recorder, STOP_LIMIT_S) == 0, procs.output(recorder)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        read = sum(1 for _ in reader.iter_messages())  # through the chunk indexes
    assert read == summary.statistics.message_count > 0
    with AnyReader([path]) as reader:
        assert sum(c.msgcount for c in reader.connections) == read


def test_kill9_keeps_the_chunks_written(
    procs: Procs, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "rec.mcap"
    recorder, _ = start_recording(procs, path, 4.0)
    wait_for_size(path, 6_000_000, 20)
    time.sleep(0.5)
    kill_ns = time.time_ns()
    recorder.kill()
    recorder.wait(timeout=5)
    with caplog.at_level(logging.WARNING, logger="services.bus.mcap_io"):
        got = list(read_recording(path))
    assert len([r for r in caplog.records if r.levelno >= logging.WARNING]) == 1
    assert "incomplete" in caplog.text
    assert len(got) > 100
    for m in got:
        codec.decode(m.payload, m.topic.type)  # every message read is whole
    lost_s = (kill_ns - got[-1].log_time_ns) / 1e9
    assert lost_s < 1.5, f"the last message read is {lost_s:.2f} s before the kill"
    out = subprocess.run(
        [sys.executable, "-m", "services.recorder.info", str(path)], capture_output=True, text=True
    )
    assert out.returncode == 0 and "INCOMPLETE" in out.stdout


def test_info_output(tmp_path: Path) -> None:
    from services.bus.mcap_io import McapRecordingWriter

    path = tmp_path / "r.mcap"
    t0 = 1_750_000_000_000_000_000
    with McapRecordingWriter(path) as writer:
        for i in range(30):
            t = t0 + i * 10_000_000
            writer.write(schema.SCAN, codec.encode(scan_message(i, t)), t + 1000, t)
        for i in range(3):
            t = t0 + i * 100_000_000
            writer.write(schema.IMAGE, codec.encode(image_message(i, t, 64, 48)), t + 2000, t)
    out = subprocess.run(
        [sys.executable, "-m", "services.recorder.info", str(path)], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    fields = {ln.split(":", 1)[0]: ln.split(":", 1)[1].strip() for ln in lines if ":" in ln}
    assert fields["Files"] == str(path) and fields["Storage id"] == "mcap"
    assert fields["Status"] == "complete" and fields["Messages"] == "33"
    assert fields["Duration"] == "0.290s"  # 1000 ns .. 290 ms + 1000 ns
    assert fields["Start"].endswith("(1750000000.000001000)")
    scan_line = next(ln for ln in lines if "Topic: /scan " in ln)
    assert "Type: sensor_msgs/msg/LaserScan" in scan_line and "Count: 30 " in scan_line
    assert scan_line.endswith("Serialization Format: cdr")
    image_line = next(ln for ln in lines if "Topic: /camera/image_raw " in ln)
    assert "Count: 3 " in image_line
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"nope")
    out = subprocess.run(
        [sys.executable, "-m", "services.recorder.info", str(bad)], capture_output=True, text=True
    )
    assert (
        out.returncode == 1 and "not an MCAP file" in out.stderr and "Traceback" not in out.stderr
    )


def test_topic_selection_and_default_output() -> None:
    import datetime as dt

    assert node.select_topics(None) == schema.TOPICS
    assert node.select_topics(["/scan", "/odom"]) == (schema.SCAN, schema.ODOM)
    with pytest.raises(KeyError, match="/nope"):
        node.select_topics(["/nope"])
    when = dt.datetime(2025, 3, 4, 5, 6, 7, tzinfo=dt.UTC)
    assert node.default_output(when) == Path("recordings/runs/20250304T050607Z/recording.mcap")


def test_unknown_topic_flag_exits_2(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", RECORDER, "-o", str(tmp_path / "x.mcap"), "--topics", "/nope"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and "unknown topic '/nope'" in out.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_recorder_survives_bad_samples(tmp_path: Path) -> None:
    """In process, no Zenoh: odd stamps fall back to the receive time, bad ones are counted."""
    from services.bus.mcap_io import McapRecordingWriter
    from services.bus.zenoh_bus import Meta, Received

    def received(topic: schema.Topic, payload: bytes, source_ts_ns: int | None) -> Received:
        meta = Meta(topic.name, "k", len(payload), 1_000, seq=3, source_ts_ns=source_ts_ns)
        return Received(topic, None, meta, payload)

    path = tmp_path / "r.mcap"
    payload = codec.encode(scan_message(0, 500))
    odd = b"\x00\x01\x00\x00"
    limit = 3 * len(payload) + len(odd)
    recorder = node.Recorder(McapRecordingWriter(path), max_backlog_bytes=limit)
    # queued before the writer thread starts, so the backlog fills deterministically
    recorder.on_message(received(schema.SCAN, payload, 500))
    recorder.on_message(received(schema.SCAN, payload, None))  # no attachment
    recorder.on_message(received(schema.SCAN, payload, -7))  # not a valid stamp
    unknown = schema.Topic("/odd", "no_pkg/msg/Nothing")
    recorder.on_message(received(unknown, odd, 500))  # no definition: the write fails
    recorder.on_message(received(schema.SCAN, payload, 600))  # backlog full: dropped
    recorder.start()
    recorder.stop()
    got = list(read_recording(path))
    assert [m.publish_time_ns for m in got] == [500, 1_000, 1_000]
    assert recorder.dropped == {"/odd": 1, "/scan": 1}
    assert not recorder.failed.is_set()


def test_existing_output_is_kept_and_bad_endpoint_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "recording.mcap"
    path.write_bytes(b"an earlier run")
    out = subprocess.run(
        [sys.executable, "-m", RECORDER, "-o", str(path), "--connect", "not-an-endpoint"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 1 and "cannot open the Zenoh session" in out.stderr
    assert "Traceback" not in out.stderr
    kept = list(tmp_path.glob("recording.*.mcap"))
    assert len(kept) == 1 and kept[0].read_bytes() == b"an earlier run"
    assert list(read_recording(path)) == []  # the new file is a valid, empty recording
