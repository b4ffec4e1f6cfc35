"""Occupancy grid: accuracy against analytic ground truth, determinism, the beam model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.mapper.core import (
    GridGeometry,
    LogOddsGrid,
    LogOddsParams,
    free_space_iou,
    occupied_precision,
    polygon_mask,
)

from .conftest import INSIDE_POSES, OUTSIDE_POSES, ROOM, build_grid


def test_full_coverage_matches_ground_truth(world, full_grid):
    m = full_grid.to_map()
    truth_free, truth_occ = world.ground_truth(full_grid.geometry)
    room = polygon_mask(full_grid.geometry, ROOM)
    assert free_space_iou(m, truth_free, room) >= 0.95
    assert occupied_precision(m, truth_occ) >= 0.9
    # Almost every true free cell of the room was observed (a few shadowed cells remain).
    unseen = np.count_nonzero(m.unknown_mask() & truth_free & room)
    assert unseen < 0.01 * np.count_nonzero(truth_free & room)


def test_replay_is_bit_identical(world, full_grid):
    again = build_grid(world, OUTSIDE_POSES + INSIDE_POSES)
    assert again.digest() == full_grid.digest()
    assert np.array_equal(again.log_odds, full_grid.log_odds)
    assert np.array_equal(again.to_ros_occupancy(), full_grid.to_ros_occupancy())
    different = build_grid(world, OUTSIDE_POSES + INSIDE_POSES, seed=1)
    assert different.digest() != full_grid.digest()


def _one_beam_grid(r_m: float, **kw):
    """Grid 2 x 1 m at 0.1 m, sensor at the centre of cell (2, 4), one beam along +x."""
    geo = GridGeometry(0.0, 0.0, 0.1, 20, 10)
    grid = LogOddsGrid(geo, **kw)
    res = grid.integrate_scan(0.25, 0.45, 0.0, np.array([r_m]), 0.0, 0.01, 0.1, 1.0)
    return grid, res


def test_single_beam_clears_passed_cells_and_marks_end_cell():
    grid, res = _one_beam_grid(0.52)  # end at x = 0.77, marked point 0.82 -> cell 8
    assert res.accepted and res.n_hit == 1
    ros = grid.to_ros_occupancy()
    row = ros[4]
    assert row[8] == 70  # one hit: p = 0.70
    # cleared up to 0.77 - 0.05 = 0.72: cells 2..7 are one miss (p = 0.40)
    assert list(row[2:8]) == [40] * 6
    assert np.all(row[:2] == -1) and np.all(row[9:] == -1)
    assert np.all(np.delete(ros, 4, axis=0) == -1)


@pytest.mark.parametrize("policy", ["clear", "ignore"])
def test_no_return_beams(policy):
    for r in (np.inf, 1.0, 5.0):  # +inf, exactly range_max, beyond range_max
        grid, res = _one_beam_grid(r, max_range_policy=policy)
        assert res.accepted and res.n_hit == 0 and res.n_max_range == 1
        row = grid.to_ros_occupancy()[4]
        if policy == "clear":  # cleared up to range_max = 1.0 m: x 0.25..1.25 -> cells 2..12
            assert list(row[2:13]) == [40] * 11 and np.all(row[13:] == -1)
        else:
            assert np.all(grid.to_ros_occupancy() == -1)


def test_beam_leaving_the_grid_is_clipped_and_marks_nothing():
    geo = GridGeometry(0.0, 0.0, 0.1, 20, 10)
    grid = LogOddsGrid(geo)
    res = grid.integrate_scan(0.25, 0.45, 0.0, np.array([3.0]), 0.0, 0.01, 0.1, 5.0)
    assert res.accepted and res.n_hit == 0 and res.n_clipped == 1
    row = grid.to_ros_occupancy()[4]
    assert np.all(row[2:] == 40) and grid.counters.beams_clipped == 1


def test_hit_wins_over_miss_within_a_scan_and_log_odds_clamp():
    params = LogOddsParams()
    geo = GridGeometry(0.0, 0.0, 0.1, 20, 10)
    grid = LogOddsGrid(geo, params)
    # Two beams along +x: one marks cell 8, the other passes through it and marks cell 15.
    grid.integrate_scan(0.25, 0.45, 0.0, np.array([0.52, 1.22]), 0.0, 1e-9, 0.1, 5.0)
    assert grid.log_odds[4, 8] == params.hit and grid.log_odds[4, 15] == params.hit
    assert np.all(grid.log_odds[4, 9:15] == params.miss)
    for _ in range(9):
        grid.integrate_scan(0.25, 0.45, 0.0, np.array([0.52, 1.22]), 0.0, 1e-9, 0.1, 5.0)
    assert grid.log_odds[4, 8] == params.clamp_max == grid.log_odds[4, 15]
    assert np.all(grid.log_odds[4, 2:8] == params.clamp_min)
    assert np.all(grid.log_odds[4, 9:15] == params.clamp_min)
    ros = grid.to_ros_occupancy()[4]
    assert ros[8] == 97 and ros[3] == 12  # sigmoid(3.5), sigmoid(-2.0)


def test_sensor_offset_equals_shifted_pose(world):
    yaw = 0.7
    off_x, off_y, off_yaw = 0.2, -0.1, 0.3
    sx = 2.0 + math.cos(yaw) * off_x - math.sin(yaw) * off_y
    sy = 2.5 + math.sin(yaw) * off_x + math.cos(yaw) * off_y
    scan = world.scan(sx, sy, yaw + off_yaw, None)
    a = LogOddsGrid.from_polygon(ROOM)
    a.integrate_scan(2.0, 2.5, yaw, **scan, sensor_x_m=off_x, sensor_y_m=off_y,
                     sensor_yaw_rad=off_yaw)
    b = LogOddsGrid.from_polygon(ROOM)
    b.integrate_scan(sx, sy, yaw + off_yaw, **scan)
    assert a.digest() == b.digest()


def test_geometry_from_polygon_and_ros_conventions():
    geo = GridGeometry.from_polygon(ROOM, 0.05, 0.5)
    assert (geo.origin_x_m, geo.origin_y_m) == (-0.5, -0.5)
    assert geo.shape == (130, 160)  # (height, width): rows are y
    ix, iy, inside = geo.world_to_cell(np.array([[0.01, 0.01], [6.99, 5.49], [np.nan, 0.0]]))
    assert list(inside) == [True, True, False]
    assert (ix[0], iy[0]) == (10, 10) and (ix[1], iy[1]) == (149, 119)
    assert np.allclose(geo.cell_centres(10, 10), [0.025, 0.025])
