"""Two lockstep missions with the same seed record identical messages on every topic.

Heartbeats (liveness traffic on /robot/command, sent on the wall clock) are left out; every
other message, sensor data included, must match byte for byte and in order.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from services.bus.mcap_io import read_recording
from services.replay.check import is_behaviour
from tests.mission.conftest import run_mission


def _messages(path: Path) -> dict[str, list[bytes]]:
    by_topic: dict[str, list[bytes]] = defaultdict(list)
    for rec in read_recording(path):
        if is_behaviour(rec.topic, rec.payload):
            by_topic[rec.topic.name].append(rec.payload)
    return by_topic


def test_same_seed_same_recording(missions: dict, tmp_path: Path) -> None:
    first_dir, _ = missions["none"]
    run_mission(tmp_path, "none")
    first, second = _messages(first_dir / "recording.mcap"), _messages(tmp_path / "recording.mcap")
    assert first.keys() == second.keys()
    for topic, payloads in first.items():
        assert len(payloads) == len(second[topic]), topic
        assert payloads == second[topic], f"{topic} differs between the two runs"
    assert len(first["/camera/image_raw"]) > 5 and len(first["/scan"]) > 100
