"""mapper service: a free-space grid from LRF scans, unknown regions and their entry points.

Inputs: ``/scan`` (sensor_msgs/LaserScan), ``/tf`` (map -> odom -> base_link -> laser),
``/robot/status`` (an action's end: publish what has been integrated up to its stamp).
Outputs: ``/map`` (nav_msgs/OccupancyGrid; header stamp = last integrated scan,
``info.map_load_time`` = every observation up to it processed; also every 10 scans while
moving) and ``/mapper/regions`` (eis_msgs/RegionArray at each action's end;
``last_scan_stamp`` = the same processed-up-to stamp).

Prior knowledge: the room outline (or, for an unknown room, the square the LRF can reach from
the start) and the robot radius from the mission file (``--mission``). Each scan's pose is
the laser's pose on /tf at the scan's stamp (interpolated); a scan whose stamp /tf does not
reach yet waits for it, and is dropped with one log line when /tf has passed its stamp
without a pose for it (or the scan is far ahead of /tf: a bad stamp). Everything is a
function of the input messages, so a replay reproduces the outputs bit for bit.

Acknowledgements are independent of each other: one still waiting for its last scan never
holds back a later one that is complete. A status (or scan) stamped further ahead of the
newest sensor stamp seen than ``limits.MAX_STAMP_AHEAD_NS`` (derived there from robot_io's
bounds on an action's duration) is rejected: logged once, counted in ``rejected``.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.bus import codec, limits, schema, stamps
from services.bus.cli_args import add_bus_args
from services.bus.node_runner import Output, ReactiveHandler, Rejections, service_main
from services.bus.tf_buffer import TfBuffer, TfLookupError
from services.bus.zenoh_bus import Received
from services.mapper.core.mapper_core import MapperConfig, MapperCore
from services.mission.load import add_mission_args, mission_from_args

log = logging.getLogger("mapper")

MAP, ODOM, BASE, LASER = schema.FRAME_MAP, schema.FRAME_ODOM, schema.FRAME_BASE, schema.FRAME_LASER

POSE_WAIT_NS = 1_000_000_000  # a scan this far ahead of /tf (x10) has a bad stamp
PUBLISH_EVERY_SCANS = 10  # live /map while moving, besides at every action's end
TERMINAL_STATES = (2, 3)  # RobotStatus DONE, FAILED


@dataclass
class MapperHandler(ReactiveHandler):
    """The mapper as a message handler (see the module docstring)."""

    core: MapperCore
    name: str = "mapper"
    inputs: tuple = (schema.SCAN, schema.TF, schema.ROBOT_STATUS)
    outputs: tuple = (schema.MAP, schema.REGIONS)
    requires: tuple = ()
    tf: TfBuffer = field(default_factory=TfBuffer)
    pending: list[Any] = field(default_factory=list)
    acks: list[tuple[int, int]] = field(default_factory=list)  # (upto, last scan) per action
    seen_scan_ns: int = 0
    last_scan_ns: int = 0
    scans_since_publish: int = 0
    dropped_no_pose: int = 0
    rejected: Rejections = field(default_factory=lambda: Rejections("mapper"))

    def handle(self, received: Received) -> Sequence[Output]:
        """Integrate scans, track poses, publish at action ends."""
        topic, msg = received.topic, received.msg
        outputs: list[Output] = []
        if topic is schema.TF:
            self.tf.add_message(msg)
            outputs += self._integrate_pending()
        elif topic is schema.SCAN:
            stamp_ns = stamps.to_ns(msg.header.stamp)
            problem = limits.stamp_ahead_problem(stamp_ns, self._newest_sensor_ns())
            if problem:
                self.rejected.reject("future_stamp", topic.name, problem)
                return self._acknowledge()
            self.seen_scan_ns = max(self.seen_scan_ns, stamp_ns)
            self.pending.append(msg)
            outputs += self._integrate_pending()
        elif topic is schema.ROBOT_STATUS and msg.state in TERMINAL_STATES:
            self.acks.append((stamps.to_ns(msg.last_sensor_stamp),
                              stamps.to_ns(msg.last_scan_stamp)))
        return outputs + self._acknowledge()

    def _newest_sensor_ns(self) -> int | None:
        """The newest pose or integrated scan stamp (None before any): the node's clock."""
        newest_tf = self.tf.latest_stamp_ns(ODOM, BASE)
        if newest_tf is None and not self.last_scan_ns:
            return None
        return max(newest_tf or 0, self.last_scan_ns)

    def _acknowledge(self) -> list[Output]:
        """Publish for each ended action once its last scan has been integrated (or dropped).

        Topics may arrive out of order with each other (a status before the action's last
        scan or pose), so the acknowledgement waits for that scan, not for the status. Genuine
        acknowledgements come in stamp order, so one that is complete never has an earlier
        one still waiting; a bogus one waits alone, and goes once it is too far in the future.
        """
        outputs: list[Output] = []
        newest_ns, waiting_acks = self._newest_sensor_ns(), []
        for upto_ns, scan_ns in self.acks:
            problem = limits.stamp_ahead_problem(max(upto_ns, scan_ns), newest_ns)
            if problem:
                self.rejected.reject("future_stamp", schema.ROBOT_STATUS.name, problem)
                continue
            waiting = any(stamps.to_ns(s.header.stamp) <= scan_ns for s in self.pending)
            if self.seen_scan_ns < scan_ns or waiting:
                waiting_acks.append((upto_ns, scan_ns))
                continue
            outputs += self._publish(max(upto_ns, self.last_scan_ns))
        self.acks = waiting_acks
        return outputs

    def _integrate_pending(self) -> list[Output]:
        outputs: list[Output] = []
        keep: list[Any] = []
        newest_tf = self.tf.latest_stamp_ns(ODOM, BASE) or 0
        for scan in self.pending:
            stamp_ns = stamps.to_ns(scan.header.stamp)
            try:
                pose = self.tf.lookup(MAP, scan.header.frame_id or LASER, stamp_ns)
            except TfLookupError as exc:
                if newest_tf >= stamp_ns or stamp_ns - newest_tf > 10 * POSE_WAIT_NS:
                    self.dropped_no_pose += 1
                    log.warning("scan at %.3f s dropped: no pose (%s) [%d dropped]",
                                stamp_ns / 1e9, exc, self.dropped_no_pose)
                else:
                    keep.append(scan)  # its pose has not arrived yet
                continue
            self._integrate(scan, pose, stamp_ns)
            if self.scans_since_publish >= PUBLISH_EVERY_SCANS:
                outputs += self._publish(self.last_scan_ns, with_regions=False)
        self.pending = keep
        return outputs

    def _integrate(self, scan: Any, pose: Any, stamp_ns: int) -> None:
        result = self.core.integrate_scan(
            pose.x_m,
            pose.y_m,
            pose.yaw_rad,
            np.asarray(scan.ranges),
            float(scan.angle_min),
            float(scan.angle_increment),
            float(scan.range_min),
            float(scan.range_max),
            angle_max_rad=float(scan.angle_max),
        )
        if result.accepted:
            self.last_scan_ns = max(self.last_scan_ns, stamp_ns)
            self.scans_since_publish += 1

    def _robot_xy(self, stamp_ns: int) -> tuple[float, float]:
        try:
            pose = self.tf.lookup(MAP, BASE, stamp_ns, tolerance_ns=10 * POSE_WAIT_NS)
            return (pose.x_m, pose.y_m)
        except TfLookupError:
            return (math.nan, math.nan)

    def _publish(self, upto_ns: int, with_regions: bool = True) -> list[Output]:
        """/map (and /mapper/regions) as of now, acknowledging everything up to ``upto_ns``.

        The live map while moving goes without regions: the planner reads regions only at
        an action's end, and finding them (connected components, reachability, entry points)
        costs ~20 ms, twenty times a scan's integration.
        """
        self.scans_since_publish = 0
        occ = self.core.occupancy_map()
        g = occ.geometry
        info = codec.make(
            "nav_msgs/msg/MapMetaData",
            map_load_time=stamps.from_ns(upto_ns),
            resolution=g.resolution_m,
            width=g.width,
            height=g.height,
            origin=codec.make(
                "geometry_msgs/msg/Pose",
                position=codec.make("geometry_msgs/msg/Point", x=g.origin_x_m, y=g.origin_y_m),
                orientation=codec.make("geometry_msgs/msg/Quaternion", w=1.0),
            ),
        )
        grid = codec.make(
            schema.MAP.type,
            header=stamps.header(self.last_scan_ns, MAP),
            info=info,
            data=np.asarray(occ.data, dtype=np.int8).ravel(),
        )
        if not with_regions:
            return [Output(schema.MAP, grid)]
        robot_xy = self._robot_xy(upto_ns)
        regions_msgs: list[Any] = []
        if all(math.isfinite(v) for v in robot_xy):
            regions, _ = self.core.unknown_regions(robot_xy)
            for r in regions:
                regions_msgs.append(
                    codec.make(
                        "eis_msgs/msg/Region",
                        id=int(r.region_id),
                        area_m2=float(r.area_m2),
                        centroid=_point(r.centroid_m),
                        entry_points=[_point(p) for p in np.asarray(r.entry_points_m)],
                    )
                )
        region_array = codec.make(
            schema.REGIONS.type,
            header=stamps.header(self.last_scan_ns, MAP),
            last_scan_stamp=stamps.from_ns(upto_ns),
            unknown_area_m2=float(sum(r.area_m2 for r in regions_msgs)),
            regions=regions_msgs,
        )
        return [Output(schema.MAP, grid), Output(schema.REGIONS, region_array)]


def _point(xy: Sequence[float]) -> Any:
    return codec.make("geometry_msgs/msg/Point", x=float(xy[0]), y=float(xy[1]))


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="eis service mapper", description=__doc__.split("\n")[0])
    add_mission_args(p, default="paper_fig10")
    p.add_argument("--resolution-m", type=float, default=0.05, help="grid cell size")
    add_bus_args(p)
    return p.parse_args(argv)


def build_handler(argv: list[str]) -> MapperHandler:
    """A fresh mapper for these flags (also what ``eis replay`` builds)."""
    args = parse_args(argv)
    mission = mission_from_args(args)
    config = MapperConfig(resolution_m=args.resolution_m, robot_radius_m=mission.robot.radius_m)
    return MapperHandler(MapperCore(mission.mapping_outline_m(), config))


def main(argv: list[str]) -> int:
    """Entry point of ``eis service mapper``."""
    return service_main("mapper", argv, build_handler, parse_args)
