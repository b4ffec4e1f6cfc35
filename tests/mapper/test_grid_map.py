"""ROS OccupancyGrid conventions: to/from message fields, malformed maps, the mapper core."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from services.mapper.core import (
    GridGeometry,
    MapFormatError,
    MapperConfig,
    MapperCore,
    OccupancyMap,
    from_ros_occupancy,
)

from .conftest import INSIDE_POSES, OUTSIDE_POSES, ROOM


def test_round_trip_through_message_fields(full_grid):
    m = full_grid.to_map()
    f = m.ros_fields()
    assert f["data"].dtype == np.int8 and f["data"].shape == (f["width"] * f["height"],)
    back = from_ros_occupancy(list(f["data"]), f["width"], f["height"], f["resolution_m"],
                              f["origin_x_m"], f["origin_y_m"])
    assert back.geometry == m.geometry and np.array_equal(back.data, m.data)
    # Row 0 of the flat data is the bottom row (y = origin), as in nav_msgs/OccupancyGrid.
    assert np.array_equal(f["data"][: f["width"]], m.data[0])
    values = set(np.unique(m.data).tolist())
    assert -1 in values and values <= set(range(-1, 101))


def test_malformed_maps_raise_map_format_error():
    with pytest.raises(MapFormatError):
        from_ros_occupancy([0] * 5, 2, 3, 0.05, 0.0, 0.0)
    with pytest.raises(MapFormatError):
        from_ros_occupancy([0] * 6, 2, 3, 0.0, 0.0, 0.0)
    with pytest.raises(MapFormatError):
        from_ros_occupancy([0] * 6, 2, 3, 0.05, math.nan, 0.0)
    with pytest.raises(MapFormatError):
        from_ros_occupancy([0] * 6, 2, 3, 0.05, 0.0, 0.0, origin_yaw_rad=0.5)
    with pytest.raises(MapFormatError):
        from_ros_occupancy(np.zeros(6, dtype=float), 2, 3, 0.05, 0.0, 0.0)
    with pytest.raises(MapFormatError):
        OccupancyMap(GridGeometry(0.0, 0.0, 0.05, 2, 3), np.zeros((2, 3), np.int8))
    with pytest.raises(MapFormatError):
        GridGeometry.from_polygon([[0, 0], [1, 1]])
    with pytest.raises(MapFormatError):
        from_ros_occupancy([0] * 6, math.nan, 3, 0.05, 0.0, 0.0)
    with pytest.raises(MapFormatError):
        from_ros_occupancy([0] * 6, 2, 3, "x", 0.0, 0.0)


def test_out_of_range_values_are_repaired_and_logged(caplog):
    with caplog.at_level(logging.WARNING, logger="services.mapper.core.grid_map"):
        m = from_ros_occupancy(np.array([-1, 0, 100, -7, 120, 50], dtype=np.int16), 3, 2,
                               0.05, 0.0, 0.0)
    assert m.data.tolist() == [[-1, 0, 100], [-1, 100, 50]]
    assert "1 values < -1" in caplog.text and "1 values > 100" in caplog.text
    assert m.occupied_mask().tolist() == [[False, False, True], [False, True, True]]
    assert m.free_mask().tolist() == [[False, True, False], [False, False, False]]


def test_mapper_core_end_to_end(world):
    core = MapperCore(ROOM, MapperConfig())
    rng = np.random.default_rng(0)
    for pose in OUTSIDE_POSES:
        assert core.integrate_scan(*pose, **world.scan(*pose, rng)).accepted
    assert core.version == len(OUTSIDE_POSES)
    first = core.occupancy_map()
    assert core.occupancy_map() is first  # cached per version
    regions, _ = core.unknown_regions((0.6, 2.75))
    assert len(regions) == 1 and 3.6 < regions[0].area_m2 < 4.4
    assert not core.integrate_scan(*OUTSIDE_POSES[0], [], 0.0, 0.01, 0.1, 10.0).accepted
    assert core.occupancy_map() is first  # a rejected scan changes nothing
    for pose in INSIDE_POSES:
        core.integrate_scan(*pose, **world.scan(*pose, rng))
    assert core.unknown_regions((0.6, 2.75))[0] == []
    counters = core.counters()
    assert counters["scans_integrated"] == len(OUTSIDE_POSES) + len(INSIDE_POSES)
    assert counters["scans_rejected_empty"] == 1


def test_finite_rows_equals_all_finite_per_row():
    """``finite_rows`` is ``np.all(np.isfinite(pts), axis=1)``, NaN and +-inf in either
    column, and empty arrays."""
    from services.mapper.core.grid_map import finite_rows

    rng = np.random.default_rng(2)
    for n in (0, 1, 7, 1000):
        pts = rng.uniform(-5.0, 5.0, (n, 2))
        if n:
            bad = rng.uniform(size=(n, 2)) < 0.2
            pts[bad] = rng.choice([np.nan, np.inf, -np.inf], int(bad.sum()))
        np.testing.assert_array_equal(finite_rows(pts), np.all(np.isfinite(pts), axis=1))
