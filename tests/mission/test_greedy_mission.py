"""The greedy baseline through the real stack: paper_fig10, hard deadline, t_limit = 60 s.

It must end within t_limit, at home, with the executive's summary, and its recording must
replay (``eis replay --service planner --check``) from the argv recorded in the file.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

from tests.mission.conftest import T_LIMIT_S, run_mission

HOME_M = (0.5, 2.75)


def test_greedy_hard_deadline_ends_in_time_at_home(tmp_path: Path) -> None:
    summary = run_mission(tmp_path, "hard", "--planner", "greedy", timeout_s=300)
    assert summary["stop_reason"].startswith("greedy: ")
    assert summary["total_time_s"] <= T_LIMIT_S
    assert math.dist(summary["path_m"][-1], HOME_M) < 0.15
    assert summary["steps"][-1]["group"] == "home" and summary["steps"][-1]["state"] == "done"
    assert all(p.get("planner") == "greedy" for p in summary["plans"])
    for name in ("recording.mcap", "summary.json", "summary.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    out = subprocess.run([sys.executable, "-m", "services.cli", "replay",
                          str(tmp_path / "recording.mcap"), "--service", "planner", "--check"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and ": OK in" in out.stdout, out.stdout[-2000:] + out.stderr
