"""Unknown regions: the closet behind the partition, and what must not be a region."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from scipy import ndimage

from services.mapper.core import (
    GridGeometry,
    OccupancyMap,
    RegionParams,
    TravelTimeField,
    find_unknown_regions,
    polygon_mask,
)
from services.mapper.core.synthetic import SegmentWorld

from .conftest import OUTSIDE_POSES, ROOM

START = (0.6, 2.75)


def test_closet_behind_partition_is_one_region(world, outside_grid):
    m = outside_grid.to_map()
    geo = m.geometry
    regions, stats = find_unknown_regions(m, ROOM, START)
    assert len(regions) == 1, stats
    r = regions[0]
    # Truth: the true free cells never in line of sight of a scan, connected to the closet.
    truth_free, _ = world.ground_truth(geo)
    hidden = truth_free & ~world.visible(geo, OUTSIDE_POSES) & polygon_mask(geo, ROOM)
    labels, _ = ndimage.label(hidden, np.ones((3, 3), bool))
    ix, iy, _ = geo.world_to_cell(np.array([[5.0, 4.3]]))
    truth_area = np.count_nonzero(labels == labels[iy[0], ix[0]]) * geo.resolution_m ** 2
    assert 3.8 < truth_area < 4.1  # the closet's inner 1.70 x 2.35 m
    assert abs(r.area_m2 - truth_area) <= 0.1 * truth_area
    assert 4.15 < r.centroid_m[0] < 5.85 and 3.15 < r.centroid_m[1] < 5.5
    # Entry points: reachable from the robot, next to the region's free boundary, spread out.
    field = TravelTimeField(m, 0.3)
    assert np.all(np.isfinite(field.travel_time_matrix([START], r.entry_points_m, 0.25)))
    frontier = m.free_mask() & ndimage.binary_dilation(r.mask, np.ones((3, 3), bool))
    fy, fx = np.nonzero(frontier)
    f_xy = geo.cell_centres(fx, fy)
    gaps = np.linalg.norm(r.entry_points_m[:, None, :] - f_xy[None, :, :], axis=2).min(axis=1)
    assert np.all(gaps <= RegionParams().entry_snap_m + geo.resolution_m)
    pair = np.linalg.norm(r.entry_points_m[:, None] - r.entry_points_m[None], axis=2)
    assert np.all(pair[~np.eye(len(pair), dtype=bool)] >= 0.25)
    # Entry points sit at the closet's doorway (x = 5.9, y 4.3..5.5), on the robot's side.
    assert np.all(np.abs(r.entry_points_m[:, 0] - 5.9) < 0.4)
    assert np.all(r.entry_points_m[:, 1] > 4.2)
    # Its outline encloses about its area.
    poly = r.outline_m(geo.resolution_m, m.origin_m)
    x, y = poly[:, 0], poly[:, 1]
    assert abs(0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))) - r.area_m2) < 0.3


def test_no_region_after_full_coverage(full_grid):
    regions, stats = find_unknown_regions(full_grid.to_map(), ROOM, START)
    assert regions == []
    assert stats.candidates == stats.dropped_small + stats.dropped_no_free_boundary


def _room_map() -> OccupancyMap:
    """Empty 7 x 5.5 m room, everything known: 0 free, 100 walls, -1 outside."""
    world = SegmentWorld(ROOM)
    return world.ground_truth_map(GridGeometry.from_polygon(ROOM, 0.05, 0.5))


def _edit(m: OccupancyMap, x0, x1, y0, y1, value) -> OccupancyMap:
    data = np.array(m.data)
    xs, ys = m.geometry.centre_grids()
    data[(xs > x0) & (xs < x1) & (ys > y0) & (ys < y1)] = value
    return OccupancyMap(m.geometry, data)


def test_unknown_block_in_open_space():
    m = _edit(_room_map(), 3.0, 4.0, 2.0, 3.0, -1)  # 1 x 1 m unknown block
    regions, _ = find_unknown_regions(m, ROOM, START)
    assert len(regions) == 1
    r = regions[0]
    assert math.isclose(r.area_m2, 1.0, rel_tol=1e-9)
    assert np.allclose(r.centroid_m, (3.5, 2.5), atol=1e-9)
    # ~4 m of boundary at 0.5 m spacing: about 8 entry points, all just outside the block.
    assert 6 <= len(r.entry_points_m) <= 10
    d_out = np.maximum(np.abs(r.entry_points_m - (3.5, 2.5)).max(axis=1) - 0.5, 0.0)
    assert np.all((d_out > 0) & (d_out <= 0.1))
    assert math.isclose(r.frontier_length_m, 0.05 * np.count_nonzero(
        m.free_mask() & ndimage.binary_dilation(r.mask, np.ones((3, 3), bool))))


def test_furniture_interior_is_not_a_region():
    # A 1.2 x 1.0 m cabinet seen from all sides: outline occupied, inside never seen.
    m = _edit(_room_map(), 2.0, 3.2, 2.0, 3.0, 100)
    m = _edit(m, 2.1, 3.1, 2.1, 2.9, -1)
    regions, stats = find_unknown_regions(m, ROOM, START)
    assert regions == [] and stats.dropped_no_free_boundary + stats.dropped_small >= 1


def test_sliver_along_a_wall_is_not_a_region():
    # 2 cells (0.1 m) wide, 4 m long = 0.4 m^2 of unknown along the bottom wall.
    m = _edit(_room_map(), 1.0, 5.0, 0.0, 0.1, -1)
    regions, _ = find_unknown_regions(m, ROOM, START)
    assert regions == []
    # Without the opening it would be one (the check is not vacuous).
    raw = RegionParams(opening_radius_m=0.0, obstacle_interior_m=0.0)
    assert len(find_unknown_regions(m, ROOM, START, params=raw)[0]) == 1


def test_small_shadow_is_dropped():
    m = _edit(_room_map(), 3.0, 3.4, 2.0, 2.4, -1)  # 0.16 m^2
    regions, stats = find_unknown_regions(m, ROOM, START)
    assert regions == [] and stats.dropped_small == 1
    kept = find_unknown_regions(m, ROOM, START, params=RegionParams(min_area_m2=0.1))[0]
    assert len(kept) == 1


def test_unknown_outside_the_room_does_not_count():
    m = _room_map()
    data = np.array(m.data)
    data[~polygon_mask(m.geometry, ROOM)] = -1  # the whole margin around the room unknown
    regions, stats = find_unknown_regions(OccupancyMap(m.geometry, data), ROOM, START)
    assert regions == [] and stats.candidates == 0


def test_region_the_robot_cannot_reach_is_dropped():
    # A walled-off pocket (no door) with an unknown area and some free space inside it.
    m = _edit(_room_map(), 4.0, 6.0, 1.0, 3.0, 100)
    m = _edit(m, 4.1, 5.9, 1.1, 2.9, 0)
    m = _edit(m, 4.2, 5.0, 1.2, 2.8, -1)
    regions, stats = find_unknown_regions(m, ROOM, START)
    assert regions == [] and stats.dropped_unreachable == 1
    inside = find_unknown_regions(m, ROOM, (5.5, 2.0))[0]
    assert len(inside) == 1


def test_invalid_robot_position_gives_no_regions(caplog):
    m = _edit(_room_map(), 3.0, 4.0, 2.0, 3.0, -1)
    for robot in ((math.nan, 1.0), (40.0, 40.0)):
        with caplog.at_level(logging.WARNING, logger="services.mapper.core.regions"):
            regions, stats = find_unknown_regions(m, ROOM, robot)
        assert regions == [] and stats.robot_invalid
    assert "robot position" in caplog.text


def test_bad_arguments():
    m = _room_map()
    with pytest.raises(ValueError):
        find_unknown_regions(m, None, START)
    with pytest.raises(ValueError):
        find_unknown_regions(m, None, START, room_mask=np.ones((3, 3), bool))
    with pytest.raises(ValueError):
        RegionParams(entry_spacing_m=0.0)
    with pytest.raises(ValueError):
        RegionParams(min_area_m2=math.nan)
