"""The planner plans with the clearance the robot enforces (one declared radius and margin).

The map is what the LRF sees (a slice at its height: table legs, not table tops); every
path the executive would send from the start to a reachable point must pass the simulated
robot's own check (swept disc of ``RobotSpec.refuse_radius_m`` against the true geometry,
table tops included). Generated rooms 1001 and 1008 are ones where the robot's former check
(0.25 m, the planner's inflation less 0.05 m) refused such paths by a few millimetres.
"""

from __future__ import annotations

import numpy as np
import pytest

from services.bus import codec, schema
from services.planner.node import build_handler
from sim.random_room import generate_room
from sim.robot import SimRobot
from sim.scenario import load_scenario
from sim.scenario_io import write_scenario
from sim.world import World


def _map_msg(gt):
    data = np.where(gt.data < 0, 100, gt.data).astype(np.int8)
    info = codec.make("nav_msgs/msg/MapMetaData", resolution=gt.resolution_m,
                      width=data.shape[1], height=data.shape[0], origin=codec.make(
                          "geometry_msgs/msg/Pose", position=codec.make(
                              "geometry_msgs/msg/Point", x=gt.origin_m[0], y=gt.origin_m[1]),
                          orientation=codec.make("geometry_msgs/msg/Quaternion", w=1.0)))
    return codec.make(schema.MAP.type, info=info, data=data.ravel())


@pytest.mark.parametrize("room", ["paper_fig10", 1001, 1008])
def test_every_planned_path_is_one_the_robot_accepts(room, tmp_path) -> None:
    if isinstance(room, int):
        scenario = str(write_scenario(generate_room(room), tmp_path / f"room_{room}.toml"))
    else:
        scenario = room
    sc = load_scenario(scenario)
    ex = build_handler(["--scenario", scenario, "--loss", "none"])
    with World(sc, texture_px=32) as world:
        lrf_slice = world.ground_truth_occupancy(0.05, sc.sensors.lrf.height_m)
        ex.world.update("/map", _map_msg(lrf_slice))
        robot = SimRobot(world, np.random.default_rng(0))
        assert robot.check_radius_m == pytest.approx(sc.robot.radius_m
                                                     - sc.robot.clearance_margin_m)
        field = ex.world.field()
        ok = np.flatnonzero(field.traversable.ravel())
        rng = np.random.default_rng(5)
        targets = field.node_positions_m(np.arange(field.traversable.sum()))
        picks = targets[rng.choice(len(targets), 60, replace=False)]
        refused, planned = [], 0
        start = tuple(sc.robot.start_m)
        for target in picks:
            path = ex._path(start, (float(target[0]), float(target[1])))
            if path is None:
                continue
            planned += 1
            why = robot.plan_check(path.tolist())
            if why is not None:
                refused.append(why)
        assert ok.size and planned >= 40
        assert refused == []


def test_a_robot_the_map_filled_in_around_still_plans_and_walks_out(tmp_path) -> None:
    """Standing close to something first mapped on arrival (a floor box seen from beside
    it; here a wall 0.03 m away, deep inside the planner's 0.3 m inflation): travel from
    there is inf, so the planner plans from the first step out of it and the walked path
    starts with that step (the robot used to drop every group and go home)."""
    sc = load_scenario("paper_fig10")
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    with World(sc, texture_px=32) as world:
        ex.world.update("/map", _map_msg(world.ground_truth_occupancy(0.05, 0.3)))
    wall_x = 4.1  # W1, the closet's west wall, from y 3.1 to 5.5
    robot = (wall_x - 0.05 - 0.03, 4.5)  # 0.03 m from the wall's face
    fld = ex.world.field()
    assert not np.isfinite(fld.travel_time_matrix([robot], [(2.0, 2.75)], 0.62)[0, 0])
    step = ex.world.escape_xy(robot)
    assert step is not None and 0.0 < np.hypot(step[0] - robot[0], step[1] - robot[1]) <= 0.35
    assert np.isfinite(fld.travel_time_matrix([step], [(2.0, 2.75)], 0.62)[0, 0])
    path = ex.world.walk_path(robot, (2.0, 2.75))
    assert path is not None and tuple(path[0]) == pytest.approx(step)
    assert ex.world.escape_xy((2.0, 2.75)) is None  # free space: no step
