"""Line of sight in P_recog: a wall between a viewpoint and an object gives P = 0."""

from __future__ import annotations

import numpy as np

from services.mapper.core.grid_map import GridGeometry, OccupancyMap
from services.mapper.core.travel_time import TravelTimeField
from services.mapper.core.visibility import blocking_mask, line_of_sight
from services.planner.core import (
    AnalyticRecognitionModel,
    Candidate,
    ClassPrior,
    PlannerParams,
    PlannerState,
    loss_l1,
)
from services.planner.core.planner import prepare

RES_M = 0.05


def _room(wall_x_m: float | None = 3.0, leg_xy_m: tuple[float, float] | None = None,
          unknown_box: tuple[float, float, float, float] | None = None) -> OccupancyMap:
    """A free 6 x 4 m room with outer walls, optionally a wall at x = wall_x_m for y >= 1.5."""
    geo = GridGeometry(0.0, 0.0, RES_M, 120, 80)
    data = np.zeros(geo.shape, dtype=np.int8)
    data[:2, :] = data[-2:, :] = 100
    data[:, :2] = data[:, -2:] = 100
    if wall_x_m is not None:
        data[30:, int(wall_x_m / RES_M) - 1:int(wall_x_m / RES_M) + 1] = 100
    if leg_xy_m is not None:
        i, j = int(leg_xy_m[1] / RES_M), int(leg_xy_m[0] / RES_M)
        data[i:i + 2, j:j + 2] = 100
    if unknown_box is not None:
        x0, y0, x1, y1 = (int(v / RES_M) for v in unknown_box)
        data[y0:y1, x0:x1] = -1
    return OccupancyMap(geo, data)


def _los(occ: OccupancyMap, vps, obj) -> np.ndarray:
    return line_of_sight(occ, blocking_mask(occ, 0.67), np.asarray(vps, float),
                         np.asarray(obj, float), ignore_radius_m=0.33)


def test_a_wall_blocks_and_open_space_does_not():
    occ = _room()
    obj = (4.0, 2.0)
    vis = _los(occ, [(2.0, 3.0), (4.0, 1.0), (5.0, 3.0), (2.0, 0.5), (2.0, 1.0)], obj)
    # the wall at x = 3 spans y >= 1.5: (2, 0.5) sees past its lower end, (2, 1) does not
    assert vis.tolist() == [False, True, True, True, False]


def test_small_obstacles_and_short_unknown_runs_do_not_block_but_unknown_space_does():
    leg = _room(wall_x_m=None, leg_xy_m=(3.0, 2.0))
    assert _los(leg, [(1.0, 2.0)], (4.5, 2.0)).tolist() == [True]  # a table leg in between
    shadow = _room(wall_x_m=None, unknown_box=(2.95, 1.0, 3.05, 3.0))  # 2 cells: a shadow
    assert _los(shadow, [(1.0, 2.0)], (4.5, 2.0)).tolist() == [True]
    unknown = _room(wall_x_m=None, unknown_box=(2.5, 1.0, 3.5, 3.0))  # 1 m of unknown
    assert _los(unknown, [(1.0, 2.0)], (4.5, 2.0)).tolist() == [False]
    assert _los(unknown, [(np.nan, 2.0)], (4.5, 2.0)).tolist() == [False]


def test_the_objects_own_cells_do_not_block_it():
    occ = _room(wall_x_m=None)
    data = np.array(occ.data)
    data[36:44, 76:84] = 100  # a 0.4 m box on the floor at (4, 2), seen by the LRF
    box = OccupancyMap(occ.geometry, data)
    assert _los(box, [(2.0, 2.0), (4.0, 0.6)], (4.0, 2.0)).tolist() == [True, True]


def test_planner_gives_p_zero_behind_a_wall_and_plans_from_the_visible_side():
    occ = _room()
    field = TravelTimeField(occ, 0.3)
    v = 0.4

    def tt(a, b):
        return field.travel_time_matrix(a, b, v)

    blocking = blocking_mask(occ, 0.67)

    def los(vps, xy):
        return line_of_sight(occ, blocking, vps, xy, 0.33)

    model = AnalyticRecognitionModel(max_range_m=1.5)
    state = PlannerState((1.0, 3.0), (1.0, 3.0), 0.0, (Candidate("A-1", "A", (3.9, 3.0)),),
                         (), None, {"A": ClassPrior(100.0, 1.0, 1.5)})
    params = PlannerParams(v_robot_m_s=v, t_verify_s=3.0, t_map_s=2.0)
    blind = prepare(state, params, loss_l1(), tt, model.p_by_bin)
    seeing = prepare(state, params, loss_l1(), tt, model.p_by_bin, line_of_sight_fn=los)
    mem_blind, mem_seeing = blind.members_of[0][0], seeing.members_of[0][0]
    vps = seeing.ctx.points[mem_seeing.vp_idx]
    behind = (vps[:, 0] < 2.9) & (vps[:, 1] > 2.0)
    clear = (vps[:, 0] > 3.2) & (vps[:, 0] < 5.8) & (vps[:, 1] > 0.2) & (vps[:, 1] < 3.8)
    assert behind.any() and np.all(mem_seeing.p[behind] == 0.0)
    assert np.any(mem_blind.p[behind] > 0.5)  # without line of sight they looked usable
    assert np.array_equal(mem_seeing.p[clear], mem_blind.p[clear])
    # the object is seen only from beyond the wall's end: verifying it takes longer
    assert seeing.groups[0].t_obs_s > blind.groups[0].t_obs_s
