"""The oracle of ``eis bench rooms``: an upper bound on the object utility of any mission.

U = sum of V_class over the verified TRUE objects - L(mission time) (map value not counted).
The oracle knows the true map and every object's pose, does not explore, recognises with
certainty from any viewpoint, plans exactly (Held-Karp over every subset and order) with the
same loss (``services.planner.core.make_loss``), and charges only lower bounds of time:

- Travel: 16-neighbour shortest paths (``services.mapper.core.travel_time``) on the true free
  space (``sim.random_room.free_space``) inflated by the simulator's check radius
  (:func:`robot_clearance_m`) minus half a cell diagonal, so every cell holding a pose the
  robot accepts is free. Grid lengths are divided by :data:`GRID_FACTOR_16` = 1/cos(13.28 deg)
  (16-neighbour moves are at most 26.57 deg apart, so a grid path is at most 2.75 % longer
  than the straight one), less :data:`RESOLUTION_M` * sqrt(2) per leg (each leg end is a
  cell centre, within half a diagonal of the true point), then divided by v_robot. Turns are
  free (the humanoid turns in place at every waypoint, ~1.4-2x distance / v measured).
- Viewpoints of an object: reachable cells within max_recognisable_range + CAMERA_FORWARD_M
  + half a cell diagonal of its centre, with a sight line at camera height to its centre or
  a footprint corner; only walls and solid furniture taller than the camera block it (wall
  centre lines, furniture diagonals: permissive). No such cell: unreachable.
- Dwell: one verification image, ``t_verify_s`` (the PyBullet backend dwells
  ``scenario.planner.t_verify_s`` per head pan of a ``verify``), or the capture dwell
  ``robot.capture_s`` if shorter where perception matches every image taken standing still
  (``verify_still_images``: an observation's capture verifies too). One image may verify
  several objects (the executive verifies a group with one pan): an object costs no dwell
  after the previous one when their viewpoint sets share a cell from which both fit in the
  camera's field of view (pairwise, so a chain of such pairs pays one image: looser than one
  image per camera view, still a bound). ``shared_images=False`` charges one image per
  object, as the planner's own eq. (1) does (tighter, not a strict bound when one image
  shows several objects).
- Tour: start -> subset -> goal; legs are minimum set-to-set times (one multi-source
  Dijkstra per object), so any real mission's verified set costs at least this tour.

Ignored (all make the real mission slower or no better): turns and head pans, the initial
look-around, map observations, planning charges, failed recognitions, map value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from services.mapper.core.grid_map import GridGeometry, OccupancyMap
from services.mapper.core.travel_time import TravelTimeField
from services.planner.core import make_loss
from sim import geometry as geo
from sim.random_room import free_space
from sim.scenario import Scenario, TargetObject
from sim.sensors import CAMERA_FORWARD_M

RESOLUTION_M = 0.05
GRID_FACTOR_16 = 1.0 / math.cos(math.atan(0.5) / 2.0)
"""Worst-case ratio of a 16-neighbour grid path to the straight segment (~1.0275)."""
MAX_OBJECTS = 14
TIE_S = 1e-9


@dataclass(frozen=True)
class OracleResult:
    """The oracle's best tour and its utility (see the module docstring)."""

    value: float  # sum of V_class of the objects in the chosen tour
    time_s: float  # the tour's time (lower bound)
    loss_value: float  # L(time_s)
    utility: float  # value - loss_value
    order: tuple[str, ...]  # object ids in visiting order
    reachable: tuple[str, ...]  # ids of objects the robot can verify at all


@dataclass(frozen=True)
class TourProblem:
    """Lower-bound tour costs between start, the reachable objects' viewpoint sets and goal."""

    ids: tuple[str, ...]  # reachable objects, sorted
    values: tuple[float, ...]
    dwell_s: float  # one verification image
    direct_s: float  # start -> goal
    start_s: tuple[float, ...]  # start -> viewpoints of object i
    goal_s: tuple[float, ...]  # viewpoints of object i -> goal
    between_s: tuple[tuple[float, ...], ...]  # viewpoints of i -> viewpoints of j
    shared: tuple[tuple[bool, ...], ...]  # one image from a common cell can verify i and j
    unreachable: tuple[str, ...] = ()

    def step_s(self, i: int, j: int) -> float:
        """Time from having verified i to having verified j."""
        dwell = 0.0 if self.shared[i][j] else self.dwell_s
        return self.between_s[i][j] + dwell


def robot_clearance_m(scenario: Scenario) -> float:
    """The clearance the simulator demands (``SimRobot.check_radius_m``'s default)."""
    return scenario.robot.refuse_radius_m


def dwell_s(scenario: Scenario) -> float:
    """Minimum time of one verification image: the backend's verify dwell per pan, or its
    capture dwell if shorter and perception matches still images (module docstring)."""
    dwell = float(scenario.planner.t_verify_s)
    if scenario.planner.verify_still_images:
        dwell = min(dwell, float(scenario.robot.capture_s))
    return dwell


def travel_field(scenario: Scenario) -> TravelTimeField:
    """16-neighbour graph of every cell that may hold an accepted robot pose."""
    slack_m = RESOLUTION_M * math.sqrt(0.5)
    inflate_m = max(0.0, robot_clearance_m(scenario) - slack_m - 1e-9)
    free, origin = free_space(scenario, resolution_m=RESOLUTION_M, inflate_m=inflate_m)
    geom = GridGeometry(origin[0], origin[1], RESOLUTION_M, free.shape[1], free.shape[0])
    occ = OccupancyMap(geom, np.where(free, 0, 100).astype(np.int8))
    return TravelTimeField(occ, 0.0, connectivity=16, snap_tolerance_m=0.2)


def _blockers(scenario: Scenario) -> np.ndarray:
    """(M, 2, 2) segments that block a sight line at camera height."""
    cam_m = scenario.sensors.camera.height_m
    segs = [(w.from_m, w.to_m) for w in scenario.wall_segments() if w.height_m > cam_m]
    for f in scenario.furniture:
        if f.kind != "table" and f.size_m[2] > cam_m:
            c = geo.rect_corners(f.center_m, f.size_m[:2], f.yaw_rad)
            segs += [(tuple(c[0]), tuple(c[2])), (tuple(c[1]), tuple(c[3]))]
    return np.asarray(segs, dtype=float).reshape(-1, 2, 2)


def _cross(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Segments p-q (K, 2) properly cross segment a-b (touching does not count)."""

    def orient(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - \
            (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])

    o1, o2 = orient(p, q, a), orient(p, q, b)
    o3, o4 = orient(a, b, p), orient(a, b, q)
    return (o1 * o2 < 0) & (o3 * o4 < 0)


def _sight_clear(cells_xy: np.ndarray, targets_xy: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """(K,) True where some target is visible from the cell (no blocker crossed)."""
    clear = np.zeros(len(cells_xy), dtype=bool)
    for t in targets_xy:
        ok = np.ones(len(cells_xy), dtype=bool)
        for a, b in segs:
            ok &= ~_cross(cells_xy, t, a, b)
        clear |= ok
    return clear


def _half_diag_m(scenario: Scenario, class_name: str) -> float:
    sx, sy, _ = scenario.object_size_m(class_name)
    return 0.5 * math.hypot(sx, sy)


def viewpoint_cells(scenario: Scenario, field: TravelTimeField, reach: np.ndarray
                    ) -> dict[str, np.ndarray]:
    """Object id -> (K, 2) centres of the reachable cells it can be verified from."""
    xs, ys = field.geometry.centre_grids()
    cells = np.stack([xs[reach], ys[reach]], axis=1)
    range_m = (scenario.planner.max_recognisable_range_m + CAMERA_FORWARD_M
               + RESOLUTION_M * math.sqrt(0.5))
    segs = _blockers(scenario)
    out = {}
    for o in scenario.objects:
        near = cells[np.hypot(*(cells - o.position_m).T) <= range_m]
        size = scenario.object_size_m(o.class_name)
        corners = geo.rect_corners(o.position_m, size[:2], o.yaw_rad)
        targets = np.vstack([np.asarray(o.position_m, dtype=float), corners])
        out[o.id] = near[_sight_clear(near, targets, segs)]
    return out


def _one_image(scenario: Scenario, field: TravelTimeField, ni: np.ndarray, nj: np.ndarray,
               oi: TargetObject, oj: TargetObject) -> bool:
    """Some common viewpoint (graph nodes ni, nj) sees both objects in one camera image."""
    common_nodes = np.intersect1d(ni, nj, assume_unique=True)
    if not common_nodes.size:
        return False
    common = field.node_positions_m(common_nodes)
    di, dj = common - oi.position_m, common - oj.position_m
    ri, rj = np.hypot(*di.T), np.hypot(*dj.T)
    sep = np.abs(np.angle(np.exp(1j * (np.arctan2(di[:, 1], di[:, 0])
                                       - np.arctan2(dj[:, 1], dj[:, 0])))))
    margin = (np.arctan2(_half_diag_m(scenario, oi.class_name), np.maximum(ri, 1e-6))
              + np.arctan2(_half_diag_m(scenario, oj.class_name), np.maximum(rj, 1e-6)))
    return bool(np.any(sep <= math.radians(scenario.sensors.camera.hfov_deg) + margin))


def _shared_matrix(scenario: Scenario, field: TravelTimeField, sets: list[np.ndarray],
                   objs: list[TargetObject]) -> tuple[tuple[bool, ...], ...]:
    """shared[i][j]: one image from a cell of both viewpoint sets can verify i and j."""
    nodes = [np.unique(field.nodes_of(v)) for v in sets]
    n = len(objs)
    out = np.zeros((n, n), dtype=bool)
    for i, j in combinations(range(n), 2):
        out[i, j] = out[j, i] = _one_image(scenario, field, nodes[i], nodes[j], objs[i], objs[j])
    return tuple(tuple(bool(x) for x in row) for row in out)


def _leg_s(dist_m: float, v_m_s: float) -> float:
    """Lower-bound time of a leg whose grid length is dist_m."""
    if not math.isfinite(dist_m):
        return math.inf
    return max(0.0, dist_m / GRID_FACTOR_16 - RESOLUTION_M * math.sqrt(2.0)) / v_m_s


def tour_problem(scenario: Scenario, *, shared_images: bool = True) -> TourProblem:
    """Viewpoint sets, set-to-set lower-bound times and shared captures of a scenario.

    shared_images=False charges one image per object even where one image could verify two
    (tighter, but then not a strict bound).
    """
    field = travel_field(scenario)
    start, goal = scenario.robot.start_m, scenario.robot.goal_m
    reach = field.reachable_mask(start)
    if not reach.any() or not field.reachable_mask(goal)[reach].any():
        raise ValueError(f"{scenario.name}: goal not reachable from start")
    views = viewpoint_cells(scenario, field, reach)
    objs = sorted((o for o in scenario.objects if len(views[o.id])), key=lambda o: o.id)
    sets = [views[o.id] for o in objs]
    n = len(objs)
    if n > MAX_OBJECTS:
        raise ValueError(f"oracle: {n} reachable objects, at most {MAX_OBJECTS}")
    pt = [np.asarray([start], dtype=float)], [np.asarray([goal], dtype=float)]
    dist_m = field.set_distance_matrix_m(pt[0] + sets, sets + pt[1])
    v = scenario.robot.v_robot_m_s
    t = [[_leg_s(float(d), v) for d in row] for row in dist_m]
    return TourProblem(
        ids=tuple(o.id for o in objs),
        values=tuple(float(scenario.classes[o.class_name].value) for o in objs),
        dwell_s=dwell_s(scenario),
        direct_s=t[0][n],
        start_s=tuple(t[0][:n]),
        goal_s=tuple(t[1 + i][n] for i in range(n)),
        between_s=tuple(tuple(t[1 + i][:n]) for i in range(n)),
        shared=_shared_matrix(scenario, field, sets, objs) if shared_images else
        tuple((False,) * n for _ in range(n)),
        unreachable=tuple(sorted(o.id for o in scenario.objects if not len(views[o.id]))),
    )


def _suffix_table(p: TourProblem) -> np.ndarray:
    """g[S, i]: least time from having verified i (not in S) through all of S to the goal."""
    n = len(p.ids)
    step = np.array([[p.step_s(i, j) for j in range(n)] for i in range(n)]).reshape(n, n)
    g = np.full((1 << n, n), np.inf)
    g[0] = np.asarray(p.goal_s, dtype=float)
    for s in range(1, 1 << n):
        members = [j for j in range(n) if s >> j & 1]
        g[s] = np.min([step[:, j] + g[s ^ (1 << j), j] for j in members], axis=0)
    return g


def _first_s(p: TourProblem, g: np.ndarray, s: int, j: int) -> float:
    return p.start_s[j] + p.dwell_s + g[s ^ (1 << j), j]


def tour_time_s(p: TourProblem, g: np.ndarray, s: int) -> float:
    """Least time of a tour verifying exactly the objects of bit set s."""
    members = [j for j in range(len(p.ids)) if s >> j & 1]
    return min((_first_s(p, g, s, j) for j in members), default=p.direct_s)


def tour_order(p: TourProblem, g: np.ndarray, s: int) -> tuple[str, ...]:
    """The lexicographically first (by id) order achieving tour_time_s(s)."""
    order: list[int] = []
    rest = s
    while rest:
        members = [j for j in range(len(p.ids)) if rest >> j & 1]
        if order:
            costs = [p.step_s(order[-1], j) + g[rest ^ (1 << j), j] for j in members]
        else:
            costs = [_first_s(p, g, rest, j) for j in members]
        best = min(costs)
        j = next(m for m, c in zip(members, costs, strict=True) if c <= best + TIE_S)
        order.append(j)
        rest ^= 1 << j
    return tuple(p.ids[j] for j in order)


def solve(p: TourProblem, loss: str, t_limit_s: float, k_limit: float) -> OracleResult:
    """The subset and order maximising value - L(time) (ties: value, time, ids)."""
    fn = make_loss(loss, t_limit_s, k_limit)
    g = _suffix_table(p)
    rows = []
    for s in range(1 << len(p.ids)):
        t = tour_time_s(p, g, s)
        value = float(sum(v for j, v in enumerate(p.values) if s >> j & 1))
        lv = fn(t)
        rows.append(((-round(value - lv, 9), -round(value, 9), round(t, 9)), s, t, value, lv))
    top = min(r[0] for r in rows)
    if math.isinf(top[0]):  # nothing fits a hard deadline: report the empty tour
        rows, top = rows[:1], rows[0][0]
    order, _, t, value, lv = min((tour_order(p, g, r[1]), *r[1:]) for r in rows if r[0] == top)
    return OracleResult(float(value), float(t), float(lv), float(value - lv), order, p.ids)


def oracle_utility(scenario: Scenario, loss: str, t_limit_s: float,
                   k_limit: float | None = None, *, shared_images: bool = True) -> OracleResult:
    """Upper bound on a mission's object utility for this loss (see the module docstring)."""
    k = scenario.planner.k_limit if k_limit is None else float(k_limit)
    return solve(tour_problem(scenario, shared_images=shared_images), loss, t_limit_s, k)
