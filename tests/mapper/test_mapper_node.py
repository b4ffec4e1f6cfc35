"""The mapper service on the bus: scans from robot_io in, /map and /mapper/regions out.

After each action the mapper acknowledges every scan up to the action's last sensor stamp
(the planner's consistency condition), and a fresh mapper fed the same messages offline
publishes bit-identical outputs (what `eis replay --check` relies on).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

from services.bus import codec, schema, stamps
from services.mapper.node import build_handler
from services.replay.check import compare, run_handler_offline
from tests.robot_io.harness import RobotIoUnderTest


def _wait(predicate, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise TimeoutError("condition not met")


def test_mapper_acknowledges_each_action_and_replays_exactly(zenoh_hub: str) -> None:
    env = {**os.environ, "EIS_CONNECT": zenoh_hub}
    mapper = subprocess.Popen(
        [sys.executable, "-m", "services.cli", "service", "mapper", "--scenario", "paper_fig10"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with RobotIoUnderTest(zenoh_hub, "--scenario", "paper_fig10") as rio:
            assert not rio.bus.wait_for_nodes(["mapper"], 60)
            time.sleep(0.3)
            acks = []
            for action, fields in (
                ("look_around", {"pan_rad": [-1.2, 0.0, 1.2]}),
                ("move", {"path_x_m": [2.5], "path_y_m": [2.75]}),
            ):
                status = rio.wait_done(rio.command(action, **fields))
                assert status.state == 2, status.reason
                upto = stamps.to_ns(status.last_sensor_stamp)
                _wait(
                    lambda u=upto: any(
                        stamps.to_ns(r.msg.last_scan_stamp) == u
                        for r in rio.received["/mapper/regions"]
                    )
                )
                acks.append(upto)
            grids = [r.msg for r in rio.received["/map"]]
            last = grids[-1]
            assert stamps.to_ns(last.info.map_load_time) == acks[-1]
            data = np.asarray(last.data)
            free = (data >= 0) & (data < 50)
            assert free.sum() * 0.05**2 > 10.0  # > 10 m^2 of free space seen
            assert (data >= 50).sum() > 100  # walls
            regions = rio.received["/mapper/regions"][-1].msg
            assert regions.regions and regions.unknown_area_m2 > 1.0
            for region in regions.regions:
                assert region.area_m2 > 0 and region.entry_points
            recorded = [
                (r.topic, r.payload)
                for name in ("/map", "/mapper/regions")
                for r in rio.received[name]
            ]
            inputs = sorted(
                (r for name in ("/scan", "/tf", "/robot/status") for r in rio.received[name]),
                key=lambda r: r.meta.receive_ns,
            )
    finally:
        mapper.terminate()
        assert mapper.wait(10) == 0, mapper.stderr.read()[-2000:]
    replayed = run_handler_offline(
        build_handler(["--scenario", "paper_fig10"]),
        [(r.topic, r.payload, r.meta.receive_ns, 0) for r in inputs],
    )
    result = compare(recorded, replayed)
    assert result.ok, [str(d) for d in result.differences[:5]]
    assert result.compared["/map"] >= 2


def test_bad_scans_are_counted_not_fatal() -> None:
    handler = build_handler(["--scenario", "paper_fig10"])
    from services.bus.tf_buffer import Pose2D, transform_stamped
    from services.bus.zenoh_bus import Meta, Received

    def rx(topic, msg):
        return Received(topic, msg, Meta(topic.name, "", 0, 0))

    tf = codec.make(
        "tf2_msgs/msg/TFMessage",
        transforms=[
            transform_stamped("map", "odom", 0, Pose2D(0, 0, 0)),
            transform_stamped("odom", "base_link", 0, Pose2D(0.5, 2.75, 0)),
            transform_stamped("base_link", "laser", 0, Pose2D(0, 0, 0, 0.3)),
        ],
    )
    handler.handle(rx(schema.TF, tf))
    bad = [
        codec.make(
            schema.SCAN.type,
            header=stamps.header(0, "laser"),
            range_max=10.0,
            range_min=0.1,
            angle_increment=0.01,
        ),  # empty
        codec.make(
            schema.SCAN.type,
            header=stamps.header(0, "laser"),
            range_max=10.0,
            range_min=0.1,
            angle_increment=0.01,
            angle_max=3.0,
            ranges=[1.0, 2.0],
        ),  # angles do not match the length
        codec.make(
            schema.SCAN.type,
            header=stamps.header(0, "laser"),
            range_max=10.0,
            range_min=0.1,
            angle_increment=0.01,
            angle_max=0.02,
            ranges=[float("nan"), -1.0, float("inf")],
        ),  # bad beams
        codec.make(
            schema.SCAN.type,
            header=stamps.header(99 * 10**9, "laser"),
            range_max=10.0,
            range_min=0.1,
            angle_increment=0.01,
            ranges=[1.0],
        ),  # no pose at its stamp
    ]
    for scan in bad:
        handler.handle(rx(schema.SCAN, scan))
    counters = handler.core.counters()
    assert counters["scans_rejected_empty"] == 1
    assert counters["scans_rejected_angles"] == 1
    assert counters["beams_nan"] == 1 and counters["beams_negative"] == 1
    status = codec.make(
        schema.ROBOT_STATUS.type, state=2, last_sensor_stamp=stamps.from_ns(99 * 10**9)
    )
    outputs = handler.handle(rx(schema.ROBOT_STATUS, status))
    assert handler.dropped_no_pose == 1
    assert [o.topic for o in outputs] == [schema.MAP, schema.REGIONS]
