"""Shared fixtures for the simulator tests: worlds are cheap after the first (textures cached)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.robot import SimRobot
from sim.scenario import Scenario, load_scenario
from sim.world import World


@pytest.fixture(scope="session")
def fig10() -> Scenario:
    """The paper's Fig. 10 scenario."""
    return load_scenario("paper_fig10")


@pytest.fixture(scope="module")
def fig10_world(fig10: Scenario):
    """A World of fig10 shared by a module's read-only tests (one robot body in it)."""
    with World(fig10) as world:
        robot = SimRobot(world, np.random.default_rng(0))
        yield world, robot


@pytest.fixture()
def fresh_robot(fig10: Scenario):
    """A World + SimRobot of fig10 for tests that move the robot."""
    with World(fig10) as world:
        yield SimRobot(world, np.random.default_rng(42))


@pytest.fixture(scope="session")
def ray_cast():
    """The brute-force 2-D ray caster below, as a fixture (tests/sim is not a package)."""
    return ray_cast_2d


def ray_cast_2d(
    obstacles_corners: list[np.ndarray], origin: np.ndarray, angles_rad: np.ndarray, max_m: float
) -> np.ndarray:
    """Brute-force 2-D ray casting against rectangle edges: range to the first hit or inf."""
    d = np.stack([np.cos(angles_rad), np.sin(angles_rad)], axis=1)
    best = np.full(len(angles_rad), np.inf)
    for corners in obstacles_corners:
        for k in range(4):
            a, b = corners[k], corners[(k + 1) % 4]
            e = b - a
            denom = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
            rhs = a - origin
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (rhs[0] * (-e[1]) - rhs[1] * (-e[0])) / denom
                s = (d[:, 0] * rhs[1] - d[:, 1] * rhs[0]) / denom
            ok = (np.abs(denom) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
            best = np.where(ok & (t < best), t, best)
    best[best > max_m] = np.inf
    return best
