"""Missions run through the real stack (`eis up`: every service a process, over Zenoh)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

T_LIMIT_S = 60.0
LOSSES = ("none", "soft", "hard")


def run_mission(out_dir: Path, loss: str, *extra: str, timeout_s: float = 600) -> dict:
    """Run `eis up` (lockstep, seeded) into ``out_dir``; returns summary.json."""
    cmd = [sys.executable, "-m", "services.cli", "up", "--port", "0", "--quiet",
           "--loss", loss, "--t-limit", str(T_LIMIT_S), "--clock", "lockstep",
           "--out", str(out_dir), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    assert proc.returncode == 0, f"eis up failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return json.loads((out_dir / "summary.json").read_text())


@pytest.fixture(scope="session")
def missions(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict]]:
    """One mission per loss on paper_fig10 (shared by the mission tests)."""
    runs = {}
    for loss in LOSSES:
        out = tmp_path_factory.mktemp(f"mission_{loss}")
        runs[loss] = (out, run_mission(out, loss))
    return runs
