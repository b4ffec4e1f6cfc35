"""Two lockstep missions with the same seed record identical messages on every topic.

Heartbeats (liveness traffic on /robot/command, sent on the wall clock) are left out; every
other message, sensor data included, must match byte for byte and in order.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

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


@pytest.mark.slow
def test_identical_under_load(missions: dict, tmp_path: Path) -> None:
    """Three lockstep runs, each with a busy loop on every core: the same messages (no
    decision may depend on when a message arrives, only on stamps and the protocol)."""
    first = _messages(missions["none"][0] / "recording.mcap")
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(os.cpu_count() or 2)]
    try:
        for k in range(3):
            out = tmp_path / f"run{k}"
            run_mission(out, "none", timeout_s=1200)
            other = _messages(out / "recording.mcap")
            assert other.keys() == first.keys()
            for topic, payloads in first.items():
                assert payloads == other[topic], f"run {k + 1}: {topic} differs under load"
    finally:
        for p in busy:
            p.kill()
