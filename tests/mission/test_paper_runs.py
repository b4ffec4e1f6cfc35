"""The paper's real-robot runs (Sec. V-B, Figs. 11-13) in simulation, t_limit = 60 s.

| loss | must end with |
|---|---|
| L1 | complete free-space map; A, B and C verified |
| L2 | complete map; A and C verified; B still a candidate |
| L3 | complete map; no verification; three candidates; total time <= 60 s |

and the first plan's group values are Table III's: A & C 110, B 50, unknown region 950.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.mission.conftest import T_LIMIT_S

COMPLETE_MAP_M2 = 0.5  # unknown area left inside the room: shadows of legs and boxes only
PAPER_TIMES_S = {"none": 150.0, "soft": 102.0, "hard": 67.0}


def _classes(entries: list[dict]) -> list[str]:
    return sorted(e["class"] for e in entries)


def test_first_plan_values_are_table_iii(missions: dict[str, tuple[Path, dict]]) -> None:
    for loss, (_, summary) in missions.items():
        values = summary["plans"][0]["group_values"]
        by_kind = {}
        for gid, value in values.items():
            if gid.startswith("region:"):
                by_kind["region"] = value
            else:
                members = sorted(m.split("-")[0] for m in gid.split(":", 1)[1].split("+"))
                by_kind["+".join(members)] = value
        assert by_kind == pytest.approx({"A+C": 110.0, "B": 50.0, "region": 950.0}), loss


def test_no_deadline_verifies_everything(missions: dict[str, tuple[Path, dict]]) -> None:
    summary = missions["none"][1]
    assert _classes(summary["verified"]) == ["A", "B", "C"]
    assert summary["candidates"] == []
    assert summary["unknown_area_m2"] <= COMPLETE_MAP_M2


def test_soft_deadline_leaves_b_a_candidate(missions: dict[str, tuple[Path, dict]]) -> None:
    summary = missions["soft"][1]
    assert _classes(summary["verified"]) == ["A", "C"]
    assert _classes(summary["candidates"]) == ["B"]
    assert summary["unknown_area_m2"] <= COMPLETE_MAP_M2


def test_hard_deadline_only_maps(missions: dict[str, tuple[Path, dict]]) -> None:
    summary = missions["hard"][1]
    assert summary["verified"] == []
    assert _classes(summary["candidates"]) == ["A", "B", "C"]
    assert summary["unknown_area_m2"] <= COMPLETE_MAP_M2
    assert summary["total_time_s"] <= T_LIMIT_S


def test_summary_files_and_times(missions: dict[str, tuple[Path, dict]]) -> None:
    for loss, (out, summary) in missions.items():
        for name in ("recording.mcap", "summary.json", "summary.png", "map.yaml", "map.pgm"):
            assert (out / name).stat().st_size > 0, (loss, name)
        for key in ("verified", "candidates", "map", "unknown_area_m2", "total_time_s",
                    "plans", "stop_reason"):
            assert key in summary, (loss, key)
        assert summary["map"]["resolution_m"] == pytest.approx(0.05)
        print(f"{loss}: sim time {summary['total_time_s']:.1f} s "
              f"(paper {PAPER_TIMES_S[loss]:.0f} s), stop: {summary['stop_reason']}")
