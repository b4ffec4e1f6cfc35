"""Where the camera looked (services.perception.core.coverage) against the simulator's room."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core.camera import CameraPose, Intrinsics
from services.perception.core.coverage import CoverageConfig, CoverageGrid
from tests.perception.sim_helpers import SimRig


@pytest.fixture(scope="module")
def looked():
    """paper_fig10's start look-around (three headings) rendered and added to a grid."""
    rig = SimRig("paper_fig10")
    grid = CoverageGrid()
    x, y = rig.scenario.robot.start_m
    try:
        for heading in (-0.6, 0.0, 0.6):
            rgb, depth, pose = rig.frame((x, y, heading), 0.0, np.random.default_rng(0))
            assert grid.add_view(depth, rig.intr, pose) > 0
        yield rig.scenario, grid
    finally:
        rig.close()


def test_the_objects_in_view_are_looked_at(looked) -> None:
    scenario, grid = looked
    for obj in scenario.objects:  # A, B, C on tables, all within the look-around
        assert grid.looked_at(*obj.position_m), obj.id


def test_walls_the_robot_and_the_image_bottom_hide(looked) -> None:
    scenario, grid = looked
    assert not grid.looked_at(5.0, 4.5)  # inside the closet, behind its wall at x = 4.1
    assert not grid.looked_at(0.2, 2.75)  # behind the robot
    assert not grid.looked_at(1.0, 2.75)  # 0.5 m ahead: below the image's bottom edge
    assert grid.looked_at(3.0, 2.75)  # the open floor ahead
    assert not grid.looked_at(3.0, 6.5)  # beyond the room's wall


def test_grid_export_is_the_cells_looked_at(looked) -> None:
    _, grid = looked
    x0, y0, w, h, data = grid.to_grid()
    assert data.shape == (w * h,) and set(np.unique(data)) <= {-1, 0}
    assert int(np.sum(data == 0)) == len(grid)
    res = grid.cfg.resolution_m
    iy, ix = np.unravel_index(int(np.argmax(data == 0)), (h, w))
    assert grid.looked_at(x0 + (ix + 0.5) * res, y0 + (iy + 0.5) * res)


def test_nan_depth_hides_nothing_and_an_empty_grid_exports() -> None:
    assert CoverageGrid().to_grid()[2:4] == (0, 0)
    intr = Intrinsics.from_hfov(64, 48, 60.0)
    pose = CameraPose.from_yaw_pitch([0.0, 0.0, 1.4], 0.0, 0.26)
    grid = CoverageGrid(CoverageConfig(max_range_m=4.0, border_px=1))
    assert grid.add_view(np.full((48, 64), np.nan, dtype=np.float32), intr, pose) > 0
    assert grid.looked_at(3.0, 0.0) and not grid.looked_at(-1.0, 0.0)
    wall = np.full((48, 64), 1.0, dtype=np.float32)  # a surface 1 m ahead hides the rest
    grid2 = CoverageGrid(CoverageConfig(max_range_m=4.0, border_px=1))
    grid2.add_view(wall, intr, pose)
    assert not grid2.looked_at(3.0, 0.0)


def test_the_raster_holds_exactly_the_cells_marked_as_it_grows_every_way() -> None:
    """Batches of distinct cells around and far from the origin (negative indices, growth on
    every side, repeats): the count, ``looked_at`` and the exported grid are those of the
    set of cells marked, the grid's box their bounding box."""
    rng = np.random.default_rng(3)
    cov, marked = CoverageGrid(), set()
    res = cov.cfg.resolution_m
    for k in range(40):
        centre = rng.integers(-60, 60, 2)
        batch = {tuple(int(v) for v in centre + rng.integers(-8, 9, 2)) for _ in range(30)}
        if k % 7 == 3:
            batch |= set(list(marked)[:10])  # cells already looked at are not new
        cells = np.array(sorted(batch), dtype=np.int64).reshape(-1, 2)
        assert cov._mark(cells) == len(batch - marked)
        marked |= batch
        assert len(cov) == len(marked)
    xy = np.array(sorted(marked))
    x0_m, y0_m, w, h, data = cov.to_grid()
    (ix0, iy0), (ix1, iy1) = xy.min(axis=0), xy.max(axis=0)
    assert (x0_m, y0_m, w, h) == (ix0 * res, iy0 * res, ix1 - ix0 + 1, iy1 - iy0 + 1)
    grid = data.reshape(h, w)
    rows, cols = np.nonzero(grid == 0)
    assert set(zip(rows.tolist(), cols.tolist(), strict=True)) == \
        {(y - iy0, x - ix0) for x, y in marked}
    assert set(np.unique(grid)) <= {0, -1}
    for x, y in [*list(marked)[:50], (ix0 - 1, iy0), (ix1 + 1, iy1), (10**6, 0)]:
        assert cov.looked_at((x + 0.5) * res, (y + 0.5) * res) == ((x, y) in marked)
