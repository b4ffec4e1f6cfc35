"""Unlooked regions (services.planner.core.unlooked) on synthetic maps and coverage."""

from __future__ import annotations

import numpy as np

from services.mapper.core.grid_map import GridGeometry, OccupancyMap
from services.planner.core import PlannerParams, PlannerState, Region, loss_l1, plan_observations
from services.planner.core.unlooked import looked_mask, unlooked_mask, unlooked_regions
from tests.planner.test_planner import CLASSES, EUCLID, MODEL

RES = 0.05


def _room(width_m: float = 6.0, height_m: float = 4.0) -> OccupancyMap:
    """A free room with one-cell walls."""
    w, h = int(width_m / RES), int(height_m / RES)
    data = np.zeros((h, w), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return OccupancyMap(GridGeometry(0.0, 0.0, RES, w, h), data)


def _coverage_left_of(x_m: float, cell_m: float = 0.1):
    """A coverage grid (perception's format) looked at for x < x_m over the whole room."""
    w, h = int(6.0 / cell_m), int(4.0 / cell_m)
    data = np.full((h, w), -1, dtype=np.int8)
    data[:, : int(x_m / cell_m)] = 0
    return (0.0, 0.0), cell_m, w, h, data.reshape(-1)


def _all(points: np.ndarray, *_: object) -> np.ndarray:
    return np.ones(len(points), dtype=bool)


def test_the_half_never_looked_at_is_one_region_with_entry_points() -> None:
    occ = _room()
    looked = looked_mask(occ, *_coverage_left_of(3.0))
    assert looked[:, : int(2.9 / RES)].all() and not looked[:, int(3.1 / RES):].any()
    regions, total_m2 = unlooked_regions(occ, looked, 0.35, (1.8, 2.5), _all, _all)
    assert len(regions) == 1
    r = regions[0]
    # x 3.0..5.8 (the wall cell and half an object side off), y 0.2..3.8: about 2.8 x 3.6
    assert 8.5 < r.area_m2 < 10.5 and abs(total_m2 - r.area_m2) < 1e-9
    assert abs(r.centroid_m[0] - 4.4) < 0.15 and abs(r.centroid_m[1] - 2.0) < 0.15
    assert r.entry_points_m and r.id.startswith("L")


def test_a_strip_narrower_than_an_object_is_no_region() -> None:
    occ = _room()
    cov = _coverage_left_of(6.0)
    data = cov[4].reshape(cov[3], cov[2]).copy()
    data[:, 30:32] = -1  # a 0.2 m unlooked strip (a table's shadow): no 0.35 m box hides there
    looked = looked_mask(occ, cov[0], cov[1], cov[2], cov[3], data.reshape(-1))
    assert not unlooked_mask(occ, looked, 0.35).any()
    assert unlooked_regions(occ, looked, 0.35, (1.8,), _all, _all) == ([], 0.0)


def test_no_entry_point_in_sight_means_no_region_but_its_area_counts() -> None:
    occ = _room()
    looked = looked_mask(occ, *_coverage_left_of(3.0))
    regions, total_m2 = unlooked_regions(
        occ, looked, 0.35, (1.8,), _all, lambda pts, _t: np.zeros(len(pts), dtype=bool))
    assert regions == [] and total_m2 > 8.0


def test_unlooked_regions_are_worth_objects_only() -> None:
    """Eq. (9) for a mapped region: no k_area term, objects spread over A_U + unlooked."""
    lrf = Region("R1", 4.0, ((5.0, 0.0),))
    look = Region("L1", 2.0, ((0.0, 5.0),), map_value=False)
    params = PlannerParams(v_robot_m_s=0.25, t_verify_s=3.0, t_map_s=10.0, k_area=185.0,
                           t_mov_between_objects_s=4.0)
    state = PlannerState((0.0, 0.0), (0.0, 0.0), 0.0, (), (lrf, look), 4.0, CLASSES, {}, 2.0)
    groups = {g.id: g for g in plan_observations(state, params, loss_l1(), EUCLID,
                                                 MODEL).groups}
    expected = 100 + 100 + 10  # Table I: sum n_j V_j
    assert abs(groups["region:L1"].value - 2.0 / 6.0 * expected) < 1e-9
    assert abs(groups["region:R1"].value - (185.0 * 4.0 + 4.0 / 6.0 * expected)) < 1e-9


def test_only_the_room_prior_is_looked_for() -> None:
    """Free space outside the room's outline (through the door) is never a region."""
    occ = _room()
    looked = looked_mask(occ, *_coverage_left_of(3.0))
    room = np.zeros_like(looked)
    room[:, : int(3.0 / RES)] = True  # the room ends where the camera's coverage does
    assert unlooked_regions(occ, looked, 0.35, (1.8,), _all, _all, room) == ([], 0.0)
