"""Cost of the bus's authentication and access control: paper_fig10 with and without.

    python benchmarks/auth.py               # 2 pairs, loss none
    python benchmarks/auth.py --pairs 3 --loss hard

Alternates `eis up` (every service a process, recorder on, lockstep) with its default
per-run credentials and ACL and with `--no-auth` (the open stack of peers), so load drifts
hit both alike; prints each run's mission wall time (first recorded message to /summary,
by the recorder's clock), the ratio of the medians, and whether the summaries agree.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.mission import mission_wall_s  # noqa: E402


def run(loss: str, auth: bool, out: Path) -> tuple[float, dict]:
    """(mission wall s, summary) of one run."""
    cmd = [sys.executable, "-m", "services.cli", "up", "--port", "0", "--quiet", "--loss", loss,
           "--t-limit", "60", "--clock", "lockstep", "--out", str(out)]
    subprocess.run(cmd + ([] if auth else ["--no-auth"]), check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL)
    summary = json.loads((out / "summary.json").read_text())
    return mission_wall_s(out / "recording.mcap"), summary


def outcome(summary: dict) -> tuple:
    """What a run decided (not its wall-clock fields)."""
    return (round(summary["total_time_s"], 6), tuple(v["id"] for v in summary["verified"]),
            tuple(c["id"] for c in summary["candidates"]), summary["stop_reason"])


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pairs", type=int, default=2)
    p.add_argument("--loss", default="none", choices=("none", "soft", "hard"))
    args = p.parse_args(argv)
    walls: dict[bool, list[float]] = {True: [], False: []}
    outcomes: set[tuple] = set()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.pairs):
            for auth in (True, False):
                wall_s, summary = run(args.loss, auth, Path(tmp) / f"{k}_{int(auth)}")
                walls[auth].append(wall_s)
                outcomes.add(outcome(summary))
                print(f"pair {k + 1} {'auth   ' if auth else 'no-auth'}: mission {wall_s:6.2f} s"
                      f" wall, {summary['total_time_s']:.1f} s sim", flush=True)
    a, b = statistics.median(walls[True]), statistics.median(walls[False])
    print(f"median wall: auth {a:.2f} s, no-auth {b:.2f} s, ratio auth/no-auth {a / b:.3f};"
          f" summaries {'identical' if len(outcomes) == 1 else 'DIFFER'}")
    return 0 if len(outcomes) == 1 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
