"""The bench oracle: exact against brute force, lower-bound times, sight lines, reachability."""

from __future__ import annotations

import math
from itertools import combinations, permutations
from typing import Any

import numpy as np
import pytest

from services.bench.oracle import (
    GRID_FACTOR_16,
    RESOLUTION_M,
    TourProblem,
    dwell_s,
    oracle_utility,
    robot_clearance_m,
    solve,
    tour_problem,
    travel_field,
    viewpoint_cells,
)
from services.planner.core import make_loss
from sim.random_room import generate_room
from sim.scenario import Scenario, load_scenario, parse_scenario

CLASSES = {
    "A": {"value": 100.0, "expected_number": 1.0, "size_m": [0.4, 0.4, 0.4]},
    "B": {"value": 50.0, "expected_number": 1.0, "size_m": [0.4, 0.4, 0.4]},
    "C": {"value": 10.0, "expected_number": 1.0, "size_m": [0.35, 0.35, 0.35]},
}
SLACK_M = RESOLUTION_M * math.sqrt(2.0)


def room(w: float, h: float, objects: dict[str, tuple[float, float, str]],
         walls: list[tuple] = (), start: tuple[float, float] | None = None,
         goal: tuple[float, float] | None = None, range_m: float = 1.2,
         v_m_s: float = 0.5) -> Scenario:
    """A w x h room, door mid-left, one 0.6 m table per object (id -> (x, y, class))."""
    start = start or (0.5, h / 2)
    return parse_scenario({
        "name": "t", "description": "test room", "seed": 1,
        "room": {"outline_m": [[0, 0], [w, 0], [w, h], [0, h]],
                 "door": {"center_m": [0.0, h / 2], "width_m": 1.0}},
        "walls": [{"from_m": list(a), "to_m": list(b)} for a, b in walls],
        "furniture": [{"kind": "table", "center_m": [x, y], "size_m": [0.6, 0.6, 0.7]}
                      for x, y, _ in objects.values()],
        "objects": [{"id": k, "class": c, "position_m": [x, y], "z_m": 0.7, "yaw_rad": 0.3}
                    for k, (x, y, c) in objects.items()],
        "mission": {
            "catalog": {c: {**v, "faces": f"catalog/paper/{c}"} for c, v in CLASSES.items()},
            "robot": {"start_m": list(start), "goal_m": list(goal or start),
                      "start_yaw_rad": 0.0, "v_robot_m_s": v_m_s},
            "planner": {"t_verify_s": 4.0, "k_limit": 0.5, "max_recognisable_range_m": range_m},
        },
    })


def brute_force(p: TourProblem, loss: str, t_limit_s: float, k_limit: float
                ) -> tuple[float, float, tuple[str, ...]]:
    """(utility, time_s, ids) over every subset and order, same tie-break as the oracle."""
    fn = make_loss(loss, t_limit_s, k_limit)
    n = len(p.ids)
    best: tuple[Any, ...] | None = None
    for r in range(n + 1):
        for sub in combinations(range(n), r):
            t = p.direct_s if not sub else min(
                p.start_s[o[0]] + p.dwell_s + p.goal_s[o[-1]]
                + sum(p.step_s(a, b) for a, b in zip(o, o[1:], strict=False))
                for o in permutations(sub))
            v = sum(p.values[j] for j in sub)
            key = (-(v - fn(t)), -v, t)
            if best is None or key < best[0]:
                best = (key, tuple(sorted(p.ids[j] for j in sub)))
    assert best is not None
    return -best[0][0], best[0][2], best[1]


def assert_matches_brute(p: TourProblem, loss: str, t_limit_s: float, k_limit: float):
    res = solve(p, loss, t_limit_s, k_limit)
    u, t, ids = brute_force(p, loss, t_limit_s, k_limit)
    assert res.utility == pytest.approx(u, abs=1e-6)
    assert res.time_s == pytest.approx(t, abs=1e-6)
    assert tuple(sorted(res.order)) == ids
    return res


def synthetic(seed: int, n: int) -> TourProblem:
    """Random metric-ish costs, some shared captures."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 10, (n + 1, 2))
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    shared = rng.random((n, n)) < 0.3
    shared = shared & shared.T & ~np.eye(n, dtype=bool)
    between = np.where(shared, 0.0, d[1:, 1:])
    return TourProblem(
        ids=tuple(f"o{i}" for i in range(n)), values=tuple(rng.uniform(5, 100, n).round(1)),
        dwell_s=3.0, direct_s=0.0, start_s=tuple(d[0, 1:]), goal_s=tuple(d[0, 1:]),
        between_s=tuple(map(tuple, between)), shared=tuple(map(tuple, shared)))


@pytest.mark.parametrize("seed", range(4))
def test_held_karp_equals_brute_force(seed):
    p = synthetic(seed, 5)
    full = solve(p, "none", 0.0, 0.0).time_s
    for loss, t_limit, k in [("none", math.inf, 0.0), ("soft", 0.5 * full, 0.2),
                             ("soft", 0.8 * full, 5.0), ("hard", 0.6 * full, 0.0),
                             ("hard", 0.3 * full, 0.0)]:
        assert_matches_brute(p, loss, t_limit, k)


def test_ties_break_by_ids():
    p = TourProblem(ids=("A", "B"), values=(10.0, 10.0), dwell_s=1.0, direct_s=0.0,
                    start_s=(2.0, 2.0), goal_s=(2.0, 2.0),
                    between_s=((0.0, 3.0), (3.0, 0.0)), shared=((False,) * 2,) * 2)
    assert solve(p, "none", math.inf, 0.0).order == ("A", "B")
    assert solve(p, "hard", 7.5, 0.0).order == ("A",)  # A alone and B alone tie
    empty = TourProblem((), (), 1.0, 2.0, (), (), (), ())
    assert solve(empty, "hard", 5.0, 0.0) == solve(empty, "none", 5.0, 0.0)
    late = solve(empty, "hard", 1.0, 0.0)  # even going straight home is late
    assert late.order == () and late.time_s == 2.0 and late.utility == -math.inf


def test_open_room_travel_is_euclidean_within_grid_bound():
    s = room(8.0, 6.0, {"A": (6.5, 1.5, "A")}, start=(0.7, 3.0), goal=(7.2, 5.2))
    p = tour_problem(s)
    v = s.robot.v_robot_m_s
    euclid = math.dist(s.robot.start_m, s.robot.goal_m)
    assert (euclid - SLACK_M) / GRID_FACTOR_16 - SLACK_M <= p.direct_s * v <= euclid
    # start -> the object's viewpoint disc, goal likewise: about distance - range
    reach_m = 1.2 + 0.12 + RESOLUTION_M
    for t_s, xy in [(p.start_s[0], s.robot.start_m), (p.goal_s[0], s.robot.goal_m)]:
        gap = math.dist(xy, s.objects[0].position_m) - reach_m
        assert gap / GRID_FACTOR_16 - 2 * SLACK_M <= t_s * v <= gap + SLACK_M


def test_partition_needs_a_detour_and_blocks_sight():
    walls = [((4.0, 0.0), (4.0, 4.5))]
    s = room(8.0, 6.0, {"A": (5.0, 1.0, "A")}, walls=walls, start=(1.0, 1.0), range_m=2.0)
    field = travel_field(s)
    reach = field.reachable_mask(s.robot.start_m)
    xs, ys = field.geometry.centre_grids()
    near_m = np.hypot(xs - 5.0, ys - 1.0) <= 2.0
    assert np.any(reach & near_m & (xs < 4.0))  # cells across the wall are in range ...
    views = viewpoint_cells(s, field, reach)["A"]
    assert len(views) and np.all(views[:, 0] > 4.0)  # ... but not in sight
    p = tour_problem(s)
    straight_m = math.dist(s.robot.start_m, (5.0, 1.0)) - 2.0
    assert p.start_s[0] * s.robot.v_robot_m_s > straight_m + 3.0  # round the wall's end


def test_unreachable_object_is_excluded():
    walls = [((6.0, 0.0), (6.0, 6.0))]  # seals off x > 6
    s = room(8.0, 6.0, {"A": (7.2, 3.0, "A"), "B": (3.0, 1.5, "B")}, walls=walls)
    res = oracle_utility(s, "none", math.inf)
    assert res.reachable == ("B",) and res.order == ("B",) and res.value == 50.0
    assert tour_problem(s).unreachable == ("A",)


def three_objects() -> Scenario:
    return room(9.0, 6.0, {"A": (3.0, 4.8, "A"), "B": (5.5, 1.2, "B"), "C": (8.2, 5.2, "C")})


def test_l1_takes_everything_reachable():
    s = three_objects()
    res = oracle_utility(s, "none", 60.0)
    assert sorted(res.order) == ["A", "B", "C"] and res.value == 160.0 and res.loss_value == 0
    assert_matches_brute(tour_problem(s), "none", 60.0, 0.5)


def test_l3_picks_the_subset_that_fits():
    s = three_objects()
    p = tour_problem(s)
    full_s = solve(p, "none", 0.0, 0.0).time_s
    ab_s = solve(p, "hard", full_s, 0.0).time_s  # the best that fits just under "all"
    res = oracle_utility(s, "hard", full_s - 1e-6)
    assert res.time_s < full_s and res.loss_value == 0.0 and len(res.order) < 3
    assert res.time_s == pytest.approx(ab_s)
    for t_limit in (full_s / 3, full_s / 2, full_s, full_s + 1):
        r = assert_matches_brute(p, "hard", t_limit, 0.0)
        assert r.time_s < t_limit


def test_l2_trades_value_against_quadratic_loss():
    s = three_objects()
    p = tour_problem(s)
    full_s = solve(p, "none", 0.0, 0.0).time_s
    t_limit = full_s - 6.0
    tolerant = oracle_utility(s, "soft", t_limit, k_limit=0.01)  # 0.36 < any value
    assert sorted(tolerant.order) == ["A", "B", "C"]
    assert tolerant.loss_value == pytest.approx(0.01 * 36.0)
    strict = oracle_utility(s, "soft", t_limit, k_limit=2.0)  # 72 > C's 10: drop C
    assert "C" not in strict.order and strict.utility > 160.0 - 72.0
    for k in (0.01, 0.3, 2.0, 50.0):
        assert_matches_brute(p, "soft", t_limit, k)


def test_deterministic():
    a, b = tour_problem(three_objects()), tour_problem(three_objects())
    assert a == b
    for loss in ("none", "soft", "hard"):
        assert solve(a, loss, 40.0, 0.5) == solve(b, loss, 40.0, 0.5)


def test_lower_bound_constants_follow_the_simulator():
    s = load_scenario("paper_fig10")
    assert not s.planner.verify_still_images and dwell_s(s) == s.planner.t_verify_s
    g = generate_room(1000)  # matches still images: a capture verifies as well
    assert g.planner.verify_still_images and g.robot.capture_s < g.planner.t_verify_s
    assert dwell_s(g) == g.robot.capture_s
    from sim.robot import SimRobot
    from sim.world import World

    with World(s) as w:
        assert robot_clearance_m(s) == SimRobot(w, np.random.default_rng(0)).check_radius_m


def test_paper_fig10():
    s = load_scenario("paper_fig10")
    p = tour_problem(s)
    assert p.ids == ("A", "B", "C") and p.shared[0][2]  # A and C share one image
    one_each = oracle_utility(s, "none", 60.0, shared_images=False)
    dwell_s = s.planner.t_verify_s  # one image per object instead of one for A and C
    assert one_each.time_s == pytest.approx(oracle_utility(s, "none", 60.0).time_s + dwell_s)
    for loss in ("none", "soft", "hard"):
        r = oracle_utility(s, loss, 60.0)
        print(f"paper_fig10 {loss}: value {r.value:.0f} time {r.time_s:.2f} s "
              f"loss {r.loss_value:.2f} U {r.utility:.1f} order {r.order}")
        if loss == "none":
            assert sorted(r.order) == ["A", "B", "C"]
        if loss == "hard":
            assert r.time_s < 60.0
