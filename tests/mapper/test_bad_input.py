"""Bad scans and bad beams: ignored or rejected, counted, logged once, never a crash."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from services.mapper.core import LogOddsGrid

from .conftest import ROOM

POSE = (2.0, 2.5, 0.3)


@pytest.fixture
def grid() -> LogOddsGrid:
    return LogOddsGrid.from_polygon(ROOM)


@pytest.fixture
def scan(world):
    return world.scan(*POSE, np.random.default_rng(5))


def _with(scan, idx, value):
    out = dict(scan)
    r = np.array(scan["ranges_m"], dtype=np.float64)
    r[idx] = value
    out["ranges_m"] = r
    return out


def test_nan_negative_and_short_beams_are_ignored_and_counted(scan, caplog):
    idx = np.arange(100, 400, 3)
    grids = []
    for value in (np.nan, -1.0, -np.inf, 0.05):
        g = LogOddsGrid.from_polygon(ROOM)
        with caplog.at_level(logging.WARNING, logger="services.mapper.core.occupancy_grid"):
            res = g.integrate_scan(*POSE, **_with(scan, idx, value))
        assert res.accepted and res.n_ignored == idx.size
        grids.append(g)
    # Each kind of bad beam is simply absent: all four grids are identical.
    assert len({g.digest() for g in grids}) == 1
    c = [g.counters for g in grids]
    assert c[0].beams_nan == idx.size and c[1].beams_negative == idx.size
    assert c[2].beams_negative == idx.size and c[3].beams_below_min == idx.size
    assert "NaN" in caplog.text


def test_inf_beams_clear_to_range_max(scan):
    g = LogOddsGrid.from_polygon(ROOM)
    res = g.integrate_scan(*POSE, **_with(scan, slice(None), np.inf))
    assert res.accepted and res.n_hit == 0 and res.n_max_range == 1081
    ros = g.to_ros_occupancy()
    assert np.count_nonzero(ros >= 50) == 0 and np.count_nonzero(ros == 40) > 1000


def test_warning_is_logged_once_then_counted(grid, caplog):
    with caplog.at_level(logging.DEBUG, logger="services.mapper.core.occupancy_grid"):
        for _ in range(3):
            res = grid.integrate_scan(*POSE, np.array([]), -1.0, 0.01, 0.1, 10.0)
            assert not res.accepted and res.reason == "empty"
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert grid.counters.scans_rejected_empty == 3 and grid.counters.scans_received == 3


def test_empty_scan_leaves_grid_unchanged(grid):
    before = grid.digest()
    assert grid.integrate_scan(*POSE, [], 0.0, 0.01, 0.1, 10.0).reason == "empty"
    assert grid.digest() == before


def test_angle_mismatch_is_rejected(grid, scan):
    good = dict(scan)
    bad = dict(scan, angle_max_rad=scan["angle_min_rad"] + 1081 * scan["angle_increment_rad"]
               + 0.01)
    assert grid.integrate_scan(*POSE, **bad).reason == "angles"
    assert grid.counters.scans_rejected_angles == 1
    assert np.all(grid.to_ros_occupancy() == -1)
    assert grid.integrate_scan(*POSE, **good).accepted
    # A scan whose length does not match its angles (a beam dropped) is rejected too.
    short = dict(scan, ranges_m=scan["ranges_m"][:-5])
    assert grid.integrate_scan(*POSE, **short).reason == "angles"


@pytest.mark.parametrize("pose", [(50.0, 2.5, 0.0), (-3.0, -3.0, 1.0), (math.nan, 1.0, 0.0),
                                  (1.0, 1.0, math.inf), (None, 1.0, 0.0)])
def test_pose_far_outside_or_invalid_is_rejected(grid, scan, pose):
    res = grid.integrate_scan(*pose, **scan)
    assert not res.accepted and res.reason == "pose"
    assert grid.counters.scans_rejected_pose == 1
    assert np.all(grid.to_ros_occupancy() == -1)


def test_pose_in_the_margin_outside_the_room_is_accepted(grid, world):
    # Just outside the room (e.g. in the doorway), still on the grid: fine.
    scan = world.scan(-0.2, 2.75, 0.0, None)
    assert grid.integrate_scan(-0.2, 2.75, 0.0, **scan).accepted


@pytest.mark.parametrize("ranges", [np.ones((2, 3)), np.array(["a", "b"]), np.array(5.0)])
def test_malformed_ranges_are_rejected(grid, ranges):
    res = grid.integrate_scan(*POSE, ranges, 0.0, 0.01, 0.1, 10.0)
    assert not res.accepted and res.reason == "shape"


@pytest.mark.parametrize("params", [(0.0, 0.0, 0.1, 10.0), (0.0, math.nan, 0.1, 10.0),
                                    (0.0, 0.01, 5.0, 1.0), (0.0, 0.01, -1.0, 1.0),
                                    (math.inf, 0.01, 0.1, 10.0), ("x", 0.01, 0.1, 10.0),
                                    (None, 0.01, 0.1, 10.0)])
def test_bad_scan_parameters_are_rejected(grid, params):
    res = grid.integrate_scan(*POSE, np.ones(10), *params)
    assert not res.accepted and res.reason == "params"


def test_float32_ranges_and_lists_are_accepted(scan):
    a = LogOddsGrid.from_polygon(ROOM)
    b = LogOddsGrid.from_polygon(ROOM)
    r32 = scan["ranges_m"].astype(np.float32)
    a.integrate_scan(*POSE, **dict(scan, ranges_m=r32))
    b.integrate_scan(*POSE, **dict(scan, ranges_m=[float(v) for v in r32]))
    assert a.digest() == b.digest()
    assert a.counters.as_dict()["beams_received"] == 1081
