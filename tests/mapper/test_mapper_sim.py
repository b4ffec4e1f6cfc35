"""Mapper core on scans from the PyBullet simulator (paper_fig10), against its ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

pytest.importorskip("pybullet")
sim_scenario = pytest.importorskip("sim.scenario")
sim_world = pytest.importorskip("sim.world")
sim_robot = pytest.importorskip("sim.robot")

from services.mapper.core import (  # noqa: E402
    MapperConfig,
    MapperCore,
    free_space_iou,
    occupied_precision,
)
from services.mapper.core.synthetic import SegmentWorld  # noqa: E402

from .conftest import INSIDE_POSES, OUTSIDE_POSES  # noqa: E402

CLOSET_CENTRE = (5.0, 4.3)


@pytest.fixture(scope="module")
def sim():
    scenario = sim_scenario.load_scenario("paper_fig10")
    world = sim_world.World(scenario, texture_px=32)
    try:
        robot = sim_robot.SimRobot(world, np.random.default_rng(7), gait=False)
        yield scenario, world, robot
    finally:
        world.close()


def _map_from(sim, poses):
    scenario, _, robot = sim
    lrf = scenario.sensors.lrf
    core = MapperCore(scenario.room.outline_m, MapperConfig(robot_radius_m=scenario.robot.radius_m))
    for pose in poses:
        ranges = robot.scan(pose)
        res = core.integrate_scan(*pose, ranges, robot.lrf.angle_min_rad,
                                  robot.lrf.angle_increment_rad, lrf.range_min_m,
                                  lrf.range_max_m, angle_max_rad=robot.lrf.angle_max_rad)
        assert res.accepted
    return core


def _truth_on(core, world):
    """The simulator's ground truth resampled onto the mapper's grid (cell centres align)."""
    gt = world.ground_truth_occupancy(core.geometry.resolution_m)
    vals = gt.values_at(*core.geometry.centre_grids())
    return vals == sim_world.OCC_FREE, vals == sim_world.OCC_OCCUPIED


def test_full_sensing_matches_simulator_ground_truth(sim):
    _, world, _ = sim
    core = _map_from(sim, OUTSIDE_POSES + INSIDE_POSES)
    m = core.occupancy_map()
    truth_free, truth_occ = _truth_on(core, world)
    assert free_space_iou(m, truth_free, core.room_mask) >= 0.95
    assert occupied_precision(m, truth_occ, core.room_mask) >= 0.9
    assert core.unknown_regions(world.scenario.robot.start_m)[0] == []


def test_unobserved_closet_is_the_one_unknown_region(sim):
    scenario, world, _ = sim
    core = _map_from(sim, OUTSIDE_POSES)
    regions, stats = core.unknown_regions(scenario.robot.start_m)
    assert len(regions) == 1, stats
    # Truth: free cells never in line of sight of any scan (analytic, from the sim's geometry).
    truth_free, _ = _truth_on(core, world)
    polys = [o.corners_m for o in world.obstacles_at(scenario.sensors.lrf.height_m)]
    analytic = SegmentWorld(scenario.room.outline_m, tuple(polys))
    hidden = truth_free & ~analytic.visible(core.geometry, OUTSIDE_POSES) & core.room_mask
    labels, _ = ndimage.label(hidden, np.ones((3, 3), bool))
    ix, iy, _ = core.geometry.world_to_cell(np.array([CLOSET_CENTRE]))
    truth_area = np.count_nonzero(labels == labels[iy[0], ix[0]]) * core.geometry.resolution_m**2
    assert 3.8 < truth_area < 4.1
    assert abs(regions[0].area_m2 - truth_area) <= 0.1 * truth_area
    assert regions[0].mask[iy[0], ix[0]]
