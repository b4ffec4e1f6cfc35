"""Two OS processes exchange every message type over Zenoh on loopback, without multicast.

Also: a plain Zenoh subscriber on ``<domain>/<topic>/**`` (what a ROS 2 node on rmw_zenoh
does) receives our samples with a valid 33-byte attachment; garbage, truncated and wrong-type
payloads are logged, counted and dropped, and the next valid message still arrives.
"""

from __future__ import annotations

import logging
import subprocess
import sys
import time

import pytest
import zenoh

from services.bus import codec, schema
from services.bus.zenoh_bus import ATTACHMENT_SIZE, Bus, BusConfig, Inbox, unpack_attachment
from tests.bus.sample_messages import sample


def test_every_type_between_processes(zenoh_hub: str, caplog: pytest.LogCaptureFixture) -> None:
    raw_keys: list[tuple[str, bytes | None]] = []
    with Bus(BusConfig(connect=(zenoh_hub,)), "listener") as bus:
        inbox = Inbox(bus, schema.TOPICS)
        bus.session.declare_subscriber(
            "0/scan/**",
            lambda s: raw_keys.append(
                (str(s.key_expr), s.attachment.to_bytes() if s.attachment else None)
            ),
        )
        bus.declare_alive()
        with caplog.at_level(logging.ERROR):
            sent_after_ns = time.time_ns()
            proc = subprocess.run(
                [sys.executable, "-m", "tests.bus.publish_samples", zenoh_hub, "listener"],
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert proc.returncode == 0, proc.stderr
            received = []
            deadline = time.monotonic() + 5
            while len(received) < len(schema.TOPICS) + 1 and time.monotonic() < deadline:
                item = inbox.get(0.1)
                if item is not None:
                    received.append(item)
        by_topic: dict[str, list] = {}
        for item in received:
            by_topic.setdefault(item.topic.name, []).append(item)
        for topic in schema.TOPICS:
            assert topic.name in by_topic, f"nothing received on {topic.name}"
            got = by_topic[topic.name][0]
            assert codec.encode(got.msg) == codec.encode(sample(topic)), topic.name
            assert got.meta.seq == 1 and got.meta.gid is not None
        # the valid scan after the bad ones arrived too, as the publisher's second scan
        assert [r.meta.seq for r in by_topic["/scan"]] == [1, 2]
        # garbage, truncated, wrong payload, wrong type name, short attachment: 5 drops
        assert bus.decode_errors["/scan"] == 5
        assert "dropped sample on /scan" in caplog.text
    # the first and the last /scan samples are the publisher's own (the rest are the bad ones)
    ours = [raw_keys[0], raw_keys[-1]]
    for key, att in ours:
        assert key.endswith(codec.type_hash(schema.SCAN.type))
        assert att is not None and len(att) == ATTACHMENT_SIZE == 33
    seqs = [unpack_attachment(att)[0] for _, att in ours]
    assert seqs == [1, 2]
    # the source timestamp is the publisher's wall clock at publish, as rmw_zenoh's, not the
    # message's (sim time) stamp
    source_ts_ns = unpack_attachment(ours[0][1])[1]
    assert source_ts_ns != 12_345_678_900 and sent_after_ns <= source_ts_ns <= time.time_ns()


def test_key_format_is_rmw_zenoh() -> None:
    from services.bus.zenoh_bus import data_key

    key = data_key(0, "/scan", schema.SCAN.type)
    assert key.startswith("0/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_")
    assert len(key.rsplit("RIHS01_", 1)[1]) == 64
    zenoh.KeyExpr(key)  # a valid key expression
