"""Junk on the bus: oversized and undecodable payloads, and summaries that are not summaries.

Payloads beyond their type's bound are refused before decoding; a subscriber counts them with
the undecodable ones (logged once per topic) and keeps delivering the good messages. A
/summary of invalid JSON or of the wrong shape is named by ``validate_summary`` instead of
crashing its reader.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
import pytest

from services.bus import codec, limits, schema, stamps
from services.bus.mcap_io import read_recording
from services.bus.node_runner import Rejections
from services.bus.summary_check import summary_json_problem, validate_summary
from services.bus.zenoh_bus import Bus, BusConfig, Inbox
from services.recorder.loadgen import scan_message

ROOT = Path(__file__).resolve().parents[2]


def _image(width: int, height: int) -> object:
    data = np.zeros(width * height * 3, dtype=np.uint8)
    return codec.make(schema.IMAGE.type, header=stamps.header(1), width=width, height=height,
                      encoding="rgb8", step=3 * width, data=data)


def test_oversized_payload_is_refused_before_decoding(monkeypatch) -> None:
    big_scan = codec.encode(scan_message(0, 1, beams=200_000))  # 1.6 MB of valid LaserScan
    assert len(big_scan) > limits.max_payload_bytes(schema.SCAN.type)

    def no_parsing(*args: object) -> None:
        raise AssertionError("an oversized payload was parsed")

    monkeypatch.setattr(codec.typestore(), "deserialize_cdr", no_parsing)
    with pytest.raises(codec.CodecError, match="exceeds"):
        codec.decode(big_scan, schema.SCAN.type)
    with pytest.raises(codec.CodecError, match="exceeds"):
        codec.decode(b"\x00\x01\x00\x00" + bytes(17 * limits.MIB), schema.IMAGE.type)


def test_large_types_have_their_own_bound() -> None:
    frame = codec.encode(_image(1920, 1080))  # 6 MB: a real camera's frame still fits
    assert codec.decode(frame, schema.IMAGE.type).width == 1920
    assert limits.max_payload_bytes(schema.MAP.type) == 16 * limits.MIB
    assert limits.max_payload_bytes(schema.TF.type) == limits.SMALL_PAYLOAD_BYTES


def test_subscriber_drops_junk_logs_once_and_keeps_serving(zenoh_hub: str, caplog) -> None:
    good = codec.encode(scan_message(1, 5))
    junk = [codec.encode(scan_message(0, 1, beams=200_000)), b"\x00\x01\x00\x00garbage",
            b"\x00\x01\x00\x00" + bytes(50 * limits.MIB)]
    with caplog.at_level(logging.ERROR, logger="services.bus.zenoh_bus"), \
            Bus(BusConfig(connect=(zenoh_hub,)), "junk-sub") as sub, \
            Bus(BusConfig(connect=(zenoh_hub,)), "junk-pub") as pub:
        inbox = Inbox(sub, (schema.SCAN,))
        time.sleep(0.5)
        for payload in [*junk, good]:
            pub.publisher(schema.SCAN).publish_raw(payload, 5)
        got = inbox.get(timeout_s=10)
        time.sleep(0.2)
        assert got is not None and got.payload == good and inbox.drain() == []
        assert sub.decode_errors[schema.SCAN.name] == len(junk)
    assert sum("dropped sample on /scan" in r.getMessage() for r in caplog.records) == 1


def test_rejections_count_every_one_and_log_once_per_kind_and_topic(caplog) -> None:
    rejected = Rejections("test-node")
    with caplog.at_level(logging.ERROR, logger="test-node"):
        for _ in range(5):
            rejected.reject("oversize", "/scan", "too big")
        rejected.reject("oversize", "/tf", "too big")
        rejected.reject("undecodable", "/scan", "garbage")
    assert rejected["oversize"] == 6 and rejected["undecodable"] == 1 and rejected["x"] == 0
    assert len(caplog.records) == 3


# --- /summary ---------------------------------------------------------------------------
def _golden_summary() -> dict:
    path = ROOT / "recordings" / "paper_fig10_none.mcap"
    rec = next(iter(read_recording(path, ["/summary"])))
    return json.loads(codec.decode(rec.payload, rec.topic.type).json)


BAD_SUMMARIES = {
    "a list": [],
    "no total time": {"verified": []},
    "total time nan": {"total_time_s": "nan"},
    "total time bool": {"total_time_s": True},
    "stop reason not text": {"total_time_s": 1.0, "stop_reason": 5},
    "area not a number": {"total_time_s": 1.0, "unknown_area_m2": "lots"},
    "verified not a list": {"total_time_s": 1.0, "verified": {"a": 1}},
    "position not numbers": {"total_time_s": 1.0, "verified": [{"position_m": ["x", "y"]}]},
    "position too short": {"total_time_s": 1.0, "candidates": [{"position_m": [1.0]}]},
    "class not text": {"total_time_s": 1.0, "rejected": [{"position_m": [1, 2], "class": 3}]},
    "path not pairs": {"total_time_s": 1.0, "path_m": [[1.0, 2.0, 3.0]]},
    "map not an object": {"total_time_s": 1.0, "map": "x"},
    "step target junk": {"total_time_s": 1.0, "steps": [{"target_m": "here"}]},
    "steps not objects": {"total_time_s": 1.0, "steps": [7]},
}


@pytest.mark.parametrize("name", list(BAD_SUMMARIES))
def test_summary_of_the_wrong_shape_is_named(name: str) -> None:
    assert validate_summary(BAD_SUMMARIES[name])
    assert summary_json_problem(json.dumps(BAD_SUMMARIES[name]))


@pytest.mark.parametrize("text", ["{", "", "nul", "[" * 100_000, '{"total_time_s": NaN}'])
def test_invalid_json_is_named(text: str) -> None:
    assert summary_json_problem(text)


def test_genuine_summaries_pass_and_their_files_are_written(tmp_path: Path) -> None:
    from services.launch.summary_files import write_summary_files

    document = _golden_summary()
    assert validate_summary(document) is None
    minimal = {"total_time_s": 3.0}
    assert validate_summary(minimal) is None
    for i, doc in enumerate((document, minimal)):
        out = tmp_path / str(i)
        out.mkdir()
        msg = codec.make(schema.SUMMARY.type, json=json.dumps(doc))
        assert (out / "summary.json") in write_summary_files(out, msg, None)
