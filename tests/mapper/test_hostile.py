"""Hostile inputs to the mapper: far-future stamps, and scans of +-inf / NaN / negative ranges.

A status stamped far ahead of every sensor stamp is rejected (logged once, counted) and never
holds back a later, genuine acknowledgement; a scan whose beams are not valid returns never
erases a wall the map holds, whoever sent it and however often.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from services.bus import limits, schema
from services.bus.tf_buffer import Pose2D
from services.bus.zenoh_bus import Meta, Received
from services.mapper.core import LogOddsGrid
from services.mapper.core.grid_map import GridGeometry
from services.mapper.core.raytrace import open_fraction
from services.mapper.core.room import as_polygon, polygon_mask
from services.mapper.node import build_handler
from services.robot_io import messages
from services.robot_io.backend import CameraModel, LaserMount, PoseEvent, ScanEvent

from .conftest import ROOM

S = 1_000_000_000
LASER = LaserMount(0.0, 0.3)
CAMERA = CameraModel(64, 48, 50.0, 50.0, 32.0, 24.0, 1.4)
POSE = (2.0, 2.5, 0.3)


def _received(out) -> Received:
    return Received(out.topic, out.msg, Meta(out.topic.name, "", 0, 0))


def _sensors(stamp_ns: int) -> list[Received]:
    """The /tf and /scan robot_io publishes for one scan at ``stamp_ns`` (robot at 1, 2.75)."""
    pose = PoseEvent(stamp_ns, Pose2D(1.0, 2.75, 0.0), Pose2D(0.0, 0.0, 0.0))
    beams = np.full(1081, 3.0, dtype=np.float32)
    scan = ScanEvent(stamp_ns, beams, -2.356, 4.712 / 1080, 0.1, 10.0, 0.1)
    outs = [o for o in messages.pose_outputs(pose, LASER, CAMERA) if o.topic is schema.TF]
    return [_received(o) for o in [*outs, messages.scan_output(scan)]]


def _done(cmd_id: int, stamp_ns: int) -> Received:
    """A terminal (done) /robot/status whose last sensor and scan are at ``stamp_ns``."""
    out = messages.status(stamp_ns, cmd_id, "move", 2, "", stamp_ns, 1.0, None, stamp_ns, 0)
    return _received(out)


def _acks(outputs) -> list[int]:
    return [o.msg.last_scan_stamp.sec for o in outputs if o.topic is schema.REGIONS]


@pytest.mark.parametrize("forged_first", [False, True], ids=["after_sensors", "before_sensors"])
def test_future_status_is_rejected_and_never_blocks_acks(forged_first: bool, caplog) -> None:
    mapper = build_handler(["--scenario", "paper_fig10"])
    forged = _done(99, 10**6 * S)
    inputs = [*_sensors(1 * S), forged] if not forged_first else [forged, *_sensors(1 * S)]
    inputs += [_done(1, 1 * S), *_sensors(2 * S), _done(2, 2 * S)]
    outputs = []
    with caplog.at_level(logging.ERROR, logger="mapper"):
        for item in inputs:
            outputs += mapper.handle(item)
    assert _acks(outputs) == [1, 2]  # both genuine actions acknowledged, in order
    assert mapper.rejected["future_stamp"] == 1 and not mapper.acks
    assert sum("future_stamp" in r.getMessage() for r in caplog.records) == 1


def test_stamp_bound_follows_from_robot_io_bounds() -> None:
    assert limits.MAX_STAMP_AHEAD_NS == round(
        2 * (limits.MAX_PLANNING_CHARGE_S + limits.MAX_ACTION_S) * S)
    assert limits.stamp_ahead_problem(5 * S, None) is None  # nothing seen: cannot judge yet
    assert limits.stamp_ahead_problem(S + limits.MAX_STAMP_AHEAD_NS, S) is None
    assert "ahead" in limits.stamp_ahead_problem(2 * S + limits.MAX_STAMP_AHEAD_NS, S)


def test_far_future_scan_is_rejected() -> None:
    mapper = build_handler(["--scenario", "paper_fig10"])
    for item in _sensors(1 * S):
        mapper.handle(item)
    future = _sensors(10**6 * S)[-1]
    assert mapper.handle(future) == []
    assert mapper.rejected["future_stamp"] == 1 and mapper.seen_scan_ns == 1 * S


# --- scans ------------------------------------------------------------------------------
def _mapped_room(world) -> LogOddsGrid:
    grid = LogOddsGrid.from_polygon(ROOM)
    rng = np.random.default_rng(3)
    for _ in range(3):
        assert grid.integrate_scan(*POSE, **world.scan(*POSE, rng)).accepted
    return grid


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan, -1.0])
@pytest.mark.parametrize("range_max_m", [10.0, 1e6])
def test_invalid_or_no_return_beams_never_erase_walls(world, value, range_max_m) -> None:
    grid = _mapped_room(world)
    walls = grid.log_odds > 0
    unknown = ~grid.observed
    scan = dict(world.scan(*POSE, None), range_max_m=range_max_m)
    scan["ranges_m"] = np.full(len(scan["ranges_m"]), value)
    for _ in range(50):  # far more foreign scans than the walls have hits
        assert grid.integrate_scan(*POSE, **scan).accepted
    assert walls.sum() > 100
    assert np.all(grid.log_odds[walls] > 0), "a wall cell was cleared"
    behind = unknown & (~polygon_mask(grid.geometry, as_polygon(ROOM)) | _closet(grid))
    assert behind.sum() > 1000
    assert not np.any(grid.observed[behind]), "cells behind the walls were cleared"


def _closet(grid: LogOddsGrid) -> np.ndarray:
    """Cells inside the closet behind the partitions (x 4.15..5.85, y 3.15..5.45)."""
    g = grid.geometry
    x = g.origin_x_m + (np.arange(g.width) + 0.5) * g.resolution_m
    y = g.origin_y_m + (np.arange(g.height) + 0.5) * g.resolution_m
    return ((x[None, :] > 4.15) & (x[None, :] < 5.85)
            & (y[:, None] > 3.15) & (y[:, None] < 5.45))


def test_no_return_beams_still_clear_open_space(world) -> None:
    grid = LogOddsGrid.from_polygon(ROOM)  # nothing mapped yet: nothing to protect
    scan = world.scan(*POSE, None)
    scan["ranges_m"] = np.full(len(scan["ranges_m"]), np.inf)
    assert grid.integrate_scan(*POSE, **scan).n_max_range == len(scan["ranges_m"])
    assert np.count_nonzero(grid.to_ros_occupancy() == 40) > 1000


def test_open_fraction_stops_at_the_first_blocked_cell() -> None:
    geometry = GridGeometry(0.0, 0.0, 1.0, 10, 10)
    blocked = np.zeros(100, dtype=bool)
    blocked[0 * 10 + 5] = True  # cell (ix 5, iy 0)
    blocked[7 * 10 + 7] = True  # cell (7, 7) on the diagonal
    x1, y1 = np.array([9.5, 9.5, 0.5]), np.array([0.5, 9.5, 9.5])
    frac = open_fraction(geometry, 0.5, 0.5, x1, y1, blocked)
    assert frac == pytest.approx([4.5 / 9.0, 6.5 / 9.0, 1.0])
    blocked[0] = True  # the start cell itself
    assert np.all(open_fraction(geometry, 0.5, 0.5, x1, y1, blocked) == 0.0)
    assert math.isfinite(float(frac.sum()))
