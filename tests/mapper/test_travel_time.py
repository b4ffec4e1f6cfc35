"""Travel times against geometric references (straight lines, a detour around a wall)."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from services.mapper.core import (
    GridGeometry,
    TravelTimeField,
    shortest_path,
    travel_time_matrix,
)
from services.mapper.core.synthetic import SegmentWorld, box_polygon, wall_polygon

from .conftest import ROOM

RES = 0.05
V = 0.25
RADIUS = 0.3


def _map(*obstacles):
    world = SegmentWorld(ROOM, obstacles)
    return world.ground_truth_map(GridGeometry.from_polygon(ROOM, RES, 0.5))


@pytest.fixture(scope="module")
def empty_field():
    return TravelTimeField(_map(), RADIUS)


def _cell_centres(field, pts):
    ix, iy, _ = field.geometry.world_to_cell(pts)
    return field.geometry.cell_centres(ix, iy)


def test_empty_room_times_are_straight_line_over_speed(empty_field):
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(0.4, 6.6, 40), rng.uniform(0.4, 5.1, 40)])
    b = np.column_stack([rng.uniform(0.4, 6.6, 30), rng.uniform(0.4, 5.1, 30)])
    t = empty_field.travel_time_matrix(a, b, V)
    ca, cb = _cell_centres(empty_field, a), _cell_centres(empty_field, b)
    d_ref = np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=2)
    err_m = t * V - d_ref
    assert np.all(err_m >= -1e-9)  # a grid path is never shorter than the straight line
    assert np.all(err_m <= RES * d_ref + 1e-9)  # within one cell per metre


def test_worst_angle_8_vs_16_connectivity():
    m = _map()
    a = np.array([[0.525, 0.525]])
    b = a + 5.0 * np.array([[math.cos(math.radians(22.5)), math.sin(math.radians(22.5))]])
    d_ref = float(np.linalg.norm(_cell_centres(TravelTimeField(m, RADIUS), b) - a))
    d16 = TravelTimeField(m, RADIUS, connectivity=16).distance_matrix_m(a, b)[0, 0]
    d8 = TravelTimeField(m, RADIUS, connectivity=8).distance_matrix_m(a, b)[0, 0]
    assert d16 <= d_ref * 1.03  # 16-connected: <= 2.7 % longer
    assert d8 >= d_ref * 1.07  # 8-connected: ~8 % longer, more than a cell per metre


def test_detour_around_a_partition_matches_geometry():
    # Partition from the bottom wall up to y = 3.5; going from left to right means passing
    # around its top end, at the robot radius from the occupied cells.
    m = _map(wall_polygon((3.5, 0.0), (3.5, 3.5), 0.1))
    field = TravelTimeField(m, RADIUS)
    a, b = np.array([[2.0, 1.0]]), np.array([[5.0, 1.2]])
    d = field.distance_matrix_m(a, b)[0, 0]
    # Reference: shortest curve around the occupied cell centres' hull grown by the radius.
    occ_top = np.array([[3.475, 3.475], [3.525, 3.475]])
    ang = np.linspace(0.0, math.pi, 721)
    arc = np.concatenate([c + RADIUS * np.column_stack([np.cos(ang), np.sin(ang)])
                          for c in occ_top])
    ca, cb = _cell_centres(field, a)[0], _cell_centres(field, b)[0]
    hull = ConvexHull(np.vstack([ca, cb, arc]))
    pts = hull.points[hull.vertices]
    perimeter = float(np.sum(np.linalg.norm(pts - np.roll(pts, 1, axis=0), axis=1)))
    d_ref = perimeter - float(np.linalg.norm(ca - cb))
    assert d_ref > 6.0  # a real detour (the straight line is 3 m)
    assert d_ref - 1e-9 <= d <= d_ref + RES * d_ref
    path = field.shortest_path(a[0], b[0])
    assert path is not None and path[:, 1].max() >= 3.475 + RADIUS - 1e-6
    assert math.isclose(float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))), d,
                        rel_tol=1e-9)


def test_enclosed_point_is_unreachable():
    # A closed 1.6 x 1.6 m box of walls: inside is traversable but not connected to outside.
    walls = [wall_polygon((4.0, 1.0), (5.6, 1.0), 0.1), wall_polygon((5.6, 1.0), (5.6, 2.6), 0.1),
             wall_polygon((5.6, 2.6), (4.0, 2.6), 0.1), wall_polygon((4.0, 2.6), (4.0, 1.0), 0.1)]
    field = TravelTimeField(_map(*walls), RADIUS)
    inside = np.array([[4.8, 1.8], [4.75, 1.7]])
    outside = np.array([[1.0, 1.0], [2.0, 4.0]])
    t = field.travel_time_matrix(inside, outside, V)
    assert np.all(np.isinf(t))
    assert np.all(np.isfinite(field.travel_time_matrix(inside, inside, V)))
    assert field.shortest_path(inside[0], outside[0]) is None
    assert not field.reachable_mask(outside[0])[field.geometry.world_to_cell(inside)[1][0],
                                                field.geometry.world_to_cell(inside)[0][0]]


def test_nan_and_off_map_points_give_inf_and_a_warning(empty_field, caplog):
    a = np.array([[1.0, 1.0], [np.nan, 2.0], [100.0, 1.0]])
    b = np.array([[2.0, 2.0], [3.0, np.inf]])
    field = TravelTimeField(empty_field.map, RADIUS)
    with caplog.at_level(logging.WARNING, logger="services.mapper.core.travel_time"):
        t = field.travel_time_matrix(a, b, V)
    assert t.shape == (3, 2)
    assert np.isfinite(t[0, 0])
    assert np.all(np.isinf(t[1:, :])) and np.all(np.isinf(t[:, 1]))
    assert "NaN" in caplog.text
    assert field.counters.points_nan == 2 and field.counters.points_off_map == 1


def test_points_in_obstacles_snap_within_tolerance_else_inf():
    m = _map(box_polygon((3.0, 3.0), (1.0, 1.0)))
    field = TravelTimeField(m, RADIUS, snap_tolerance_m=0.2)
    near = np.array([[3.0, 2.25]])  # 0.25 m below the box: in the inflation band, 0.1 m from ok
    deep = np.array([[3.0, 3.0]])  # box centre: 0.8 m from traversable space
    other = np.array([[1.0, 1.0]])
    assert np.isfinite(field.travel_time_matrix(near, other, V)[0, 0])
    assert np.isinf(field.travel_time_matrix(deep, other, V)[0, 0])
    assert field.counters.points_snapped >= 1 and field.counters.points_blocked == 1


def test_set_matrix_is_min_over_pairs(empty_field):
    rng = np.random.default_rng(1)
    sets = [np.column_stack([rng.uniform(0.5, 6.5, k), rng.uniform(0.5, 5.0, k)])
            for k in (1, 3, 4)]
    got = empty_field.set_distance_matrix_m(sets, sets[::-1])
    for i, sa in enumerate(sets):
        for j, sb in enumerate(sets[::-1]):
            assert math.isclose(got[i, j], empty_field.distance_matrix_m(sa, sb).min(),
                                rel_tol=1e-12, abs_tol=1e-12)


def test_unknown_is_free_option():
    m = _map()
    data = np.array(m.data)
    data[:, 70:74] = -1  # an unknown band across the whole room
    from services.mapper.core import OccupancyMap
    band = OccupancyMap(m.geometry, data)
    a, b = [[1.0, 2.0]], [[6.0, 2.0]]
    assert np.isinf(travel_time_matrix(band, a, b, V, RADIUS)[0, 0])
    t = travel_time_matrix(band, a, b, V, RADIUS, unknown_is_free=True)[0, 0]
    assert math.isclose(t * V, 5.0, abs_tol=1e-9)


def test_library_functions_and_errors(empty_field):
    m = empty_field.map
    t = travel_time_matrix(m, [[1.0, 1.0]], [[4.0, 1.0]], V, RADIUS)
    assert math.isclose(t[0, 0], 3.0 / V, rel_tol=1e-9)
    assert travel_time_matrix(empty_field, [[1.0, 1.0]], [[4.0, 1.0]], V, RADIUS)[0, 0] == t[0, 0]
    p = shortest_path(m, (1.0, 1.0), (4.0, 1.0), RADIUS)
    assert p.shape == (2, 2) and np.allclose(p, [[1.025, 1.025], [4.025, 1.025]])
    assert travel_time_matrix(m, np.zeros((0, 2)), [[1.0, 1.0]], V, RADIUS).shape == (0, 1)
    with pytest.raises(ValueError):
        travel_time_matrix(empty_field, [[1.0, 1.0]], [[4.0, 1.0]], V, 0.5)
    for bad_v in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            travel_time_matrix(empty_field, [[1.0, 1.0]], [[4.0, 1.0]], bad_v, RADIUS)
    with pytest.raises(ValueError):
        empty_field.travel_time_matrix(np.zeros((3, 3)), [[1.0, 1.0]], V)
    # max_time_s bounds the search: farther pairs are inf.
    bounded = empty_field.travel_time_matrix([[1.0, 1.0]], [[2.0, 1.0], [6.0, 1.0]], V,
                                             max_time_s=10.0)
    assert np.isfinite(bounded[0, 0]) and np.isinf(bounded[0, 1])


def test_all_unknown_map_gives_inf_not_an_error():
    from services.mapper.core import OccupancyMap, find_unknown_regions
    m = _map()
    blank = OccupancyMap(m.geometry, np.full(m.geometry.shape, -1, np.int8))
    field = TravelTimeField(blank, RADIUS)
    assert field.n_nodes == 0
    assert np.all(np.isinf(field.travel_time_matrix([[1.0, 1.0]], [[2.0, 2.0]], V)))
    assert field.shortest_path((1.0, 1.0), (2.0, 2.0)) is None
    regions, stats = find_unknown_regions(blank, ROOM, (1.0, 1.0), field=field)
    assert regions == [] and stats.robot_invalid
