"""Mission benchmark: per loss, sim time, wall time and their ratio (recorder on), and the
replay time of each golden recording.

    python benchmarks/mission.py            # the three losses, t_limit 60 s
    python benchmarks/mission.py --losses none

Each mission is the real stack (`eis up`: hub, recorder, robot_io, mapper, perception and
planner as processes over Zenoh) in lockstep; the ratio is sim seconds per wall second
(the goal: >= 10x faster than real time on a 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER_S = {"none": 150.0, "soft": 102.0, "hard": 67.0}


def mission_wall_s(recording: Path) -> float:
    """Wall time of the mission itself: first message to /summary, by the recorder's clock."""
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]
    from services.bus.mcap_io import read_recording

    first = last = None
    for rec in read_recording(recording):
        first = rec.log_time_ns if first is None else first
        if rec.topic.name == "/summary":
            last = rec.log_time_ns
    return (last - first) / 1e9 if first is not None and last is not None else float("nan")


def run_mission(loss: str, out: Path) -> tuple[float, float, dict]:
    """(wall s, sim s, summary) of one `eis up` run (start-up and shutdown included)."""
    cmd = [sys.executable, "-m", "services.cli", "up", "--port", "0", "--quiet", "--loss", loss,
           "--t-limit", "60", "--clock", "lockstep", "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    wall_s = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    return wall_s, float(summary["total_time_s"]), summary


def replay_s(recording: Path, service: str) -> float:
    """Wall time of `eis replay --check` for one service (the check itself must pass)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "services.cli", "replay", str(recording), "--service",
                    service, "--check"], check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--losses", nargs="+", default=list(PAPER_S), choices=list(PAPER_S))
    args = p.parse_args(argv)
    print("wall_s: the whole `eis up` (process start-up, mission, shutdown, summary files);")
    print("mission_s: the mission itself (first message to /summary in the recording)")
    print("loss   paper_s   sim_s   wall_s  sim/wall   mission_s  sim/mission   verified   "
          "candidates   unknown_m2")
    with tempfile.TemporaryDirectory() as tmp:
        for loss in args.losses:
            out = Path(tmp) / loss
            wall, sim, summary = run_mission(loss, out)
            verified = ",".join(sorted(c["class"] for c in summary["verified"])) or "-"
            cands = ",".join(sorted(c["class"] for c in summary["candidates"])) or "-"
            mission = mission_wall_s(out / "recording.mcap")
            print(f"{loss:6s} {PAPER_S[loss]:7.0f} {sim:7.1f} {wall:8.1f} {sim / wall:8.1f}x"
                  f" {mission:10.1f} {sim / mission:11.1f}x   {verified:8s}   {cands:10s}   "
                  f"{summary['unknown_area_m2']:.2f}")
    print("\nreplay --check of the golden recordings (wall s, includes process start-up)")
    print("recording                 mapper  perception  planner   size_MB")
    for rec in sorted((ROOT / "recordings").glob("paper_fig10_*.mcap")):
        times = [replay_s(rec, s) for s in ("mapper", "perception", "planner")]
        print(f"{rec.name:25s} {times[0]:6.2f} {times[1]:11.2f} {times[2]:8.2f}"
              f"   {rec.stat().st_size / 1e6:7.1f}")
    print(f"\nreproduce: python benchmarks/mission.py --losses {' '.join(args.losses)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
