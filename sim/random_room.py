"""Seeded random rooms for benchmarks: a valid Scenario from a numpy Generator.

A rectangular room (5-9 m x 4-7 m) with a door in the middle third of its left wall and the
start/goal just inside it, 0-2 partitions attached to the far or side walls, one table per
box, the boxes on the tables. The draw is repeated (from the same Generator, so still
deterministic) until :func:`sim.scenario.parse_scenario` accepts the layout and every box can
be approached: a free cell of the robot-inflated floor grid, connected to the start, within
:data:`APPROACH_M` of it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import ndimage

from sim import geometry as geo
from sim.scenario import Scenario, ScenarioError, parse_scenario

PAPER_CLASSES: dict[str, dict[str, Any]] = {
    "A": {"value": 100.0, "expected_number": 1.0, "size_m": [0.4, 0.4, 0.4]},
    "B": {"value": 50.0, "expected_number": 2.0, "size_m": [0.4, 0.4, 0.4]},
    "C": {"value": 10.0, "expected_number": 1.0, "size_m": [0.35, 0.35, 0.35]},
}
"""Table I of the paper (values, expected numbers) with the simulator's box sizes."""

TABLE_SIZE_M = (0.6, 0.6, 0.7)
APPROACH_M = 1.5
MAX_TRIES = 200


def _rand_table_xy(rng: np.random.Generator, w: float, h: float) -> tuple[float, float]:
    return (float(rng.uniform(0.8, w - 0.6)), float(rng.uniform(0.6, h - 0.6)))


def _draw(rng: np.random.Generator, name: str, n_objects: int, n_distractors: int,
          classes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    w = float(np.round(rng.uniform(5.0, 9.0), 2))
    h = float(np.round(rng.uniform(4.0, 7.0), 2))
    door_y = float(np.round(rng.uniform(h / 3.0, 2.0 * h / 3.0), 2))
    start = [0.5, door_y]
    walls = []
    for _ in range(int(rng.integers(0, 3))):
        length = float(rng.uniform(1.0, min(2.5, h / 2.0)))
        if rng.random() < 0.5:  # from the bottom or top wall, vertical
            x = float(rng.uniform(2.0, w - 1.0))
            y0, y1 = (0.0, length) if rng.random() < 0.5 else (h, h - length)
            walls.append({"from_m": [x, y0], "to_m": [x, y1]})
        else:  # from the far wall, horizontal
            y = float(rng.uniform(1.0, h - 1.0))
            walls.append({"from_m": [w, y], "to_m": [w - length, y]})
    names = list(classes)
    objects, distractors, furniture = [], [], []
    placed: list[tuple[float, float]] = []

    def place() -> tuple[float, float]:
        for _ in range(50):
            xy = _rand_table_xy(rng, w, h)
            far_from_tables = all(np.hypot(xy[0] - a, xy[1] - b) > 1.4 for a, b in placed)
            far_from_start = np.hypot(xy[0] - start[0], xy[1] - start[1]) > 1.5
            if far_from_tables and far_from_start:
                placed.append(xy)
                return xy
        raise ScenarioError("random room: no room for another table")

    for k in range(n_objects):
        xy = place()
        furniture.append({"kind": "table", "center_m": list(xy), "size_m": list(TABLE_SIZE_M)})
        objects.append({"id": f"obj{k}", "class": names[k % len(names)], "position_m": list(xy),
                        "z_m": TABLE_SIZE_M[2], "yaw_rad": float(rng.uniform(-np.pi, np.pi))})
    for k in range(n_distractors):
        xy = place()
        furniture.append({"kind": "table", "center_m": list(xy), "size_m": list(TABLE_SIZE_M)})
        distractors.append({"id": f"dis{k}", "colour_of": names[k % len(names)],
                            "texture_seed": int(rng.integers(1, 1_000_000)),
                            "position_m": list(xy), "z_m": TABLE_SIZE_M[2],
                            "yaw_rad": float(rng.uniform(-np.pi, np.pi))})
    return {
        "name": name,
        "description": f"random room {w} x {h} m",
        "seed": int(rng.integers(0, 2**31 - 1)),
        "room": {"outline_m": [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]],
                 "door": {"center_m": [0.0, door_y], "width_m": 1.0}},
        "walls": walls,
        "furniture": furniture,
        "objects": objects,
        "distractors": distractors,
        "robot": {"start_m": start, "start_yaw_rad": 0.0},
        "prior": {"classes": classes},
    }


def free_space(scenario: Scenario, resolution_m: float = 0.05, inflate_m: float | None = None
               ) -> tuple[np.ndarray, tuple[float, float]]:
    """Boolean grid of cells where the robot's centre may stand (row = y, col = x).

    Cells inside the outline, farther than ``inflate_m`` (default the robot radius) from any
    wall, furniture footprint or box. Returns (grid, origin_m of cell (0, 0)'s corner).
    """
    r = scenario.robot.radius_m if inflate_m is None else inflate_m
    outline = np.asarray(scenario.room.outline_m, dtype=float)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    cols = int(np.ceil((hi[0] - lo[0]) / resolution_m))
    rows = int(np.ceil((hi[1] - lo[1]) / resolution_m))
    xs = lo[0] + (np.arange(cols) + 0.5) * resolution_m
    ys = lo[1] + (np.arange(rows) + 0.5) * resolution_m
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    blocked = ~geo.points_in_polygon(pts, scenario.room.outline_m)
    for wall in scenario.wall_segments():
        corners = _wall_corners(wall.from_m, wall.to_m, wall.thickness_m)
        blocked |= geo.points_in_polygon(pts, corners)
    for f in scenario.furniture:
        blocked |= geo.points_in_polygon(pts, [tuple(c) for c in
                                               geo.rect_corners(f.center_m, f.size_m[:2],
                                                                f.yaw_rad)])
    grid_blocked = blocked.reshape(rows, cols)
    dist_px = ndimage.distance_transform_edt(~grid_blocked)
    return dist_px * resolution_m > r, (float(lo[0]), float(lo[1]))


def _wall_corners(a: tuple[float, float], b: tuple[float, float], t: float) -> list:
    a_, b_ = np.asarray(a), np.asarray(b)
    centre = (a_ + b_) / 2.0
    length = float(np.linalg.norm(b_ - a_))
    yaw = float(np.arctan2(b_[1] - a_[1], b_[0] - a_[0]))
    return [tuple(c) for c in geo.rect_corners((centre[0], centre[1]), (length, t), yaw)]


def approach_problems(scenario: Scenario, resolution_m: float = 0.05) -> list[str]:
    """Boxes with no free cell connected to the start within APPROACH_M (empty = fine)."""
    free, origin = free_space(scenario, resolution_m)
    labels, _ = ndimage.label(free)
    sx, sy = scenario.robot.start_m
    si = int((sy - origin[1]) / resolution_m)
    sj = int((sx - origin[0]) / resolution_m)
    if not (0 <= si < free.shape[0] and 0 <= sj < free.shape[1]) or labels[si, sj] == 0:
        return ["start is not free"]
    reach = labels == labels[si, sj]
    ii, jj = np.nonzero(reach)
    cx = origin[0] + (jj + 0.5) * resolution_m
    cy = origin[1] + (ii + 0.5) * resolution_m
    out = []
    for o in list(scenario.objects) + list(scenario.distractors):
        d = np.hypot(cx - o.position_m[0], cy - o.position_m[1])
        if d.size == 0 or d.min() > APPROACH_M:
            out.append(f"{o.id} cannot be approached")
    return out


def random_scenario(
    rng: np.random.Generator,
    *,
    name: str = "random",
    n_objects: int = 3,
    n_distractors: int = 0,
    classes: dict[str, dict[str, Any]] | None = None,
) -> Scenario:
    """A valid random scenario drawn from rng (deterministic for a given Generator state)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    if n_objects < 0 or n_distractors < 0 or n_objects + n_distractors > 12:
        raise ValueError("need 0 <= n_objects + n_distractors <= 12")
    cls = dict(PAPER_CLASSES if classes is None else classes)
    last = ""
    for _ in range(MAX_TRIES):
        try:
            s = parse_scenario(_draw(rng, name, n_objects, n_distractors, cls))
        except ScenarioError as exc:
            last = str(exc)
            continue
        problems = approach_problems(s)
        if not problems:
            return s
        last = "; ".join(problems)
    raise ScenarioError(f"random room: no valid layout in {MAX_TRIES} draws (last: {last})")
