"""A /map that cannot be a map never reaches the planner's world model: it is rejected with
one logged line, counted, and the newest valid map stays in use."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from services.bus import codec, limits, schema, stamps
from services.bus.zenoh_bus import Meta, Received
from services.planner.greedy import GreedyExecutive
from services.planner.node import build_handler


def _grid(width: int = 4, height: int = 3, n: int | None = None, resolution: float = 0.05,
          x0: float = 0.0, fill: int = 0):
    info = codec.make(
        "nav_msgs/msg/MapMetaData", map_load_time=stamps.from_ns(1), resolution=resolution,
        width=width, height=height,
        origin=codec.make("geometry_msgs/msg/Pose",
                          position=codec.make("geometry_msgs/msg/Point", x=x0, y=0.0)))
    data = np.full(width * height if n is None else n, fill, dtype=np.int8)
    return codec.make(schema.MAP.type, header=stamps.header(1, "map"), info=info, data=data)


def _received(msg) -> Received:
    return Received(schema.MAP, msg, Meta(schema.MAP.name, "", 0, 0))


BAD = {
    "data longer than width x height": _grid(n=13),
    "data shorter": _grid(n=0),
    "zero width": _grid(width=0, n=0),
    "zero resolution": _grid(resolution=0.0),
    "NaN resolution": _grid(resolution=math.nan),
    "negative resolution": _grid(resolution=-0.05),
    "infinite origin": _grid(x0=math.inf),
    "cells out of range": _grid(fill=-100),
}


@pytest.mark.parametrize("name", list(BAD))
def test_grid_problem_names_what_is_wrong(name: str) -> None:
    assert limits.grid_problem(BAD[name])
    assert limits.grid_problem(_grid()) is None


@pytest.mark.parametrize("planner", ["eis", "greedy"])
def test_bad_map_is_rejected_and_the_valid_one_kept(planner: str, caplog) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none", "--planner", planner])
    assert isinstance(ex, GreedyExecutive) == (planner == "greedy")
    good = _grid()
    ex.handle(_received(good))
    with caplog.at_level(logging.ERROR, logger="planner"):
        for msg in BAD.values():
            assert list(ex.handle(_received(msg))) == []
    assert ex.world.grid is good
    assert ex.rejected["bad_map"] == len(BAD)
    assert sum("bad_map" in r.getMessage() for r in caplog.records) == 1  # logged once


def test_a_planner_fed_only_bad_maps_ends_instead_of_waiting_for_ever() -> None:
    """After the look-around only rejected maps arrive: the planner logs while it waits and,
    after WAIT_GIVE_UP_S of the wall clock, ends the mission with a summary naming why."""
    import json

    from services.planner.executive import WAIT_GIVE_UP_S

    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    status = codec.make(schema.ROBOT_STATUS.type, header=stamps.header(5 * 10**9),
                        command_id=1, state=2, last_sensor_stamp=stamps.from_ns(5 * 10**9),
                        duration_s=5.0, pose_x_m=0.5, pose_y_m=2.75)
    ex.handle(Received(schema.ROBOT_STATUS, status, Meta(schema.ROBOT_STATUS.name, "", 0, 0)))
    for msg in BAD.values():
        assert not ex.handle(_received(msg))
    assert not ex.tick(1000.0) and not ex.tick(1000.0 + WAIT_GIVE_UP_S / 2)
    outs = ex.tick(1000.0 + WAIT_GIVE_UP_S)
    summaries = [o.msg for o in outs if o.topic is schema.SUMMARY]
    assert len(summaries) == 1 and ex.finished
    assert "stopped arriving" in json.loads(summaries[0].json)["stop_reason"]
