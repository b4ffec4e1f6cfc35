"""Scoring of hand-made summaries against paper_fig10's truth (services.bench.metrics).

Truth: A (100) at (3.9, 0.7), B (50) at (2.8, 4.9), C (10) at (4.8, 0.8); boxes 0.4 m
(A, B) and 0.35 m (C).
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from services.bench import metrics, report
from sim.scenario import load_scenario

SCENARIO = load_scenario("paper_fig10")
A, B, C = (3.9, 0.7), (2.8, 4.9), (4.8, 0.8)


def entry(cls: str, xy: tuple[float, float], dx_m: float = 0.0, dy_m: float = 0.0
          ) -> dict[str, Any]:
    """A summary entry of class cls at xy + (dx, dy)."""
    return {"class": cls, "position_m": [xy[0] + dx_m, xy[1] + dy_m, 0.9]}


def summary(verified: list[dict], candidates: list[dict] | None = None,
            total_time_s: float = 50.0) -> dict[str, Any]:
    """A minimal summary.json document."""
    return {"verified": verified, "candidates": candidates or [], "total_time_s": total_time_s,
            "unknown_area_m2": 1.25, "stop_reason": "done"}


def score(doc: dict[str, Any], loss: str = "none", t_limit_s: float = 60.0) -> dict[str, Any]:
    return metrics.score_summary(doc, SCENARIO, loss, t_limit_s)


def test_all_three_verified() -> None:
    s = score(summary([entry("A", A, 0.05), entry("B", B, 0, -0.1), entry("C", C)]))
    assert (s["value"], s["utility"], s["loss_value"]) == (160.0, 160.0, 0.0)
    assert (s["true_objects"], s["verified"], s["missed"]) == (3, 3, 0)
    assert (s["ghosts"], s["false_verifications"]) == (0, 0)
    assert s["unknown_area_m2"] == 1.25 and s["stop_reason"] == "done"


def test_match_radius_and_class() -> None:
    s = score(summary([entry("A", A, 0.29), entry("B", B, 0.31), entry("B", C)]))
    assert s["verified"] == 1 and s["value"] == 100.0 and s["missed"] == 2
    # B 0.31 m off its object and a B on C's table: no true B within 0.3 m
    assert s["false_verifications"] == 2


def test_each_true_object_once_closest_first() -> None:
    verified = [entry("A", A, 0.25), entry("A", A, 0.05)]
    assert metrics.match_verified(verified, SCENARIO) == {1: "A"}
    s = score(summary(verified))
    assert (s["verified"], s["value"]) == (1, 100.0)
    # the second entry duplicates the first (0.2 m < 0.4 m): a ghost, not a false verification
    assert (s["ghosts"], s["false_verifications"]) == (1, 0)


def test_ghost_candidates() -> None:
    candidates = [
        entry("B", B, 0.39),  # within one B size of the verified B: ghost
        entry("B", B, 0.45),  # farther: a real (if wrong) candidate
        entry("A", B, 0.1),  # other class: not a ghost of B
        entry("C", C, 0.34),  # C's size is 0.35 m: ghost
        entry("C", C, 0.0, 0.36),
    ]
    s = score(summary([entry("B", B), entry("C", C)], candidates))
    assert s["ghosts"] == 2
    assert metrics.class_size_m(SCENARIO, "C") == pytest.approx(0.35)


def test_verified_ghosts_far_apart_are_not() -> None:
    # two verified A entries 0.5 m apart (> 0.4 m): no ghost; the far one is false
    s = score(summary([entry("A", A), entry("A", A, 0.5)]))
    assert (s["ghosts"], s["false_verifications"], s["verified"]) == (0, 1, 1)


def test_hard_deadline_overshoot_scores_zero() -> None:
    doc = summary([entry("A", A), entry("B", B)], total_time_s=61.5)
    s = score(doc, "hard")
    assert math.isinf(s["loss_value"]) and s["utility"] == 0.0 and s["value"] == 150.0
    assert s["overshoot_s"] == pytest.approx(1.5)
    assert metrics.is_overshoot("hard", s["loss_value"])
    on_time = score(summary([entry("A", A)], total_time_s=59.9), "hard")
    assert on_time["utility"] == 100.0 and on_time["overshoot_s"] == 0.0
    assert not metrics.is_overshoot("hard", on_time["loss_value"])
    # the same late run under no deadline keeps its value
    assert score(doc, "none")["utility"] == 150.0


def test_soft_loss_is_quadratic_past_the_limit() -> None:
    k = SCENARIO.planner.k_limit
    s = score(summary([entry("A", A)], total_time_s=70.0), "soft")
    assert s["loss_value"] == pytest.approx(k * 10.0**2)
    assert s["utility"] == pytest.approx(100.0 - k * 100.0)  # may be negative
    assert s["overshoot_s"] == pytest.approx(10.0)
    assert score(summary([entry("A", A)], total_time_s=59.0), "soft")["loss_value"] == 0.0


def test_failed_run_scores() -> None:
    f = metrics.failed_scores(SCENARIO)
    assert (f["value"], f["utility"], f["verified"], f["missed"]) == (0.0, 0.0, 0, 3)
    assert math.isnan(f["total_time_s"])


def _row(room: str, planner: str, utility: float, status: str = "ok",
         loss_value: float = 0.0) -> dict[str, Any]:
    return {"room": room, "planner": planner, "loss": "hard", "utility": utility,
            "loss_value": loss_value, "overshoot_s": 2.0 if math.isinf(loss_value) else 0.0,
            "status": status, "verified": 1, "true_objects": 3, "missed": 2, "ghosts": 0,
            "false_verifications": 0, "unknown_area_m2": 1.0, "sim_per_wall": 2.0}


def test_percent_of_oracle_is_a_ratio_of_means_and_table_counts() -> None:
    rows = [_row("r1", "oracle", 100.0), _row("r2", "oracle", 300.0),
            _row("r1", "eis", 100.0), _row("r2", "eis", 0.0, loss_value=math.inf),
            _row("r1", "greedy", 0.0, status="crashed"), _row("r2", "greedy", 150.0)]
    assert report.percent_of_oracle(rows, "eis", "hard") == pytest.approx(25.0)
    assert report.percent_of_oracle(rows, "greedy", "hard") == pytest.approx(37.5)
    by = {t["planner"]: t for t in report.table(rows)}
    assert (by["eis"]["overshoots"], by["eis"]["max_overshoot_s"]) == (1, 2.0)
    assert (by["greedy"]["crashes"], by["greedy"]["mean_U"]) == (1, 75.0)
    assert "eis" in report.format_table(report.table(rows))
