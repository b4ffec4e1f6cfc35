"""The planner's motion model against the simulated humanoid's clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.planner.core.motion import MotionModel, look_around_pans
from sim.robot import SimRobot
from sim.scenario import load_scenario
from sim.world import World


@pytest.fixture(scope="module")
def robot():
    with World(load_scenario("paper_fig10")) as world:
        yield SimRobot(world, np.random.default_rng(1))


def _model(r: SimRobot) -> MotionModel:
    return MotionModel(r.spec.v_robot_m_s, r.spec.yaw_rate_rad_s, 0.5, 6.0)


@pytest.mark.parametrize("path", [
    [(2.0, 2.75)],                                  # straight ahead
    [(0.5, 1.5)],                                   # turn right, walk
    [(1.5, 2.0), (2.5, 3.5), (1.0, 4.5)],           # three legs, turns between
    [(0.52, 2.75), (3.0, 1.0)],                     # a waypoint just beside the robot
])
def test_path_time_equals_the_simulators(robot, path):
    m = _model(robot)
    x, y, yaw = robot.pose
    est, final_yaw = m.path_s((x, y), yaw, np.array(path), end_yaw_rad=1.0)
    t0 = robot.clock.now_s
    list(robot.step_along(path))
    list(robot.rotate_to(1.0))
    assert robot.clock.now_s - t0 == pytest.approx(est, abs=1e-6)
    assert final_yaw == pytest.approx(1.0)
    list(robot.step_along([(0.5, 2.75)]))  # back to the start for the next case
    list(robot.rotate_to(0.0))


def test_turn_wraps_and_dwell_counts_pans():
    m = MotionModel(0.4, 0.8, 0.5, 6.0)
    assert m.turn_s(3.0, -3.0) == pytest.approx((2 * math.pi - 6.0) / 0.8)
    assert m.turn_s(math.nan, 1.0) == 0.0
    assert m.dwell_s("verify", 3) == 18.0 and m.dwell_s("observe", 0) == 0.5
    assert m.look_around_s(0.0, (-0.6, 0.0, 0.6)) == pytest.approx((0.6 + 0.6 + 0.6) / 0.8 + 1.5)


def test_look_around_spans_the_room_in_front_of_the_entrance() -> None:
    """Headings one field of view apart whose images together cover the sweep."""
    hfov = math.radians(60.0)
    pans = look_around_pans(hfov)
    assert pans == pytest.approx((-math.pi / 3, 0.0, math.pi / 3), abs=1e-6)
    assert max(pans) + hfov / 2 == pytest.approx(math.pi / 2, abs=1e-6)
    # the paper's room: +-0.6 rad pans are what a 128.75 deg sweep needs
    assert look_around_pans(hfov, 1.2 + hfov) == pytest.approx((-0.6, 0.0, 0.6), abs=1e-5)
    full = look_around_pans(hfov, 2 * math.pi)
    assert len(full) == 6 and bool(np.all(np.diff(full) <= hfov + 1e-6))
    assert look_around_pans(math.radians(200.0)) == (0.0,)  # one image already spans it
    with pytest.raises(ValueError):
        look_around_pans(0.0)


def test_start_headings_from_the_scenario() -> None:
    from services.planner.node import build_handler

    assert build_handler(["--scenario", "paper_fig10"]).mission.look_around_pan_rad == (
        -0.6, 0.0, 0.6)
    pans = build_handler(["--scenario", "room_closet"]).mission.look_around_pan_rad
    assert pans == pytest.approx((-math.pi / 3, 0.0, math.pi / 3), abs=1e-6)
