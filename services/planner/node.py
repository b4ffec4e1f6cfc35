"""planner service: the paper's two-level observation planner and the mission's executive.

Inputs: ``/map`` (travel times on it), ``/mapper/regions`` (unknown regions, entry points),
``/perception/candidates`` (candidates, orientation beliefs -> P_recog), ``/robot/status``.
Outputs: ``/robot/command`` (one action at a time, plus heartbeats), ``/planner/plan`` (each
cycle's ordered groups with V, t, L, U), ``/planner/markers``, ``/summary`` (at the end).

Prior knowledge and the parameters the paper leaves out come from the mission file
(``--mission``: its catalog, room prior, [robot] and [planner]; every key of [planner] that is
a planner-core parameter goes to the core); ``--loss`` picks L1 (none), L2 (soft) or L3
(hard) (default: the mission's) and ``--t-limit`` / ``--k-limit`` override its deadline.
See ``executive.py``.
``--planner greedy`` runs the greedy baseline instead (nearest candidate, else nearest
frontier, home when only the way home fits; ``greedy.py``) through the same protocol.

A ``/map`` that cannot be a map (width x height not its data length, a nonsensical
resolution or origin, cells outside -1..100; ``limits.grid_problem``) never reaches the
world model: it is logged once, counted in ``rejected`` and the newest valid map stays.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from services.bus import limits, schema
from services.bus.node_runner import Output, Rejections, service_main
from services.bus.zenoh_bus import Received
from services.mission.load import appearance_model, mission_from_args
from services.mission.types import Mission as MissionFile
from services.planner.args import LOCKSTEP_PLANNING_CHARGE_S, parse_args
from services.planner.core import ClassPrior, make_loss
from services.planner.core.frontiers import FrontierParams
from services.planner.core.motion import MotionModel, look_around_pans
from services.planner.executive import Executive, Mission
from services.planner.greedy import GreedyExecutive
from services.planner.world_model import WorldModel

log = logging.getLogger("planner")

UNKNOWN_CELL_M = 0.05  # the mapper's cell size: how far a hidden wall may be from a cell centre


class MapCheck:
    """Mixin before an executive: drops (logs once, counts) a /map that is not a map."""

    rejected: Rejections

    def handle(self, received: Received) -> Sequence[Output]:
        if received.topic is schema.MAP:
            problem = limits.grid_problem(received.msg)
            if problem:
                self.rejected.reject("bad_map", schema.MAP.name, problem)
                return ()
        return super().handle(received)  # type: ignore[misc]


@dataclass
class PlannerNode(MapCheck, Executive):
    """The paper's planner behind the /map check."""

    rejected: Rejections = field(default_factory=lambda: Rejections("planner"))


@dataclass
class GreedyPlannerNode(MapCheck, GreedyExecutive):
    """The greedy baseline behind the /map check."""

    rejected: Rejections = field(default_factory=lambda: Rejections("planner"))


def start_headings(m: MissionFile) -> tuple[float, ...]:
    """The start look-around: ``[planner] look_around_pan_rad`` if given, else the headings
    whose images span ``look_around_deg`` (default 180: the room in front of its entrance)
    with the declared camera's field of view."""
    if m.planner.look_around_pan_rad is not None:
        return tuple(m.planner.look_around_pan_rad)
    sweep_rad = math.radians(m.planner.look_around_deg)
    return look_around_pans(math.radians(m.sensors.camera.hfov_deg), sweep_rad)


def look_rings(m: MissionFile) -> tuple[float, ...]:
    """Entry-point rings of unlooked regions (``services.planner.core.unlooked``), from the
    declared camera: an object on the floor is in the image from ``near`` on, where the ray
    to its centre leaves the image's bottom edge; the rings stand 0.3 m and 1.0 m beyond
    (the head pans of an observe then span the region). () when ``[planner]
    unlooked_regions = false`` (the paper's LRF regions only)."""
    if not m.planner.unlooked_regions:
        return ()
    cam = m.sensors.camera
    half_vfov = math.atan(math.tan(math.radians(cam.hfov_deg) / 2.0) * cam.height_px
                          / cam.width_px)
    down = max(-math.radians(cam.tilt_deg) + half_vfov, math.radians(5.0))
    half_height = min(float(c.size_m[2]) for c in m.catalog.values()) / 2.0 \
        if m.catalog else 0.175
    near_m = max(cam.height_m - half_height, 0.0) / math.tan(down)
    return (near_m + 0.3, near_m + 1.0)


def build_handler(argv: list[str]) -> Executive:
    """A fresh planner for these flags (also what ``eis replay`` builds)."""
    args = parse_args(argv)
    sc = mission_from_args(args)
    pp = sc.planner
    t_limit = pp.t_limit_s if args.t_limit is None else args.t_limit
    k_limit = pp.k_limit if args.k_limit is None else args.k_limit
    loss_name = pp.loss if args.loss is None else args.loss
    loss = make_loss(loss_name, t_limit, k_limit)
    # every planner-core key of [planner] (the core's defaults for the rest)
    params = pp.core_params(sc.robot.v_robot_m_s)
    charge = args.planning_charge_s
    if charge is None:
        charge = LOCKSTEP_PLANNING_CHARGE_S if args.clock == "lockstep" else 0.0
    classes = {name: ClassPrior(c.value, c.expected_number, pp.max_recognisable_range_m)
               for name, c in sc.classes.items()}
    # the robot's declared motion limits and dwells: the same values robot_io's backend is
    # configured with (the mission's [robot] and t_verify_s), so estimates include every turn
    motion = MotionModel(sc.robot.v_robot_m_s, sc.robot.yaw_rate_rad_s, sc.robot.capture_s,
                         pp.t_verify_s)
    mission = Mission(params, loss, loss_name, tuple(sc.robot.goal_m), sc.name, charge,
                      hard_deadline=loss_name.lower() in ("hard", "l3"), motion=motion,
                      look_around_pan_rad=start_headings(sc),
                      search_wall_s=args.search_wall_s if args.search_wall_s > 0 else None)
    # walked paths keep the robot's refuse radius (plus a cell, the map's resolution error)
    # from unknown space, where a wall the LRF has not seen may stand
    world = WorldModel(sc.robot.radius_m, sc.sensors.camera.height_m, classes,
                       appearance_model(sc),
                       unknown_clearance_m=sc.robot.refuse_radius_m + UNKNOWN_CELL_M,
                       look_rings_m=look_rings(sc),
                       room_outline_m=sc.room_outline_m or (),
                       refuse_radius_m=sc.robot.refuse_radius_m)
    if args.planner == "greedy":
        # explore_lite-style: a frontier at least one robot diameter long; an observed or
        # refused goal blacklists the frontier cells within that distance
        diameter_m = 2.0 * sc.robot.radius_m
        fp = FrontierParams(min_size_m=diameter_m, blacklist_radius_m=diameter_m)
        outline = sc.mapping_outline_m()  # an unknown room: the square the mapper maps
        return GreedyPlannerNode(mission, world, room_outline_m=outline, frontier_params=fp)
    return PlannerNode(mission, world)


def build_live_handler(argv: list[str]) -> Executive:
    """The planner the live node runs: ``build_handler``'s, plus this process's clock for the
    order search's wall-clock cap (``--search-wall-s``). Only the live node reads a clock;
    replays and tests build with ``build_handler`` and depend on their inputs only."""
    handler = build_handler(argv)
    if isinstance(handler, PlannerNode):
        handler.search_clock = time.perf_counter
    return handler


def main(argv: list[str]) -> int:
    """Entry point of ``eis service planner``."""
    return service_main("planner", argv, build_live_handler, parse_args)
