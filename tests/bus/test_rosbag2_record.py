"""Recordings carry rosbag2's own metadata record, as rosbag2_storage_mcap writes it: a
Metadata record ``rosbag2`` whose ``serialized_metadata`` is BagMetadata version 9 (what
``ros2 bag info`` reads), with ``ROS_DISTRO`` the bus's configured distro."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from services.bus import codec, schema
from services.bus.mcap_io import McapRecordingWriter, read_metadata
from tests.bus.sample_messages import sample


def _record(path: Path) -> dict:
    with McapRecordingWriter(path) as writer:
        writer.add_metadata("eis.mission", {"scenario": "paper_fig10"})
        for k in range(3):
            writer.write(schema.SCAN, codec.encode(sample(schema.SCAN)), 1_000 + k, 900 + k)
        writer.write(schema.MAP, codec.encode(sample(schema.MAP)), 5_000, 4_000)
    return read_metadata(path)


def test_the_record_describes_the_bag(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("EIS_ROS_DISTRO", raising=False)
    records = _record(tmp_path / "recording.mcap")
    assert "eis.mission" in records  # the others stay
    record = records["rosbag2"]
    assert record["ROS_DISTRO"] == "jazzy"
    bag = yaml.safe_load(record["serialized_metadata"])
    assert bag["version"] == 9 and bag["storage_identifier"] == "mcap"
    assert bag["message_count"] == 4 and bag["ros_distro"] == "jazzy"
    assert bag["starting_time"] == {"nanoseconds_since_epoch": 1_000}
    assert bag["duration"] == {"nanoseconds": 4_000}
    assert bag["relative_file_paths"] == ["recording.mcap"]
    assert bag["files"] == [{"path": "recording.mcap", "starting_time": bag["starting_time"],
                             "duration": bag["duration"], "message_count": 4}]
    topics = {t["topic_metadata"]["name"]: t for t in bag["topics_with_message_count"]}
    assert {n: t["message_count"] for n, t in topics.items()} == {"/scan": 3, "/map": 1}
    for name, entry in topics.items():
        meta, topic = entry["topic_metadata"], schema.topic(name)
        assert meta["type"] == topic.type and meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == codec.type_hash(topic.type)
        (qos,) = meta["offered_qos_profiles"]
        assert qos["durability"] == ("transient_local" if topic.qos.transient_local
                                     else "volatile")
        assert qos["reliability"] == "reliable" and qos["history"] == "keep_last"
        assert qos["depth"] == topic.qos.depth


def test_the_record_names_the_configured_distro(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("EIS_ROS_DISTRO", "humble")
    record = _record(tmp_path / "r.mcap")["rosbag2"]
    assert record["ROS_DISTRO"] == "humble"
    assert yaml.safe_load(record["serialized_metadata"])["ros_distro"] == "humble"


def test_an_empty_recording_has_a_record_too(tmp_path: Path) -> None:
    with McapRecordingWriter(tmp_path / "empty.mcap"):
        pass
    bag = yaml.safe_load(read_metadata(tmp_path / "empty.mcap")["rosbag2"]["serialized_metadata"])
    assert bag["message_count"] == 0 and bag["topics_with_message_count"] == []
