"""Bounds on every input value that drives time or memory, shared by the services.

A message on the bus may come from anyone (or from a bug), so a service checks what a value
would cost before acting on it. The bounds are declared here once, so that the bound one
service relies on (the stamp bound of mapper and perception) follows from what another
enforces (the action bounds of robot_io):

- robot_io refuses a command whose planning charge, path or pan list exceeds these bounds,
  and fails an action still running after :data:`MAX_ACTION_S` of robot time;
- so every action ends within :data:`MAX_COMMAND_S` of robot time after it was accepted,
  and a genuine ``/robot/status`` is never further ahead of the newest sensor stamp a consumer
  has seen than :data:`MAX_STAMP_AHEAD_NS` (see there);
- payloads are bounded per message type before they are decoded (:func:`max_payload_bytes`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# --- robot_io: what one command may ask for --------------------------------------------
MAX_PLANNING_CHARGE_S = 30.0  # lockstep planner charges 0.5 s per cycle; realtime 0
MAX_PATH_POINTS = 1000  # planner paths are simplified polylines (tens of points)
MAX_PATH_LENGTH_M = 500.0  # generated rooms are at most 30 x 30 m
MAX_PANS = 32  # look_around / observe / verify headings (the planner sends a handful)
MAX_ACTION_S = 1800.0  # robot time an action may run (charge excluded) before it is failed
MAX_COMMAND_S = MAX_PLANNING_CHARGE_S + MAX_ACTION_S  # accepted -> terminal status

# --- stamps ------------------------------------------------------------------------------
# A consumer (mapper, perception) has processed the sensors up to the end of the previous
# action before the planner sends the next one, and robot_io's sensors run throughout every
# action. So the terminal status of an action is at most MAX_COMMAND_S ahead of the newest
# sensor stamp seen; twice that also covers the sensors of the previous action still being
# in flight when its status arrived (topics overtake each other on Zenoh).
MAX_STAMP_AHEAD_NS = round(2 * MAX_COMMAND_S * 1e9)

# --- payloads ----------------------------------------------------------------------------
MIB = 1024 * 1024
SMALL_PAYLOAD_BYTES = 1 * MIB  # scans (1081 beams: 9 KB), statuses, plans, markers, tf...
# the large types: a 1920 x 1080 32FC1 depth image is 8 MB, a 200 x 200 m map at 5 cm 16 MB
LARGE_PAYLOAD_BYTES: dict[str, int] = {
    "sensor_msgs/msg/Image": 16 * MIB,
    "sensor_msgs/msg/CompressedImage": 16 * MIB,
    "nav_msgs/msg/OccupancyGrid": 16 * MIB,
    "eis_msgs/msg/Summary": 4 * MIB,  # every plan and step of a mission as JSON
}

# --- maps --------------------------------------------------------------------------------
MIN_RESOLUTION_M = 1e-3
MAX_RESOLUTION_M = 10.0


def max_payload_bytes(type_name: str) -> int:
    """The largest CDR payload accepted for a message of ``type_name``."""
    return LARGE_PAYLOAD_BYTES.get(type_name, SMALL_PAYLOAD_BYTES)


def grid_problem(grid: Any) -> str | None:
    """Why a ``nav_msgs/OccupancyGrid`` is unusable (None if it is fine).

    Its width x height must match its data, its resolution and origin be sensible, and its
    cells be -1 (unknown) or 0..100 (REP: occupancy probability in percent).
    """
    info = grid.info
    width, height, n = int(info.width), int(info.height), len(grid.data)
    if width <= 0 or height <= 0 or width * height != n:
        return f"{width} x {height} cells but {n} data values"
    res = float(info.resolution)
    if not (math.isfinite(res) and MIN_RESOLUTION_M <= res <= MAX_RESOLUTION_M):
        return f"resolution {res} m is not within [{MIN_RESOLUTION_M}, {MAX_RESOLUTION_M}]"
    origin = (float(info.origin.position.x), float(info.origin.position.y))
    if not all(math.isfinite(v) for v in origin):
        return f"origin {origin} is not finite"
    data = np.asarray(grid.data)
    if np.any((data < -1) | (data > 100)):
        return "cells outside -1 (unknown) and 0..100"
    return None


def stamp_ahead_problem(stamp_ns: int, newest_ns: int | None) -> str | None:
    """Why ``stamp_ns`` is implausibly far ahead of the newest sensor stamp a node has seen
    (:data:`MAX_STAMP_AHEAD_NS`); None if it is not, or if nothing has been seen yet."""
    if newest_ns is None or stamp_ns - newest_ns <= MAX_STAMP_AHEAD_NS:
        return None
    return (f"stamp {stamp_ns / 1e9:.3f} s is {(stamp_ns - newest_ns) / 1e9:.0f} s ahead of the "
            f"newest sensor stamp (at most {MAX_STAMP_AHEAD_NS / 1e9:g} s)")
