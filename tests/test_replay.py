"""`eis replay --check` on the committed golden recordings (recordings/README.md).

A fresh mapper, perception and planner, fed the recorded inputs, reproduce every recorded
output bit for bit; a changed planner parameter shows up as a readable diff; a corrupt file
is a clear error.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = sorted((ROOT / "recordings").glob("paper_fig10_*.mcap"))


# numpy's AVX-512 kernels switched off: another CPU's last bits (recordings/README.md)
WITHOUT_AVX512 = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}


def replay(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services.cli", "replay", *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT,
                          env={**os.environ, **(env or {})})


def test_golden_recordings_exist() -> None:
    assert {p.stem for p in GOLDEN} == {"paper_fig10_none", "paper_fig10_soft", "paper_fig10_hard"}
    for path in GOLDEN:
        assert path.stat().st_size < 12e6, f"{path.name} is too large for the repository"


@pytest.mark.parametrize("service", ["mapper", "perception", "planner"])
@pytest.mark.parametrize("recording", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_replay_reproduces_the_recording(recording: Path, service: str) -> None:
    out = replay(str(recording), "--service", service, "--check")
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert ": OK in" in out.stdout
    assert "messages compared" in out.stdout


@pytest.mark.parametrize("recording", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_planner_replay_does_not_hinge_on_the_cpus_simd_kernels(recording: Path) -> None:
    """The planner's decisions are the same with numpy's AVX-512 kernels off (on a CPU
    without them this is the plain check again): ties are not settled by rounding."""
    out = replay(str(recording), "--service", "planner", "--check", env=WITHOUT_AVX512)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert ": OK in" in out.stdout


def test_changed_planner_parameter_shows_as_a_diff() -> None:
    recording = ROOT / "recordings" / "paper_fig10_none.mcap"
    args = "--scenario paper_fig10 --loss hard --t-limit 20"
    out = replay(str(recording), "--service", "planner", "--check", "--args", args)
    assert out.returncode == 1
    assert "FAILED" in out.stdout and "DIFF /planner/plan[0]" in out.stdout
    assert "recorded" in out.stdout and "replayed" in out.stdout  # field-level detail


def test_corrupt_recording_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 100)
    out = replay(str(bad), "--service", "mapper", "--check")
    assert out.returncode == 2
    assert "eis replay:" in out.stderr and "Traceback" not in out.stderr


def test_playback_onto_the_bus(zenoh_hub: str) -> None:
    """`eis replay FILE --rate X --topics ... --clock` publishes like `ros2 bag play`."""
    from collections import defaultdict

    from services.bus import schema
    from services.bus.mcap_io import read_recording
    from services.bus.zenoh_bus import Bus, BusConfig

    recording = ROOT / "recordings" / "paper_fig10_hard.mcap"
    want = [r.payload for r in read_recording(recording, ["/robot/status"])]
    got: dict[str, list[bytes]] = defaultdict(list)
    with Bus(BusConfig(connect=(zenoh_hub,)), "playback-test") as bus:
        for topic in (schema.ROBOT_STATUS, schema.SCAN, schema.CLOCK):
            bus.subscribe(topic, lambda r: got[r.topic.name].append(r.payload))
        out = subprocess.run(
            [sys.executable, "-m", "services.cli", "replay", str(recording), "--rate", "20",
             "--topics", "/robot/status", "--clock", "--connect", zenoh_hub],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
        )
        assert out.returncode == 0, out.stderr[-2000:]
    assert got["/robot/status"] == want  # every status, in order, bit for bit
    assert not got["/scan"]  # filtered out
    assert len(got["/clock"]) == len(want)  # a /clock before each played message
