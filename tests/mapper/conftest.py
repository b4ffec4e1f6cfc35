"""Shared fixtures: an analytic replica of the paper's Fig. 10 room and scripted sensing."""

from __future__ import annotations

import numpy as np
import pytest

from services.mapper.core.occupancy_grid import LogOddsGrid
from services.mapper.core.synthetic import (
    FIG10_INSIDE_POSES,
    FIG10_OUTSIDE_POSES,
    FIG10_ROOM_M,
    SegmentWorld,
    paper_fig10_world,
)

ROOM = FIG10_ROOM_M
OUTSIDE_POSES = FIG10_OUTSIDE_POSES
INSIDE_POSES = FIG10_INSIDE_POSES


def build_grid(world: SegmentWorld, poses, seed: int = 0, **kwargs) -> LogOddsGrid:
    """Integrate one noisy 1081-beam scan per pose (sigma 1 cm, seeded)."""
    grid = LogOddsGrid.from_polygon(world.room_polygon_m, **kwargs)
    rng = np.random.default_rng(seed)
    for pose in poses:
        result = grid.integrate_scan(*pose, **world.scan(*pose, rng))
        assert result.accepted
    return grid


@pytest.fixture(scope="session")
def world() -> SegmentWorld:
    return paper_fig10_world()


@pytest.fixture(scope="session")
def full_grid(world: SegmentWorld) -> LogOddsGrid:
    return build_grid(world, OUTSIDE_POSES + INSIDE_POSES)


@pytest.fixture(scope="session")
def outside_grid(world: SegmentWorld) -> LogOddsGrid:
    return build_grid(world, OUTSIDE_POSES)
