"""Generated rooms: a valid, approachable Scenario from a seed (benchmarks, ``eis scenario``).

:func:`generate_room` (seed -> Scenario) draws what real rooms have: a rectangular room of
4-10 m a side with a door in the middle third of its left wall and the start just inside it
(facing +x); 0-3 *partition features*, each a straight partition from the bottom, top or far
wall or a closet (a corner walled off by two walls, one with a 1.0 m doorway, like
paper_fig10's closet); 3-6 target objects of the paper's classes A, B, C (each class once,
then any class again, so a class may occur several times) and 0-3 distractors (colour of a
class, other texture). A box stands on a 0.6 x 0.6 x 0.7 m table (z 0.7) or on the floor
(z 0), anywhere: in a closet, or outside the start look-around's view (beyond
:data:`START_VIEW_HALF_RAD` of the start yaw, e.g. along the door wall behind the robot).
Prior: Table I's values; ``expected_number`` of a class = the number of its objects placed
(the robot's prior is exactly right about counts, wrong about nothing else it is told).

Every room uses ONE humanoid profile, :data:`HUMANOID`, derived (not tuned; paper_fig10's
values were tuned to reproduce Figs. 11-13, see its header) as follows:

- ``v_robot_m_s`` 0.4, ``yaw_rate_rad_s`` 0.8: a walking humanoid's pace and in-place turn.
- ``radius_m`` 0.3: the robot footprint used by every shipped scenario.
- ``t_map_s`` 2.0: an observe is 3 head pans (executive ``OBSERVE_PAN_RAD``) x 0.5 s capture
  dwell (``robot.capture_s``) + ~0.4 rad turn to face the region at 0.8 rad/s.
- ``t_verify_s`` 1.0: the backend dwells ``t_verify_s`` per verify pan, then takes one image;
  1.0 s = observe's 0.5 s capture + 0.5 s for the in-place turn to face the group, which the
  executive's estimate (t_verify x pans) has no other term for.
- ``max_recognisable_range_m`` 2.5: FACTS.md, P(recognised) ~1.0 to 2 m, 0.83 at 2.5 m, 0.58
  at 3 m: the farthest range where recognition is still likely.
- ``inlier_threshold`` 12: FACTS.md (wrong-object inliers p99 10, max 13).
- ``t_limit_s`` 60: the paper's deadline (Sec. V-B2/3).
- ``k_limit`` = V_max / (t_limit / 6)^2: overshooting the soft deadline by t_limit/6 costs the
  most valuable class's value (100 / 10^2 = 1.0 for Table I).
- ``k_area`` = sum_j n_j V_j / room area, per room: mapping the whole room is worth as much as
  the objects expected in it (eq. (9)'s two terms equal for the whole room).

Each draw is repeated (from the same Generator, so still deterministic) until
:func:`sim.scenario.parse_scenario` accepts it, every box can be approached
(:func:`approach_problems`) and no part of the floor is sealed off from the start
(:func:`sealed_area_m2`). :func:`random_scenario` (a Generator instead of a seed) is the older
entry point and draws from the same generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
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
PAPER_CATALOG_DIR = "catalog/paper"
"""The paper catalog's images (``sim.textures.write_catalog``), relative to `sim/scenarios/`:
every generated room's mission names them."""


@dataclass(frozen=True)
class HumanoidProfile:
    """The robot's motion limits and the planner parameters of every generated room."""

    v_robot_m_s: float
    yaw_rate_rad_s: float
    radius_m: float
    t_verify_s: float
    t_map_s: float
    t_limit_s: float
    max_recognisable_range_m: float
    inlier_threshold: int
    limit_fraction: float  # k_limit: overshooting by t_limit * this costs V_max

    def k_limit(self, classes: dict[str, dict[str, Any]]) -> float:
        """Soft-deadline constant: k (t_limit * limit_fraction)^2 = the largest class value."""
        v_max = max(float(c["value"]) for c in classes.values())
        return v_max / (self.t_limit_s * self.limit_fraction) ** 2

    @staticmethod
    def k_area(classes: dict[str, dict[str, Any]], area_m2: float) -> float:
        """Eq. (9)'s constant: the whole room's area is worth the expected object value."""
        expected = sum(float(c["expected_number"]) * float(c["value"]) for c in classes.values())
        return round(expected / area_m2, 4)


HUMANOID = HumanoidProfile(
    # A walking humanoid's pace: ~0.4 m/s (the paper's robot averaged 0.2-0.3 m/s *including*
    # dwells, 150 s for its L1 run; paper_fig10's 0.62 is tuned, see its header).
    v_robot_m_s=0.4,
    # In-place turn of a walking humanoid, ~0.8 rad/s (a quarter turn in ~2 s).
    yaw_rate_rad_s=0.8,
    # Footprint radius for path inflation, as in every shipped scenario.
    radius_m=0.3,
    # Backend: per verify pan a dwell of t_verify_s, then one image. 1.0 s = observe's 0.5 s
    # capture (robot.capture_s) + 0.5 s, the turn to face the group (~0.4 rad at 0.8 rad/s).
    t_verify_s=1.0,
    # Observe: 3 head pans (executive OBSERVE_PAN_RAD) x 0.5 s capture (robot.capture_s)
    # = 1.5 s, + ~0.4 rad turn to face the region at 0.8 rad/s = 0.5 s.
    t_map_s=2.0,
    # The paper's deadline (Sec. V-B2/3).
    t_limit_s=60.0,
    # FACTS.md: P(recognised) ~1.0 to 2 m, 0.83 at 2.5 m, 0.58 at 3 m: 2.5 m is the farthest
    # range at which recognition is still likely.
    max_recognisable_range_m=2.5,
    # FACTS.md: wrong-object RANSAC inliers p99 10, max 13; true objects >= 12 to ~2.5-3 m.
    inlier_threshold=12,
    # k_limit: overshooting the soft deadline by t_limit/6 (10 s) costs the top class's value.
    limit_fraction=1.0 / 6.0,
)

TABLE_SIZE_M = (0.6, 0.6, 0.7)
APPROACH_M = 1.5  # a box needs a reachable free cell within this distance
FLOOR_VIEW_MIN_M = 0.8  # ... and a floor box one at least this far (the camera looks down)
SIZE_RANGE_M = (4.0, 10.0)  # drawn room sides
OBJECTS_RANGE = (3, 6)  # drawn counts, inclusive
DISTRACTORS_RANGE = (0, 3)
PARTITIONS_RANGE = (0, 3)
MAX_ITEMS = 12
MAX_PARTITIONS = 4
DOOR_WIDTH_M = 1.0
WALL_T_M = 0.1
ITEM_SPACING_M = 1.2  # between box / table centres
START_CLEAR_M = 1.2  # between the start and any box / table centre
START_VIEW_HALF_RAD = 0.6 + math.radians(30.0)
"""Half-width of the start look-around's view: pans +-0.6 rad (executive LOOK_AROUND_PAN_RAD)
plus half the camera's 60 deg horizontal FOV (~64 deg)."""
HIDDEN_MIN_RAD = START_VIEW_HALF_RAD + math.radians(6.0)
P_CLOSET, P_FLOOR, P_IN_CLOSET, P_HIDDEN = 0.5, 0.4, 0.3, 0.2
CAMERA_WALKING_HZ = 0.5
"""Frames while walking: paper_fig10's choice (half the rendering of 1 Hz, outcomes unchanged
when checked at 0, 0.5 and 1 Hz); every look-around, observe and verify still captures."""
MAX_TRIES = 200
SEALED_MAX_M2 = 0.5  # free floor not connected to the start, tolerated (corner pockets)
RESOLUTION_M = 0.05


# ----------------------------------------------------------------------------------------
# public entry points


def generate_room(
    seed: int,
    *,
    n_objects: int | None = None,
    n_distractors: int | None = None,
    n_partitions: int | None = None,
    size_m: tuple[float, float] | None = None,
    name: str | None = None,
) -> Scenario:
    """A valid generated room for ``seed`` (same seed and arguments -> same Scenario).

    ``None`` arguments are drawn from the seed: 3-6 objects, 0-3 distractors, 0-3 partition
    features (partitions or closets), sides 4-10 m. ScenarioError if no valid layout is found
    in MAX_TRIES draws (e.g. too many boxes for a small room); ValueError on bad arguments.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    n_obj = _count(rng, n_objects, OBJECTS_RANGE, "n_objects")
    n_dis = _count(rng, n_distractors, DISTRACTORS_RANGE, "n_distractors")
    n_par = _count(rng, n_partitions, PARTITIONS_RANGE, "n_partitions")
    return _generate(rng, name or f"room_s{int(seed)}", int(seed), n_obj, n_dis, n_par,
                     _check_size(size_m), PAPER_CLASSES, f"generate_room(seed={int(seed)})")


def random_scenario(
    rng: np.random.Generator,
    *,
    name: str = "random",
    n_objects: int = 3,
    n_distractors: int = 0,
    classes: dict[str, dict[str, Any]] | None = None,
) -> Scenario:
    """A valid generated room drawn from rng (deterministic for a given Generator state).

    As :func:`generate_room` with 0-2 partition features; ``classes`` (default Table I)
    gives values and sizes, expected numbers become the counts placed.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    if n_objects < 0 or n_distractors < 0 or n_objects + n_distractors > MAX_ITEMS:
        raise ValueError(f"need 0 <= n_objects + n_distractors <= {MAX_ITEMS}")
    n_par = int(rng.integers(0, 3))
    seed = int(rng.integers(0, 2**31 - 1))
    return _generate(rng, name, seed, n_objects, n_distractors, n_par, None,
                     dict(PAPER_CLASSES if classes is None else classes), "random_scenario")


def _count(rng: np.random.Generator, value: int | None, bounds: tuple[int, int],
           what: str) -> int:
    """The requested count (checked) or one drawn from bounds (inclusive)."""
    if value is None:
        return int(rng.integers(bounds[0], bounds[1] + 1))
    limit = MAX_PARTITIONS if what == "n_partitions" else MAX_ITEMS
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
            0 <= value <= limit):
        raise ValueError(f"{what} must be an integer in 0..{limit}, got {value!r}")
    return int(value)


def _check_size(size_m: tuple[float, float] | None) -> tuple[float, float] | None:
    if size_m is None:
        return None
    w, h = (float(v) for v in size_m)
    if not (math.isfinite(w) and math.isfinite(h) and 3.0 <= w <= 30.0 and 3.0 <= h <= 30.0):
        raise ValueError(f"size_m sides must be 3..30 m, got {size_m!r}")
    return (w, h)


def _generate(rng: np.random.Generator, name: str, seed: int, n_obj: int, n_dis: int,
              n_par: int, size_m: tuple[float, float] | None,
              classes: dict[str, dict[str, Any]], origin: str) -> Scenario:
    """The draw loop: redraw until the layout parses and passes the generator's checks."""
    if n_obj + n_dis > MAX_ITEMS:
        raise ValueError(f"need n_objects + n_distractors <= {MAX_ITEMS}")
    last = ""
    for _ in range(MAX_TRIES):
        try:
            s = parse_scenario(_draw(rng, name, seed, n_obj, n_dis, n_par, size_m, classes,
                                     origin))
        except ScenarioError as exc:
            last = str(exc)
            continue
        problems = _layout_problems(s)
        if not problems:
            return s
        last = "; ".join(problems)
    raise ScenarioError(f"generated room: no valid layout in {MAX_TRIES} draws (last: {last})")


# ----------------------------------------------------------------------------------------
# drawing one layout


@dataclass
class _Layout:
    """A layout being drawn: room size, start, walls, keep-out boxes, closets, items."""

    w: float
    h: float
    door_y: float
    walls: list[dict[str, Any]]
    keepout: list[tuple[float, float, float, float]]  # x0, y0, x1, y1
    closets: list[tuple[float, float, float, float]]  # inner rectangles
    placed: list[tuple[float, float]]

    @property
    def start(self) -> tuple[float, float]:
        return (0.5, self.door_y)


def _draw(rng: np.random.Generator, name: str, seed: int, n_obj: int, n_dis: int, n_par: int,
          size_m: tuple[float, float] | None, classes: dict[str, dict[str, Any]],
          origin: str) -> dict[str, Any]:
    """One candidate layout as a scenario dict (may raise ScenarioError: redraw)."""
    w, h = size_m if size_m is not None else (
        float(np.round(rng.uniform(*SIZE_RANGE_M), 2)),
        float(np.round(rng.uniform(*SIZE_RANGE_M), 2)))
    door_y = float(np.round(rng.uniform(h / 3.0, 2.0 * h / 3.0), 2))
    lay = _Layout(w, h, door_y, [], [(0.0, door_y - 1.2, 1.8, door_y + 1.2)], [], [])
    kinds = ["closet" if rng.random() < P_CLOSET else "partition" for _ in range(n_par)]
    for kind in kinds:
        (_add_closet if kind == "closet" else _add_partition)(rng, lay)
    labels = _class_labels(rng, list(classes), n_obj)
    objects, distractors, furniture = [], [], []
    counters: dict[str, int] = {}
    for cls in labels:
        k = counters[cls] = counters.get(cls, 0) + 1
        box = _place_box(rng, lay, classes[cls]["size_m"], furniture)
        objects.append({"id": f"{cls}{k}", "class": cls, **box})
    for k in range(n_dis):
        colour = str(rng.choice(list(classes)))
        box = _place_box(rng, lay, classes[colour]["size_m"], furniture)
        distractors.append({"id": f"d{colour}{k + 1}", "colour_of": colour,
                            "texture_seed": int(rng.integers(1, 1_000_000)), **box})
    prior = {c: {**v, "expected_number": float(labels.count(c))} for c, v in classes.items()}
    catalog = {c: {"faces": f"{PAPER_CATALOG_DIR}/{c}", **v} for c, v in prior.items()}
    boxes = objects + distractors
    n_floor = sum(o["z_m"] == 0.0 for o in boxes)
    n_closet = sum(any(c[0] < o["position_m"][0] < c[2] and c[1] < o["position_m"][1] < c[3]
                       for c in lay.closets) for o in boxes)
    description = (f"generated room {w} x {h} m: {n_obj} objects, {n_dis} distractors "
                   f"({n_floor} boxes on the floor, {n_closet} in closets), "
                   f"{kinds.count('partition')} partitions, {kinds.count('closet')} closets "
                   f"({origin})")
    return {
        "name": name, "description": description, "seed": seed,
        "room": {"outline_m": [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]],
                 "wall_thickness_m": WALL_T_M,
                 "door": {"center_m": [0.0, door_y], "width_m": DOOR_WIDTH_M}},
        "walls": lay.walls, "furniture": furniture, "objects": objects,
        "distractors": distractors,
        "mission": {
            "name": name,
            "catalog": catalog,
            "room": {"outline_m": [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]},
            "robot": {"start_m": list(lay.start), "start_yaw_rad": 0.0,
                      "goal_m": list(lay.start), "v_robot_m_s": HUMANOID.v_robot_m_s,
                      "yaw_rate_rad_s": HUMANOID.yaw_rate_rad_s, "radius_m": HUMANOID.radius_m},
            "sensors": {"camera": {"rate_walking_hz": CAMERA_WALKING_HZ}},
            "planner": _planner(prior, w * h),
        },
    }


def _planner(prior: dict[str, dict[str, Any]], area_m2: float) -> dict[str, Any]:
    """The [planner] table of the humanoid profile for this room's prior and area."""
    p = HUMANOID
    return {"t_verify_s": p.t_verify_s, "t_map_s": p.t_map_s,
            "k_area": p.k_area(prior, area_m2), "k_limit": p.k_limit(prior),
            "t_limit_s": p.t_limit_s, "max_recognisable_range_m": p.max_recognisable_range_m,
            "inlier_threshold": p.inlier_threshold}


def _class_labels(rng: np.random.Generator, names: list[str], n: int) -> list[str]:
    """Every class once (shuffled) while n allows, then any class again."""
    first = [str(c) for c in rng.permutation(names)][:n]
    return first + [str(rng.choice(names)) for _ in range(n - len(first))]


def _overlaps(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _reserve(lay: _Layout, box: tuple[float, float, float, float], margin_m: float) -> bool:
    """Claim an axis-aligned area (grown by margin) unless it meets an earlier claim."""
    grown = (box[0] - margin_m, box[1] - margin_m, box[2] + margin_m, box[3] + margin_m)
    if any(_overlaps(grown, k) for k in lay.keepout):
        return False
    lay.keepout.append(grown)
    return True


def _wall(a: tuple[float, float], b: tuple[float, float]) -> dict[str, Any]:
    return {"from_m": [float(a[0]), float(a[1])], "to_m": [float(b[0]), float(b[1])],
            "thickness_m": WALL_T_M, "height_m": 2.0}


def _add_partition(rng: np.random.Generator, lay: _Layout) -> None:
    """A straight partition from the bottom, top or far wall, into the room."""
    w, h = lay.w, lay.h
    for _ in range(30):
        side = int(rng.integers(0, 3))
        if side < 2:  # bottom (0) or top (1) wall, vertical
            length = float(np.round(rng.uniform(1.0, min(3.0, 0.6 * h)), 2))
            x = float(np.round(rng.uniform(2.0, w - 1.0), 2))
            y0, y1 = (0.0, length) if side == 0 else (h, h - length)
            a, b = (x, y0), (x, y1)
        else:  # far wall, horizontal
            length = float(np.round(rng.uniform(1.0, min(3.0, 0.6 * w)), 2))
            y = float(np.round(rng.uniform(1.0, h - 1.0), 2))
            a, b = (w, y), (w - length, y)
        box = (min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))
        if _reserve(lay, box, 0.8):
            lay.walls.append(_wall(a, b))
            return
    raise ScenarioError("generated room: no space for a partition")


def _add_closet(rng: np.random.Generator, lay: _Layout) -> None:
    """A corner walled off by two walls; a 1.0 m doorway in one of them."""
    w, h = lay.w, lay.h
    for _ in range(30):
        cx, cy = float(rng.choice([0.0, w])), float(rng.choice([0.0, h]))
        cw = float(np.round(rng.uniform(1.6, max(1.6, min(2.6, 0.45 * w))), 2))
        ch = float(np.round(rng.uniform(1.6, max(1.6, min(2.6, 0.45 * h))), 2))
        sx, sy = (1.0 if cx == 0.0 else -1.0), (1.0 if cy == 0.0 else -1.0)
        xe, ye = cx + sx * cw, cy + sy * ch
        box = (min(cx, xe), min(cy, ye), max(cx, xe), max(cy, ye))
        if not _reserve(lay, box, 0.8):
            continue
        vertical = ((xe, cy), (xe, ye + sy * WALL_T_M / 2.0))
        horizontal = ((cx, ye), (xe, ye))
        door_on_v = rng.random() < 0.5
        for k, (a, b) in enumerate((vertical, horizontal)):
            pieces = _with_doorway(rng, a, b) if (k == 0) == door_on_v else [(a, b)]
            lay.walls += [_wall(p, q) for p, q in pieces]
        t = WALL_T_M / 2.0
        lay.closets.append((box[0] + t, box[1] + t, box[2] - t, box[3] - t))
        return
    raise ScenarioError("generated room: no corner free for a closet")


def _with_doorway(rng: np.random.Generator, a: tuple[float, float], b: tuple[float, float]
                  ) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Wall a -> b with a DOOR_WIDTH_M gap somewhere along it (pieces < 0.15 m dropped)."""
    a_, b_ = np.asarray(a), np.asarray(b)
    length = float(np.linalg.norm(b_ - a_))
    d = (b_ - a_) / length
    half = DOOR_WIDTH_M / 2.0
    s = float(np.round(rng.uniform(half, length - half), 2))
    pieces = [(a_, a_ + d * (s - half)), (a_ + d * (s + half), b_)]
    return [(tuple(np.round(p, 4)), tuple(np.round(q, 4))) for p, q in pieces
            if np.linalg.norm(q - p) >= 0.15]


# ----------------------------------------------------------------------------------------
# placing boxes


def _place_box(rng: np.random.Generator, lay: _Layout, size_m: list[float],
               furniture: list[dict[str, Any]]) -> dict[str, Any]:
    """A box on a new table or on the floor, in a closet, out of the start view or anywhere."""
    on_table = rng.random() >= P_FLOOR
    radius = (math.hypot(*TABLE_SIZE_M[:2]) if on_table else math.hypot(*size_m[:2])) / 2.0
    zone = "any"
    u = rng.random()
    if lay.closets and u < P_IN_CLOSET:
        zone = "closet"
    elif u >= 1.0 - P_HIDDEN:
        zone = "hidden"
    xy = _free_xy(rng, lay, zone, radius)
    if xy is None and zone != "any":
        xy = _free_xy(rng, lay, "any", radius)
    if xy is None:
        raise ScenarioError("generated room: no space for another box")
    lay.placed.append(xy)
    if on_table:
        furniture.append({"kind": "table", "center_m": list(xy), "size_m": list(TABLE_SIZE_M),
                          "yaw_rad": 0.0})
    return {"position_m": list(xy), "z_m": TABLE_SIZE_M[2] if on_table else 0.0,
            "yaw_rad": float(np.round(rng.uniform(-np.pi, np.pi), 4))}


def _zone_xy(rng: np.random.Generator, lay: _Layout, zone: str, m: float
             ) -> tuple[float, float]:
    """A random point of a zone, at least m from the outline (before other checks)."""
    if zone == "closet":
        x0, y0, x1, y1 = lay.closets[int(rng.integers(0, len(lay.closets)))]
    elif zone == "hidden":  # along the door wall, where the start look-around does not look
        x0, y0, x1, y1 = 0.0, 0.0, min(lay.w, 2.5), lay.h
    else:
        x0, y0, x1, y1 = 0.0, 0.0, lay.w, lay.h
    x0, y0, x1, y1 = x0 + m, y0 + m, x1 - m, y1 - m
    if x1 <= x0 or y1 <= y0:
        return (math.nan, math.nan)
    return (float(np.round(rng.uniform(x0, x1), 2)), float(np.round(rng.uniform(y0, y1), 2)))


def _free_xy(rng: np.random.Generator, lay: _Layout, zone: str, radius_m: float,
             tries: int = 40) -> tuple[float, float] | None:
    """A point of the zone whose footprint circle clears walls, door, start and other boxes."""
    sx, sy = lay.start
    for _ in range(tries):
        x, y = _zone_xy(rng, lay, zone, radius_m + 0.05)
        if not math.isfinite(x):
            return None
        if zone == "hidden" and abs(math.atan2(y - sy, x - sx)) < HIDDEN_MIN_RAD:
            continue
        if math.dist((x, y), (sx, sy)) < START_CLEAR_M or (
                x < 1.2 and abs(y - lay.door_y) < 0.9):
            continue
        if any(math.dist((x, y), p) < ITEM_SPACING_M for p in lay.placed):
            continue
        if all(geo.point_segment_distance_m((x, y), tuple(wl["from_m"]), tuple(wl["to_m"]))
               > radius_m + WALL_T_M / 2.0 + 0.05 for wl in lay.walls):
            return (x, y)
    return None


# ----------------------------------------------------------------------------------------
# checks on a parsed scenario


def start_bearing_rad(scenario: Scenario, xy: tuple[float, float]) -> float:
    """Bearing of xy from the start pose relative to the start yaw, in -pi..pi."""
    sx, sy = scenario.robot.start_m
    return geo.wrap_angle_rad(math.atan2(xy[1] - sy, xy[0] - sx) - scenario.robot.start_yaw_rad)


def outside_start_view(scenario: Scenario, xy: tuple[float, float]) -> bool:
    """True if xy lies beyond the start look-around's view (START_VIEW_HALF_RAD)."""
    return abs(start_bearing_rad(scenario, xy)) > START_VIEW_HALF_RAD


def free_space(scenario: Scenario, resolution_m: float = RESOLUTION_M,
               inflate_m: float | None = None) -> tuple[np.ndarray, tuple[float, float]]:
    """Boolean grid of cells where the robot's centre may stand (row = y, col = x).

    Cells inside the outline, farther than ``inflate_m`` (default the robot radius) from any
    wall, furniture footprint or box on the floor. Returns (grid, origin_m of cell (0, 0)'s
    corner).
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
    for corners in _footprints(scenario):
        blocked |= geo.points_in_polygon(pts, corners)
    # pad with blocked cells: outline walls stand outside the grid, their inner face on it
    pad = int(np.ceil(r / resolution_m)) + 1
    grid_blocked = np.pad(blocked.reshape(rows, cols), pad, constant_values=True)
    dist_px = ndimage.distance_transform_edt(~grid_blocked)[pad:-pad, pad:-pad]
    return dist_px * resolution_m > r, (float(lo[0]), float(lo[1]))


def _footprints(scenario: Scenario) -> list[list[tuple[float, float]]]:
    """Footprints of walls, furniture and boxes standing on the floor."""
    out = [_wall_corners(w.from_m, w.to_m, w.thickness_m) for w in scenario.wall_segments()]
    rects = [(f.center_m, f.size_m[:2], f.yaw_rad) for f in scenario.furniture]
    for o in _boxes(scenario):
        if o[1] <= 0.02:
            rects.append((o[0].position_m, scenario.object_size_m(o[2])[:2], o[0].yaw_rad))
    for c, size, yaw in rects:
        out.append([tuple(p) for p in geo.rect_corners(c, size, yaw)])
    return out


def _boxes(scenario: Scenario) -> list[tuple[Any, float, str]]:
    """(box, z_m, class whose size it has) for every object and distractor."""
    return ([(o, o.z_m, o.class_name) for o in scenario.objects]
            + [(d, d.z_m, d.colour_of) for d in scenario.distractors])


def _wall_corners(a: tuple[float, float], b: tuple[float, float], t: float) -> list:
    a_, b_ = np.asarray(a), np.asarray(b)
    centre = (a_ + b_) / 2.0
    length = float(np.linalg.norm(b_ - a_))
    yaw = float(np.arctan2(b_[1] - a_[1], b_[0] - a_[0]))
    return [tuple(c) for c in geo.rect_corners((centre[0], centre[1]), (length, t), yaw)]


def _reachable(scenario: Scenario, resolution_m: float
               ) -> tuple[np.ndarray | None, np.ndarray, tuple[float, float]]:
    """(start-connected free cells or None if the start is not free, free grid, origin)."""
    free, origin = free_space(scenario, resolution_m)
    labels, _ = ndimage.label(free)
    sx, sy = scenario.robot.start_m
    si = int((sy - origin[1]) / resolution_m)
    sj = int((sx - origin[0]) / resolution_m)
    if not (0 <= si < free.shape[0] and 0 <= sj < free.shape[1]) or labels[si, sj] == 0:
        return None, free, origin
    return labels == labels[si, sj], free, origin


def approach_problems(scenario: Scenario, resolution_m: float = RESOLUTION_M) -> list[str]:
    """Boxes the robot cannot approach (empty = fine).

    A box needs a free cell of the robot-inflated floor, connected to the start, within
    APPROACH_M of its centre; a box on the floor one between FLOOR_VIEW_MIN_M and APPROACH_M
    (room to stand back from it: the head camera looks down at 15 deg).
    """
    reach, _, origin = _reachable(scenario, resolution_m)
    return _approach(scenario, reach, origin, resolution_m)


def _layout_problems(scenario: Scenario) -> list[str]:
    """The generator's checks in one pass: approachable boxes, no sealed-off floor."""
    reach, free, origin = _reachable(scenario, RESOLUTION_M)
    problems = _approach(scenario, reach, origin, RESOLUTION_M)
    sealed = float((free if reach is None else free & ~reach).sum()) * RESOLUTION_M**2
    if sealed > SEALED_MAX_M2:
        problems.append(f"{sealed:.1f} m^2 of floor sealed off from the start")
    return problems


def _approach(scenario: Scenario, reach: np.ndarray | None, origin: tuple[float, float],
              resolution_m: float) -> list[str]:
    if reach is None:
        return ["start is not free"]
    ii, jj = np.nonzero(reach)
    cx = origin[0] + (jj + 0.5) * resolution_m
    cy = origin[1] + (ii + 0.5) * resolution_m
    out = []
    for box, z_m, _ in _boxes(scenario):
        d = np.hypot(cx - box.position_m[0], cy - box.position_m[1])
        near = FLOOR_VIEW_MIN_M if z_m <= 0.02 else 0.0
        if not np.any((d >= near) & (d <= APPROACH_M)):
            out.append(f"{box.id} cannot be approached")
    return out


def sealed_area_m2(scenario: Scenario, resolution_m: float = RESOLUTION_M) -> float:
    """Free floor (robot-inflated) the robot cannot reach from the start, in m^2."""
    reach, free, _ = _reachable(scenario, resolution_m)
    sealed = free if reach is None else free & ~reach
    return float(sealed.sum()) * resolution_m**2
