"""Remake the golden recordings: one lockstep paper_fig10 mission per loss, t_limit 60 s.

    python recordings/make_golden.py            # all three losses
    python recordings/make_golden.py soft       # one

Each run is `eis up` (every service a process over Zenoh, recorder on) with the LRF at 5 Hz
and no camera frames while walking (frames only at look-around, observe and verify), which
keeps each file a few MB; the files replace recordings/paper_fig10_<loss>.mcap.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
LOSSES = ("none", "soft", "hard")
GOLDEN_ARGS = ("--scenario", "paper_fig10", "--t-limit", "60", "--clock", "lockstep",
               "--seed", "7", "--lrf-hz", "5", "--camera-walking-hz", "0")


def golden_path(loss: str) -> Path:
    """Where the golden recording of a loss lives."""
    return HERE / f"paper_fig10_{loss}.mcap"


def make(loss: str) -> Path:
    """Run the mission for ``loss`` and store its recording; returns the path."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "services.cli", "up", "--port", "0", "--quiet",
               "--loss", loss, "--out", tmp, *GOLDEN_ARGS]
        subprocess.run(cmd, check=True)
        target = golden_path(loss)
        shutil.copyfile(Path(tmp) / "recording.mcap", target)
    print(f"wrote {target} ({target.stat().st_size / 1e6:.1f} MB)")
    return target


def main(argv: list[str]) -> int:
    for loss in argv or LOSSES:
        if loss not in LOSSES:
            print(f"unknown loss {loss!r}; one of {LOSSES}", file=sys.stderr)
            return 2
        make(loss)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
