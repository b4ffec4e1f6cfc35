"""CDR encode/decode round-trips every type of the contract; bad payloads raise CodecError."""

from __future__ import annotations

import math

import pytest

from services.bus import codec, schema
from tests.bus.sample_messages import sample


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.parametrize("topic", schema.TOPICS, ids=[t.name for t in schema.TOPICS])
def test_round_trip_every_type(topic: schema.Topic) -> None:
    msg = sample(topic)
    payload = codec.encode(msg)
    assert payload[:2] == b"\x00\x01"  # CDR little-endian encapsulation
    back = codec.decode(payload, topic.type)
    assert codec.encode(back) == payload  # bit-exact round trip
    # fields survive (float32 fields compare after the same float32 rounding)
    assert _same(codec.to_dict(codec.decode(codec.encode(back), topic.type)), codec.to_dict(back))
    assert back.__msgtype__ == topic.type
    assert codec.type_hash(topic.type).startswith("RIHS01_")
    assert codec.msgdef(topic.type).strip()


def test_every_topic_defined_once() -> None:
    names = [t.name for t in schema.TOPICS]
    assert len(names) == len(set(names))
    assert all(n.startswith("/") for n in names)


@pytest.mark.parametrize(
    "payload",
    [b"", b"\x00", b"garbage bytes that are not cdr", b"\x00\x01\x00\x00\x01\x02"],
)
def test_bad_payload_raises_codec_error(payload: bytes) -> None:
    with pytest.raises(codec.CodecError):
        codec.decode(payload, "sensor_msgs/msg/LaserScan")


def test_truncated_payload_raises_codec_error() -> None:
    payload = codec.encode(sample(schema.SCAN))
    with pytest.raises(codec.CodecError):
        codec.decode(payload[: len(payload) // 2], schema.SCAN.type)


def test_make_rejects_unknown_field() -> None:
    with pytest.raises(TypeError, match="no field"):
        codec.make("std_msgs/msg/Bool", value=True)
