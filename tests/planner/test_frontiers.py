"""The greedy baseline's pure core: frontier clusters and viewpoints on small hand-made grids.

Grids are drawn as text, top line = highest y: ``#`` occupied, ``.`` free, ``?`` unknown,
``o`` unknown outside the room; 0.05 m cells, origin (0, 0). Travel times come from the
mapper's travel-time field (radius 0), as the planner gets them from ``/map``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.mapper.core.grid_map import GridGeometry, OccupancyMap
from services.mapper.core.travel_time import TravelTimeField
from services.planner.core.frontiers import (
    FrontierParams,
    find_frontiers,
    frontier_mask,
    nearest_frontier,
    nearest_point,
    verification_viewpoints,
    with_targets,
)

RES_M = 0.05
PARAMS = FrontierParams(min_size_m=0.3, blacklist_radius_m=0.15)


def grid(art: str) -> tuple[np.ndarray, np.ndarray]:
    """(ROS data, room mask) from text art (first line is the top row)."""
    rows = [r.strip() for r in art.strip().splitlines()][::-1]
    chars = np.array([list(r) for r in rows])
    data = np.select([chars == "#", chars == "."], [100, 0], -1).astype(np.int8)
    return data, chars != "o"


def travel_fn(data: np.ndarray, robot_xy: tuple[float, float]):
    h, w = data.shape
    field = TravelTimeField(OccupancyMap(GridGeometry(0.0, 0.0, RES_M, w, h), data), 0.0)
    return lambda pts: field.travel_time_matrix(np.asarray([robot_xy]), pts, 1.0)[0]


def frontiers(art: str, **kw):
    data, room = grid(art)
    return find_frontiers(data, room, (0.0, 0.0), RES_M, kw.pop("params", PARAMS), **kw)


CORRIDOR = """
############
#??????????#
#??????????#
###......###
###......###
###......###
#..........#
#..........#
############
"""


def test_a_corridor_into_unknown_has_one_frontier_at_its_end() -> None:
    (f,) = frontiers(CORRIDOR)
    assert f.size_m == pytest.approx(6 * RES_M)  # the corridor's mouth, six cells wide
    assert np.allclose(f.cells_m[:, 1], (5 + 0.5) * RES_M)  # the corridor's last row
    assert f.unknown_centroid_m[1] > f.centroid_m[1]  # it looks up, into the unknown
    robot = (0.125, 0.075)
    (t,) = with_targets([f], travel_fn(grid(CORRIDOR)[0], robot))
    assert t.target_m == pytest.approx((0.175, 0.275))  # its cell nearest the robot
    assert math.isfinite(t.travel_s) and t.id.startswith("frontier:0.1")


def test_a_frontier_shorter_than_the_minimum_is_ignored() -> None:
    art = """
    #######
    #.....#
    #..?..#
    #.....#
    #.....#
    #######
    """
    assert frontiers(art, params=PARAMS) == []  # 4 cells = 0.2 m < 0.3 m
    small = FrontierParams(min_size_m=0.1, blacklist_radius_m=0.1)
    (f,) = frontiers(art, params=small)
    assert f.cells_m.shape[0] == 4  # the unknown cell's 4-neighbours, one diagonal ring


def test_unknown_outside_the_room_and_wall_slivers_make_no_frontier() -> None:
    art = """
    oooooooo
    ########
    #......?
    #?.....o
    #......o
    ########
    """
    # "?" at the right edge: inside the room but next to a wall cell (sliver); "?" at the
    # left: a sliver too; "o": outside the room
    assert frontiers(art, params=FrontierParams(min_size_m=0.0, blacklist_radius_m=0.1)) == []


def test_blacklisted_goals_remove_their_frontier_cells() -> None:
    data, room = grid(CORRIDOR)
    mask = frontier_mask(data, room, (0.0, 0.0), RES_M, PARAMS)
    assert mask.sum() == 6
    (f,) = frontiers(CORRIDOR)
    assert frontiers(CORRIDOR, blacklist_m=[f.centroid_m]) == []
    # a goal elsewhere leaves it alone
    assert len(frontiers(CORRIDOR, blacklist_m=[(0.1, 0.1)])) == 1


TWO_ROOMS = """
######################
#.........#..........#
#.........#.????.....#
#.........#.????.....#
#.........#.????.....#
#.????....#..........#
#.????....#..........#
#.????....#..........#
#....................#
#....................#
######################
"""


def test_the_nearest_frontier_is_nearest_by_travel_time_not_distance() -> None:
    data, _ = grid(TWO_ROOMS)
    robot = (0.475, 0.425)  # left room, against the dividing wall (x 0.5..0.55)
    found = frontiers(TWO_ROOMS)
    assert len(found) == 2
    targets = with_targets(found, travel_fn(data, robot))
    by_x = sorted(targets, key=lambda f: f.centroid_m[0])
    left, right = by_x
    def closest_m(f):
        return float(np.linalg.norm(f.cells_m - robot, axis=1).min())

    assert closest_m(right) < closest_m(left)  # just across the wall
    assert left.travel_s < right.travel_s  # but the way round is longer
    assert nearest_frontier(targets) is left


def test_unreachable_frontiers_are_dropped() -> None:
    art = """
    #########
    #...#...#
    #...#.??#
    #...#.??#
    #...#...#
    #########
    """
    data, _ = grid(art)
    found = frontiers(art, params=FrontierParams(0.1, 0.1))
    assert len(found) == 1
    assert with_targets(found, travel_fn(data, (0.1, 0.1))) == []
    assert nearest_frontier([]) is None


def test_verification_viewpoints_skip_tried_ones_and_the_nearest_is_chosen() -> None:
    vps = verification_viewpoints((1.0, 1.0), 0.5)
    assert vps.shape == (8, 2)
    assert np.allclose(np.linalg.norm(vps - 1.0, axis=1), 0.5)
    left = verification_viewpoints((1.0, 1.0), 0.5, tried_m=[(1.5, 1.0), (0.55, 1.0)])
    assert left.shape == (6, 2)
    assert not any(np.allclose(v, (1.5, 1.0)) for v in left)

    def euclid(p):
        return np.linalg.norm(np.asarray(p) - (3.0, 1.0), axis=1)

    i, t = nearest_point(vps, euclid)
    assert np.allclose(vps[i], (1.5, 1.0)) and t == pytest.approx(1.5)
    assert nearest_point(vps, lambda p: np.full(len(p), np.inf)) is None
    assert nearest_point(np.zeros((0, 2)), euclid) is None
