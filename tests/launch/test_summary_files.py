"""summary.png draws the map in ROS map colours (free white, occupied black, unknown grey, as
map_server writes map.pgm) and timeline.png (the paper's Fig. 9: actions, plans and value
accrued against the deadline) takes t_limit and class values from the recorded mission."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from services.bus import codec, schema
from services.launch import summary_files as sf

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "recordings" / "paper_fig10_none.mcap"


def test_the_map_is_drawn_in_ros_map_colours(tmp_path: Path) -> None:
    grid = np.array([[-1, 0, 25], [26, 64, 65], [100, 0, -1]], dtype=np.int8)
    rgb = sf.map_rgb(grid)
    assert tuple(rgb[0, 1]) == tuple(rgb[0, 2]) == (1.0, 1.0, 1.0)  # free: white
    assert tuple(rgb[1, 2]) == tuple(rgb[2, 0]) == (0.0, 0.0, 0.0)  # occupied: black
    for cell in (rgb[0, 0], rgb[1, 0], rgb[1, 1], rgb[2, 2]):  # unknown and in between: grey
        assert tuple(cell) == (205 / 255,) * 3
    # the same grey and white as the map.pgm a map_server reads
    msg = codec.make(schema.MAP.type, data=grid.ravel().tolist())
    msg.info.width, msg.info.height, msg.info.resolution = 3, 3, 0.05
    sf.write_map(tmp_path, msg)
    pgm = np.frombuffer((tmp_path / "map.pgm").read_bytes()[-9:], dtype=np.uint8)
    assert set(pgm.tolist()) == {0, 205, 254}


def _summary() -> dict:
    return {
        "scenario": "paper_fig10", "loss": "soft", "total_time_s": 40.0,
        "steps": [
            {"action": "look_around", "t_s": 5.0, "duration_s": 5.0, "state": "done",
             "group": "initial"},
            {"action": "move", "t_s": 12.0, "duration_s": 7.0, "state": "done",
             "group": "obj:B-1"},
            {"action": "verify", "t_s": 14.0, "duration_s": 2.0, "state": "done",
             "group": "obj:B-1"},
            {"action": "verify", "t_s": 30.0, "duration_s": 2.0, "state": "done",
             "group": "obj:A-1+C-1"},
            {"action": "move", "t_s": 40.0, "duration_s": "nan", "state": "done"},
        ],
        "verified": [{"id": "B-1", "class": "B", "position_m": [1, 1], "inliers_history": [50]},
                     {"id": "C-1", "class": "C", "position_m": [2, 1],
                      "inliers_history": [3, 20]}],
        "plans": [{"cycle": 1, "elapsed_s": 5.0, "time_s": 30.0,
                   "groups": ["obj:B-1", "obj:A-1+C-1"],
                   "group_values": {"obj:B-1": 50.0, "obj:A-1+C-1": 110.0}}],
    }


def test_value_is_accrued_when_each_object_is_verified() -> None:
    facts = sf.MissionFacts(60.0, 0.6, {"A": 100.0, "B": 50.0, "C": 10.0})
    assert sf.value_events(_summary(), facts) == [(14.0, 50.0, "B-1"), (30.0, 10.0, "C-1")]
    # without the scenario's class values: each member's share of its group's value
    assert sf.value_events(_summary(), sf.MissionFacts()) == [(14.0, 50.0, "B-1"),
                                                              (30.0, 55.0, "C-1")]
    assert [s["action"] for _, _, s in sf.timed_steps(_summary())] == [
        "look_around", "move", "verify", "verify"]  # a step without a duration is left out


def test_the_facts_come_from_the_recorded_mission(tmp_path: Path) -> None:
    assert sf.mission_facts(tmp_path) == sf.MissionFacts()  # no recording: none
    shutil.copy(GOLDEN, tmp_path / "recording.mcap")
    facts = sf.mission_facts(tmp_path)
    assert facts.t_limit_s == 60.0 and facts.class_values == {"A": 100.0, "B": 50.0, "C": 10.0}


def test_both_figures_are_written(tmp_path: Path) -> None:
    msg = codec.make(schema.SUMMARY.type, json=json.dumps(_summary()))
    written = sf.write_summary_files(tmp_path, msg, None)
    assert [p.name for p in written] == ["summary.json", "summary.png", "timeline.png"]
    for name in ("summary.png", "timeline.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_drawing_preload_runs_at_low_priority_in_its_own_thread() -> None:
    """eis up imports matplotlib during the mission in a thread of its own at nice
    PRELOAD_NICE (Linux: setpriority on the thread id), leaving the process's priority alone."""
    import os
    import sys
    import threading

    from services.launch import up

    seen: dict[str, int] = {}

    def run() -> None:
        up._preload_drawing()
        if sys.platform.startswith("linux"):
            seen["thread"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    before = os.getpriority(os.PRIO_PROCESS, 0)
    worker = threading.Thread(target=run)
    worker.start()
    worker.join(60)
    assert "matplotlib.figure" in sys.modules
    assert os.getpriority(os.PRIO_PROCESS, 0) == before
    if sys.platform.startswith("linux"):
        assert seen["thread"] == min(before + up.PRELOAD_NICE, 19)
