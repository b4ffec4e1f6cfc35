"""kill -9 of the recorder mid-mission: eis up restarts it, the new recorder continues the
recording in a second segment (recording.1.mcap) and gets from the publishers' caches what its
first life had not stored, while the lockstep robot holds still. The mission ends as the
undisturbed one did, and the two segments read as one recording: the same messages on every
topic (heartbeats aside, which follow the wall clock), which `eis info` counts and
`eis replay --check` reproduces for every service."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from services.bus.mcap_io import read_recording, recording_segments
from services.replay.check import is_behaviour
from tests.mission.conftest import T_LIMIT_S
from tests.mission.test_crash_recovery import POINTS, _decisions, _kill_service

ROOT = Path(__file__).resolve().parents[2]


def _run_killing(out: Path, kills: list[tuple[str, str]]) -> str:
    """Run the mission, kill -9 each (service, point) in turn; eis up's output."""
    cmd = [sys.executable, "-m", "services.cli", "up", "--port", "0", "--loss", "none",
           "--t-limit", str(T_LIMIT_S), "--clock", "lockstep", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT)
    todo, lines = list(kills), []
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line)
        if todo and POINTS[todo[0][1]] in line:
            assert _kill_service(proc.pid, todo[0][0]), f"{todo[0][0]} was not found to kill"
            todo.pop(0)
    assert proc.wait(timeout=600) == 0, "".join(lines[-60:])
    assert not todo, f"never got to kill {todo}"
    return "".join(lines)


def _info_counts(path: Path) -> dict[str, int]:
    """Topic -> count, as `eis info` prints it."""
    out = subprocess.run([sys.executable, "-m", "services.cli", "info", str(path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return {m.group(1): int(m.group(2)) for m in
            re.finditer(r"Topic: (\S+)\s*\| Type: [^|]*\| Count: (\d+) \|", out.stdout)}


def _behaviour(path: Path) -> dict[str, list[bytes]]:
    by_topic: dict[str, list[bytes]] = {}
    for rec in read_recording(path):
        if is_behaviour(rec.topic, rec.payload):
            by_topic.setdefault(rec.topic.name, []).append(rec.payload)
    return by_topic


def _check(missions: dict, tmp_path: Path, point: str, then: str = "") -> None:
    """Kill the recorder at ``point`` (and ``then`` that service at the next point); the
    mission and its recording are the undisturbed ones."""
    undisturbed_dir, undisturbed = missions["none"]
    kills = [("recorder", point)]
    if then:
        kills.append((then, list(POINTS)[list(POINTS).index(point) + 1]))
    text = _run_killing(tmp_path, kills)
    if then:  # it rebuilt itself from the restarted recorder's log, every segment
        assert f"{then} exited (code -9): restart 1 of 3" in text
        assert f"{then} recovered from" in text
    assert "recorder exited (code -9): restart 1 of 3" in text
    assert "recorder recovered from" in text and "holding the robot" in text
    assert "no publisher cache held them" not in text  # nothing lost while it was down
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert _decisions(summary) == _decisions(undisturbed)
    recording = tmp_path / "recording.mcap"
    assert [p.name for p in recording_segments(recording)] == ["recording.mcap",
                                                                "recording.1.mcap"]
    assert f"wrote {tmp_path / 'recording.1.mcap'}" in text
    got, want = _info_counts(recording), _info_counts(undisturbed_dir / "recording.mcap")
    heartbeats = "/robot/command"  # sent on the wall clock: more while the robot held still
    assert {k: v for k, v in got.items() if k != heartbeats} == {
        k: v for k, v in want.items() if k != heartbeats}
    mine, theirs = _behaviour(recording), _behaviour(undisturbed_dir / "recording.mcap")
    assert Counter({k: len(v) for k, v in mine.items()}) == Counter(
        {k: len(v) for k, v in theirs.items()})
    assert mine == theirs  # every message, byte for byte and in order per topic
    for service in ("mapper", "perception", "planner"):
        out = subprocess.run([sys.executable, "-m", "services.cli", "replay", str(recording),
                              "--service", service, "--check"], cwd=ROOT, capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == 0 and ": OK in" in out.stdout, out.stdout[-2000:]


def test_a_killed_recorder_continues_in_a_new_segment_and_loses_nothing(
        missions: dict, tmp_path: Path) -> None:
    _check(missions, tmp_path, "early")


@pytest.mark.slow
@pytest.mark.parametrize("point", ["middle", "late"])
def test_a_recorder_killed_later_loses_nothing(missions: dict, tmp_path: Path,
                                               point: str) -> None:
    _check(missions, tmp_path, point)


@pytest.mark.slow
@pytest.mark.parametrize("then", ["mapper", "planner"])
def test_a_service_killed_after_the_recorder_recovers_from_every_segment(
        missions: dict, tmp_path: Path, then: str) -> None:
    _check(missions, tmp_path, "early", then)
