"""The environment information summary (the mission's result) as a JSON-ready document.

Keys: ``verified`` (class, position, orientation), ``candidates`` (left unverified),
``map`` (filled with the map file by the launcher; here the topic and resolution),
``unknown_area_m2``, ``unlooked_area_m2`` (mapped, never in a camera image),
``total_time_s``, ``plans`` (every plan with V, L, U), ``stop_reason``,
plus ``steps`` (every executed action, in order) and ``path_m`` (the robot's path).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from services.planner.core.plan import json_safe

ORIENTATION_BIN_DEG = 45.0


def _candidate_entry(c: Any) -> dict[str, Any]:
    belief = np.asarray(c.orientation_belief, dtype=float)
    best = int(np.argmax(belief)) if belief.sum() > 0 else -1
    return {
        "id": c.id, "class": c.class_name,
        "position_m": [float(c.position.x), float(c.position.y), float(c.position.z)],
        "orientation_deg": best * ORIENTATION_BIN_DEG if best >= 0 else None,
        "orientation_belief": belief.round(4).tolist(),
        "inliers_history": [int(v) for v in c.inliers_history],
        "p_real": round(float(c.p_real), 4),
        "state": ("candidate", "verified", "rejected")[min(int(c.state), 2)],
    }


def mission_summary(executive: Any) -> dict[str, Any]:
    """The summary of a finished mission run by ``executive`` (an Executive)."""
    world = executive.world
    cands = world.candidates.candidates if world.candidates is not None else []
    verified = [_candidate_entry(c) for c in cands if c.state == 1]
    open_ = [_candidate_entry(c) for c in cands if c.state == 0]
    grid = world.grid
    return json_safe({
        "scenario": executive.mission.scenario,
        "loss": executive.mission.loss_name,
        "verified": verified,
        "candidates": open_,
        "rejected": [_candidate_entry(c) for c in cands if c.state == 2],
        "map": {"topic": "/map",
                "resolution_m": float(grid.info.resolution) if grid is not None else math.nan},
        "unknown_area_m2": float(world.regions.unknown_area_m2) if world.regions else math.nan,
        "unlooked_area_m2": world.unlooked()[1],  # mapped, never looked at by the camera
        "total_time_s": executive._elapsed_s(),
        "plans": executive.plans,
        "steps": executive.steps_done,
        "path_m": executive.path_m,
        "stop_reason": executive.finishing,
        "excluded": sorted(executive.excluded),
    })
