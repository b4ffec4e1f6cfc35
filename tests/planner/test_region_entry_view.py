"""A region is observed from an entry point that has its centre in view: entry points border
unknown space, and some border only a closet's shadow behind its wall, from where an
observation sees nothing of it."""

from __future__ import annotations

import numpy as np
import pytest

from services.bus import codec, schema
from services.planner.core import (
    AnalyticRecognitionModel,
    ClassPrior,
    PlannerParams,
    PlannerState,
    Region,
    euclidean_travel_time_fn,
    loss_l1,
)
from services.planner.core.planner import prepare
from services.planner.node import build_handler
from tests.planner.test_executive import S, grid_at
from tests.planner.test_executive import grid_msg as grid_msg  # noqa: F401 (fixture)

CLASSES = {"A": ClassPrior(100.0, 1.0, 1.2)}
MODEL = AnalyticRecognitionModel(max_range_m=1.2).p_by_bin
TT = euclidean_travel_time_fn(0.4)
PARAMS = PlannerParams(v_robot_m_s=0.4, t_verify_s=2.0, t_map_s=2.0)
NEAR, FAR = (1.5, 1.0), (3.0, 3.0)


@pytest.mark.parametrize(("in_view", "entry"), [
    ((False, True), FAR),  # the nearer one sees only a wall: the one that sees the centre
    ((True, True), NEAR),  # both see it: the nearer
    ((False, False), NEAR),  # none does: the nearest (the paper's choice)
    ((), NEAR),  # not known: the nearest
    ((True,), NEAR),  # one flag for two entries: not usable, the nearest
])
def test_the_region_is_entered_at_the_nearest_entry_with_its_centre_in_view(in_view, entry):
    region = Region("R1", 4.0, (NEAR, FAR), entry_in_view=in_view)
    state = PlannerState((0.5, 0.5), (0.5, 0.5), 0.0, (), (region,), 4.0, CLASSES)
    prep = prepare(state, PARAMS, loss_l1(), TT, MODEL)
    (group,) = prep.groups
    assert group.detail["entry_m"] == pytest.approx(list(entry))
    assert prep.ctx.points[prep.rep[0]].tolist() == pytest.approx(list(entry))


CLOSET_CENTRE = (5.0, 4.3)  # paper_fig10's closet, doorway on its east wall at y 4.3..5.5
BELOW_DOOR, AT_DOOR, WEST = (6.5, 3.8), (6.5, 4.9), (3.5, 4.3)


def test_walls_block_the_view_of_a_regions_centre_and_unknown_space_does_not(grid_msg):
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(grid_at(grid_msg, 5 * S))
    pts = [BELOW_DOOR, AT_DOOR, WEST]
    assert ex.world.centre_in_view(pts, CLOSET_CENTRE) == (False, True, False)
    # the closet unknown (as before it is observed): still seen through its doorway
    msg = codec.decode(codec.encode(grid_msg), schema.MAP.type)
    res, ox, oy = msg.info.resolution, msg.info.origin.position.x, msg.info.origin.position.y
    data = np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width).copy()
    j0, j1 = int((4.2 - ox) / res), int((5.8 - ox) / res)
    i0, i1 = int((3.2 - oy) / res), int((5.4 - oy) / res)
    data[i0:i1, j0:j1] = -1
    msg.data = data.ravel()
    ex.handle(grid_at(msg, 6 * S))
    assert ex.world.centre_in_view(pts, CLOSET_CENTRE) == (False, True, False)
    # ... where an object's sight line would not pass (a long run of unknown cells)
    assert not ex.world.line_of_sight_fn()(np.asarray([AT_DOOR]), np.asarray(CLOSET_CENTRE))[0]
    assert ex.world.centre_in_view([], CLOSET_CENTRE) == ()
    assert ex.world.centre_in_view(pts, None) == ()
