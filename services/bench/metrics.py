"""Scoring one mission's summary.json against its scenario's truth (pure: no clock, no I/O).

Definitions (also in README.md, "Benchmarks on generated rooms"):

- correct verification: a ``summary["verified"]`` entry matched to a true object of the same
  class whose xy position is within :data:`MATCH_RADIUS_M` (0.3 m); pairs are matched
  closest-first, each true object and each entry at most once.
- ``verified``: correct verifications; ``missed``: true objects not matched
  (``true_objects - verified``).
- ``value``: sum of ``V_class`` (``scenario.classes[c].value``) of the matched true objects.
- ``loss_value``: ``L(total_time_s)`` with the project's loss
  (``services.planner.core.make_loss(loss, t_limit, scenario.planner.k_limit)``):
  0 (none), ``k_limit * (t - t_limit)^2`` past the deadline (soft), inf at or past it (hard).
- ``utility``: ``value - loss_value``; a run late under the hard loss (its summary arrives
  after the deadline: worthless) scores 0 and counts as an overshoot.
- ``overshoot_s``: ``max(0, total_time_s - t_limit)`` (reported under every loss).
- ghost: an unverified ``summary["candidates"]`` entry within one object size (the class's
  largest footprint side, ``max(size_m[:2])``) of a verified entry of its class, or a verified
  entry within one object size of an earlier verified entry of its class.
- false verification: a verified entry with no true object of its class within 0.3 m.
- A run that crashed or timed out scores value 0, utility 0, nothing verified, every true
  object missed; its times, loss and unknown area are empty (NaN).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from services.planner.core import make_loss
from sim.scenario import Scenario

MATCH_RADIUS_M = 0.3


def _xy(entry: Mapping[str, Any]) -> np.ndarray:
    return np.asarray(entry["position_m"][:2], dtype=float)


def class_size_m(scenario: Scenario, class_name: str) -> float:
    """One object size of a class: its largest footprint side (0 for an unknown class)."""
    prior = scenario.classes.get(class_name)
    return float(max(prior.size_m[:2])) if prior is not None else 0.0


def match_verified(
    verified: Sequence[Mapping[str, Any]], scenario: Scenario, radius_m: float = MATCH_RADIUS_M
) -> dict[int, str]:
    """{index of a verified entry: id of the true object it correctly verifies}.

    Same class, xy distance <= radius_m, closest pairs first, each side used at most once.
    """
    pairs = []
    for i, entry in enumerate(verified):
        for obj in scenario.objects:
            if obj.class_name != entry.get("class"):
                continue
            d_m = float(np.linalg.norm(_xy(entry) - np.asarray(obj.position_m, dtype=float)))
            if d_m <= radius_m:
                pairs.append((d_m, i, obj.id))
    matched: dict[int, str] = {}
    for _, i, obj_id in sorted(pairs):
        if i not in matched and obj_id not in matched.values():
            matched[i] = obj_id
    return matched


def false_verifications(
    verified: Sequence[Mapping[str, Any]], scenario: Scenario, radius_m: float = MATCH_RADIUS_M
) -> int:
    """Verified entries with no true object of their class within radius_m."""
    def near_truth(entry: Mapping[str, Any]) -> bool:
        return any(
            o.class_name == entry.get("class")
            and np.linalg.norm(_xy(entry) - np.asarray(o.position_m, dtype=float)) <= radius_m
            for o in scenario.objects
        )

    return sum(1 for e in verified if not near_truth(e))


def ghosts(summary: Mapping[str, Any], scenario: Scenario) -> int:
    """Candidates duplicating a verified entry, plus verified entries duplicating an earlier one.

    "Duplicating": same class, xy distance <= one object size of that class.
    """
    verified = list(summary.get("verified", []))

    def near(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
        if a.get("class") != b.get("class"):
            return False
        size_m = class_size_m(scenario, str(a.get("class")))
        return float(np.linalg.norm(_xy(a) - _xy(b))) <= size_m

    n = sum(1 for c in summary.get("candidates", []) if any(near(c, v) for v in verified))
    n += sum(1 for i, v in enumerate(verified) if any(near(v, w) for w in verified[:i]))
    return n


def loss_and_utility(
    value: float, total_time_s: float, loss: str, t_limit_s: float, k_limit: float
) -> tuple[float, float]:
    """(loss_value, utility) of a run: U = value - L(t), and 0 for a late hard-deadline run."""
    loss_value = make_loss(loss, t_limit_s, k_limit)(total_time_s)
    if math.isinf(loss_value):
        return loss_value, 0.0
    return loss_value, value - loss_value


def is_overshoot(loss: str, loss_value: float) -> bool:
    """Whether a run is late under the hard loss (L3 is infinite at or past t_limit)."""
    return loss == "hard" and math.isinf(loss_value)


def score_summary(
    summary: Mapping[str, Any], scenario: Scenario, loss: str, t_limit_s: float
) -> dict[str, Any]:
    """The scoring columns of results.csv for one finished mission."""
    verified = list(summary.get("verified", []))
    matched = match_verified(verified, scenario)
    by_id = {o.id: o for o in scenario.objects}
    value = float(sum(scenario.classes[by_id[i].class_name].value for i in matched.values()))
    total_time_s = float(summary["total_time_s"])
    loss_value, utility = loss_and_utility(
        value, total_time_s, loss, t_limit_s, scenario.planner.k_limit
    )
    return {
        "total_time_s": total_time_s,
        "overshoot_s": max(0.0, total_time_s - t_limit_s),
        "value": value,
        "loss_value": loss_value,
        "utility": utility,
        "true_objects": len(scenario.objects),
        "verified": len(matched),
        "missed": len(scenario.objects) - len(matched),
        "ghosts": ghosts(summary, scenario),
        "false_verifications": false_verifications(verified, scenario),
        "unknown_area_m2": float(summary.get("unknown_area_m2", math.nan)),
        "stop_reason": str(summary.get("stop_reason", "")),
    }


def failed_scores(scenario: Scenario) -> dict[str, Any]:
    """The scoring columns of a crashed or timed-out run: nothing delivered, value/U 0."""
    n = len(scenario.objects)
    return {
        "total_time_s": math.nan, "overshoot_s": math.nan, "value": 0.0,
        "loss_value": math.nan, "utility": 0.0, "true_objects": n, "verified": 0,
        "missed": n, "ghosts": 0, "false_verifications": 0, "unknown_area_m2": math.nan,
        "stop_reason": "",
    }
