"""The planner's motion model against the simulated humanoid's clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.planner.core.motion import MotionModel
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
