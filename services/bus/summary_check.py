"""Is a ``/summary`` usable? Pure checks of its JSON document before anyone reads it.

``/summary`` ends the mission, and whoever reads it (``eis up`` writes summary.json and draws
summary.png, the bench scores it) indexes into it. A summary that is not JSON, or not of the
shape :func:`services.planner.summary.mission_summary` produces, must be refused with a
reason instead of crashing its reader. Only what readers use is checked; other keys pass.
"""

from __future__ import annotations

import json
import math
from typing import Any

ENTRY_KEYS = ("verified", "candidates", "rejected")  # lists of {class, position_m, ...}
TEXT_KEYS = ("scenario", "loss", "stop_reason")


def _number(value: Any) -> bool:
    """A finite int or float (not a bool, not json_safe's "nan" / "inf" strings)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _point(value: Any) -> bool:
    """At least (x, y) as finite numbers."""
    return isinstance(value, list) and len(value) >= 2 and all(_number(v) for v in value)


def _entries_problem(key: str, entries: Any) -> str | None:
    if not isinstance(entries, list):
        return f"{key} is not a list"
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or not _point(entry.get("position_m")):
            return f"{key}[{i}] has no position_m [x, y, ...] of finite numbers"
        if not isinstance(entry.get("class", ""), str):
            return f"{key}[{i}].class is not a string"
    return None


def _steps_problem(steps: Any) -> str | None:
    if not isinstance(steps, list):
        return "steps is not a list"
    for i, step in enumerate(steps):
        if not isinstance(step, dict):
            return f"steps[{i}] is not an object"
        target = step.get("target_m")
        if target and not _point(target):
            return f"steps[{i}].target_m is not [x, y] of finite numbers"
    return None


def validate_summary(obj: Any) -> str | None:
    """Why ``obj`` (a parsed summary document) is unusable; None if it is fine."""
    if not isinstance(obj, dict):
        return f"the summary is a JSON {type(obj).__name__}, not an object"
    if not _number(obj.get("total_time_s")):
        return f"total_time_s is {obj.get('total_time_s')!r}, not a finite number"
    area = obj.get("unknown_area_m2", "nan")
    if not (_number(area) or area in ("nan", "inf")):  # json_safe writes NaN as "nan"
        return f"unknown_area_m2 is {area!r}, not a number"
    for key in TEXT_KEYS:
        if not isinstance(obj.get(key, ""), str):
            return f"{key} is not a string"
    for key in ENTRY_KEYS:
        problem = _entries_problem(key, obj.get(key, []))
        if problem:
            return problem
    path = obj.get("path_m", [])
    if not isinstance(path, list) or not all(_point(p) and len(p) == 2 for p in path):
        return "path_m is not a list of [x, y] finite numbers"
    if not isinstance(obj.get("map", {}), dict):
        return "map is not an object"
    return _steps_problem(obj.get("steps", []))


def summary_json_problem(text: str) -> str | None:
    """Why the JSON text of a ``/summary`` (``Summary.json``) is unusable; None if fine."""
    try:
        obj = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        return f"not JSON: {exc}"
    return validate_summary(obj)
