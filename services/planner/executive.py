"""The planner's executive: look around, then plan -> execute the first group -> replan.

A pure message handler (see ``services.bus.node_runner``): its decisions depend only on the
messages it receives, so a lockstep mission replays bit for bit. Protocol, per action:
send a command, wait for its terminal ``/robot/status`` (stamp S = the action's last sensor
stamp), wait until ``/map``, ``/mapper/regions`` and ``/perception/candidates`` have processed
everything up to S (a consistent state), then continue the group's remaining commands or
plan again. A plan with no group worth observing sends the robot home and ends the mission
with ``/summary``.

Groups become commands: a region -> move to its entry point, observe facing its centroid;
an object group -> move to the first viewpoint of its verification plan, verify facing the
members.

Observing a region means mapping it (the paper's t_map is "the time for free space map
updating"): an entry point lies on the known/unknown boundary, and one observation there may
reveal only part of the region (e.g. a closet whose doorway faces away from the robot's
approach). So after each observation the executive looks at the region again: while a region
of the same id is still unknown, it moves to that region's nearest reachable entry point
that has the region's centre in view (the nearest of all if none has) and observes again,
without re-planning, as long as (a) the new point is not where it already observed
(``REVISIT_MIN_M``), (b) at most ``MAX_REGION_OBSERVES`` observations, and (c) the
time spent on the group plus the next move and observation (estimated as in the plan) stays
within the group's planned t_obs (t_map + t̂_obj of eq. (3)): the plan budgeted that time
for this region, so spending it keeps the plan's deadline promise. Then it re-plans.
Entry points border unknown space, so a path to one may pass closer to a wall the map does
not show yet than the robot accepts: an entry point whose move failed (the robot refused the
path) is not used again (nor any within ``REVISIT_MIN_M`` of it); the region is approached
from its nearest remaining entry point instead.

Unreachable targets and failed actions drop the group (logged, with the reason) for the rest
of the mission after ``MAX_FAILURES``; a candidate that failed ``MAX_VERIFY_ATTEMPTS``
verifications is given up (it stays a candidate in the summary).

Time estimates: every command's duration is estimated by the robot's declared motion model
(``Mission.motion``, services.planner.core.motion: turn in place towards each waypoint at
the yaw rate, walk at v_robot, turn to the final heading, dwell per image) from the robot's
actual pose, so for the simulator they are exact. Planning, which does not know the
headings of future legs, adds a quarter turn per verification and per observation, and
per leg a quarter turn for its first turn (heading unknown) plus what legs have cost beyond
that and the field's distance / v so far: the mean, over the moves sent, of the motion model
on the path walked minus its first turn and the field's time (turns at corners and doorways,
detours around unknown space), from a one-leg prior of none (``_leg_turn_s``). Actual
durations are compared with these estimates (minus the planning charge they include);
under the hard deadline (L3) every estimate is scaled by the worst ratio seen (clamped to
1 .. ``MAX_TIME_RATIO``): what the model cannot know (a real robot's acceleration, slip) is
learned, and starts at 1 because the model is the robot's own declared behaviour. The
first action (heading unknown) teaches nothing.

The hard-deadline invariant (``_issue``): under L3 no command is sent unless the estimated
end of it and of the commands queued after it, plus the estimated way home from where they
end (the path the robot would walk, turns included), all scaled by the margin, comes before
t_limit. Otherwise the group is dropped and the planner plans again without it (going home
if nothing else fits). Under L2 the same estimates feed the loss: a group is dropped the
same way when the loss its steps add (home after them rather than now) exceeds its value.
A candidate first seen on the way home is planned (at most
``MAX_HOME_REPLANS`` times) before the mission ends. Under L3, before going home, the
looks the planner rejected by its own estimate are estimated as they would be sent, and the
most valuable one that fits is sent (``_last_look``).

Paths are the map's shortest paths pulled taut wherever the straight segment stays on cells
the robot may stand on (``WorldModel.pull_straight``, taken every cell along the path, not
only at its corners): the humanoid turns in place at every waypoint, so fewer and smaller
turns are faster.
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from services.bus import codec, schema, stamps
from services.bus.node_runner import Output
from services.bus.zenoh_bus import Received
from services.planner.core import (
    Loss,
    Plan,
    PlannerParams,
    SearchBudget,
    VerificationTables,
    plan_observations,
)
from services.planner.core.motion import MotionModel
from services.planner.summary import mission_summary
from services.planner.world_model import WorldModel, bearing

log = logging.getLogger("planner")

DONE, FAILED = 2, 3
MAX_FAILURES = 3  # a refused move is retried around what the robot refused (_refused_segment)
REFUSED_WAYPOINT = re.compile(r"waypoint (\d+)")  # robot_io's reasons name the waypoint
MAX_VERIFY_ATTEMPTS = 4
LOOK_AROUND_PAN_RAD = (-0.6, 0.0, 0.6)  # the paper's room (Fig. 10); node.start_headings
OBSERVE_PAN_RAD = (-0.7, 0.0, 0.7)
MAX_REGION_OBSERVES = 3
UNLOOKED_PREFIX = "L"  # ids of unlooked regions (services.planner.core.unlooked)
REVISIT_MIN_M = 0.2
MAX_TIME_RATIO = 2.0
HEARTBEAT_S = 0.2
MAX_HOME_REPLANS = 3  # new candidates seen on the way home: plan again at most this often
ESTOP_TIMEOUT_S = 120.0  # an e-stop held this long (wall clock) ends the mission
MAX_LAST_LOOKS = 6  # rejected single looks the executive estimates exactly per plan
GUARD_FREE = ("initial", "home", "replan")  # steps the deadline check never holds back
WAIT_WARN_S = 10.0
WAIT_GIVE_UP_S = 120.0  # a state still not consistent after this (wall) ends the mission


@dataclass(frozen=True)
class Mission:
    """Everything fixed for a mission: parameters, loss, home, clock charge."""

    params: PlannerParams
    loss: Loss
    loss_name: str
    goal_xy: tuple[float, float]
    scenario: str
    planning_charge_s: float  # lockstep: sim time charged per planning cycle
    hard_deadline: bool
    motion: MotionModel | None = None  # the robot's declared motion limits (None: v only)
    look_around_pan_rad: tuple[float, ...] = LOOK_AROUND_PAN_RAD  # start headings (rel.)
    search_wall_s: float | None = None  # wall-clock cap on the order search (None: work only)


@dataclass
class Step:
    """A command to send, and what the plan expected it to take."""

    action: str
    fields: dict[str, Any]
    estimate_s: float = math.nan
    group_id: str = ""
    target_xy: tuple[float, float] | None = None
    charge_s: float = 0.0  # planning time charged before it (in its reported duration)
    plan_s: float = math.nan  # a move: the planner's price of it, turns aside (field / v)


@dataclass
class RegionObservation:
    """The region group being observed: its budget (planned t_obs) and where it was seen."""

    group_id: str
    region_id: str
    budget_s: float
    start_s: float = math.nan
    points: list[tuple[float, float]] = field(default_factory=list)
    just_observed: bool = False


@dataclass
class Executive:
    """See the module docstring."""

    mission: Mission
    world: WorldModel
    name: str = "planner"
    inputs: tuple = (schema.MAP, schema.REGIONS, schema.CANDIDATES, schema.ROBOT_STATUS,
                     schema.ESTOP)
    outputs: tuple = (schema.ROBOT_COMMAND, schema.PLAN, schema.PLANNER_MARKERS, schema.SUMMARY)
    requires: tuple = ("recorder", "robot_io", "mapper", "perception")
    tables: VerificationTables = field(default_factory=VerificationTables)
    next_id: int = 1
    in_flight: Step | None = None
    in_flight_id: int = 0
    queue: list[Step] = field(default_factory=list)
    wait_upto_ns: int | None = None
    start_ns: int | None = None
    now_ns: int = 0
    robot_xy: tuple[float, float] = (math.nan, math.nan)
    robot_yaw: float = math.nan
    cycle: int = 0
    plans: list[dict] = field(default_factory=list)
    steps_done: list[dict] = field(default_factory=list)
    path_m: list[list[float]] = field(default_factory=list)
    failures: Counter = field(default_factory=Counter)
    excluded: set[str] = field(default_factory=set)
    verify_attempts: Counter = field(default_factory=Counter)
    failed_views: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    time_ratio: float = 1.0
    region_obs: RegionObservation | None = None
    refused_entries: list[tuple[float, float]] = field(default_factory=list)
    deadline_dropped: set[str] = field(default_factory=set)  # groups the guard refused
    group_values: dict[str, float] = field(default_factory=dict)  # of the newest plan
    leg_excess_s: list[float] = field(default_factory=list)  # per move sent: model - field
    finishing: str = ""
    finished: bool = False
    home_known: set[str] | None = None  # open candidates when the robot was sent home
    home_replans: int = 0
    _last_beat_s: float = 0.0
    estopped: bool = False
    _estop_since_s: float | None = None
    _wait_since_s: float | None = None
    _wait_start_s: float = 0.0
    _rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    search_clock: Callable[[], float] | None = None  # the node's wall clock (s), injected

    # -- Handler -----------------------------------------------------------------------
    def start(self) -> Sequence[Output]:
        """The paper's initial state: observe several directions at the entrance."""
        self.robot_xy = self.mission.goal_xy
        self.path_m.append(list(self.robot_xy))
        step = Step("look_around", {"pan_rad": list(self.mission.look_around_pan_rad)},
                    group_id="initial")
        return self._send(step)

    def handle(self, received: Received) -> Sequence[Output]:
        topic, msg = received.topic, received.msg
        if topic is schema.ROBOT_STATUS:
            return self._on_status(msg)
        if topic is schema.ESTOP:
            return self._on_estop(bool(msg.data))
        self.world.update(topic.name, msg)
        return self._maybe_continue()

    def _on_estop(self, engaged: bool) -> Sequence[Output]:
        """An operator's e-stop pauses the mission (robot_io fails the running action; that
        is no failure of its group); releasing it resumes with a new plan."""
        if engaged == self.estopped or self.finished:
            return ()
        self.estopped = engaged
        if engaged:
            log.warning("e-stop engaged: paused (ends after %.0f s held)", ESTOP_TIMEOUT_S)
            self._estop_since_s = None
            return ()
        log.info("e-stop released: going on")
        if self.in_flight is None and self.finishing and not self.at_goal():
            return self._go_home(self.finishing)  # stopped on the way home
        if self.in_flight is None and self.wait_upto_ns is None:
            self.wait_upto_ns = -1  # nothing pending: plan from the current state
        return self._maybe_continue()

    def tick(self, wall_s: float) -> Sequence[Output]:
        """Heartbeats while an action runs; a log line when the state is late; the end of a
        mission whose e-stop is held ``ESTOP_TIMEOUT_S`` (the operator's wall clock)."""
        out: list[Output] = []
        if self.estopped and not self.finished:
            if self._estop_since_s is None:
                self._estop_since_s = wall_s
            elif wall_s - self._estop_since_s >= ESTOP_TIMEOUT_S and self.in_flight is None:
                self.finishing = "e-stop"
                return self._finish()
        if self.in_flight is not None and wall_s - self._last_beat_s >= HEARTBEAT_S:
            self._last_beat_s = wall_s
            out.append(Output(schema.ROBOT_COMMAND, codec.make(
                schema.ROBOT_COMMAND.type, command_id=0, action="heartbeat", yaw_rad=math.nan)))
        if self.wait_upto_ns is not None and not self.finished:
            if self._wait_since_s is None:
                self._wait_since_s = self._wait_start_s = wall_s
            elif wall_s - self._wait_start_s >= WAIT_GIVE_UP_S and not self.estopped:
                log.error("no consistent map/regions/candidates for %.0f s: ending the "
                          "mission", wall_s - self._wait_start_s)
                self.finishing = (f"map, regions or candidates stopped arriving (waited "
                                  f"{WAIT_GIVE_UP_S:.0f} s)")
                return self._finish()
            elif wall_s - self._wait_since_s > WAIT_WARN_S:
                log.warning("still waiting for map/regions/candidates up to %.3f s "
                            "(map, regions or candidates stopped arriving?)",
                            self.wait_upto_ns / 1e9)
                self._wait_since_s = wall_s
        else:
            self._wait_since_s = None
        return out

    # -- status and consistency ----------------------------------------------------------
    def _on_status(self, msg: Any) -> Sequence[Output]:
        if self.in_flight is None or msg.command_id != self.in_flight_id:
            return ()
        stamp_ns = stamps.to_ns(msg.header.stamp)
        if self.start_ns is None:
            self.start_ns = stamp_ns
        self.now_ns = stamp_ns
        if msg.state not in (DONE, FAILED):
            return ()
        step = self.in_flight
        self.in_flight = None
        if math.isfinite(msg.pose_x_m) and math.isfinite(msg.pose_y_m):
            self.robot_xy = (float(msg.pose_x_m), float(msg.pose_y_m))
        if math.isfinite(msg.pose_yaw_rad):
            self.robot_yaw = float(msg.pose_yaw_rad)
        self._record(step, msg)
        self.wait_upto_ns = stamps.to_ns(msg.last_sensor_stamp)
        if msg.state == FAILED and (self.estopped or msg.reason.startswith("e-stop")):
            log.warning("%s for %s stopped by the e-stop", step.action, step.group_id or "-")
            self.queue.clear()  # re-planned on release; no failure counted
        elif msg.state == FAILED:
            self._failed(step, msg.reason)
        return self._maybe_continue()

    def _record(self, step: Step, msg: Any) -> None:
        if step.action == "move" and msg.state == DONE:
            self.path_m += [[float(x), float(y)] for x, y in
                            zip(step.fields["path_x_m"], step.fields["path_y_m"], strict=True)]
        self.path_m.append(list(self.robot_xy))
        if msg.state == DONE and math.isfinite(step.estimate_s) and step.estimate_s > 1.0:
            ratio = (float(msg.duration_s) - step.charge_s) / step.estimate_s
            if self.mission.loss.kind in ("soft", "hard"):
                self.time_ratio = min(MAX_TIME_RATIO, max(self.time_ratio, ratio))
        if step.action == "verify" and msg.state == DONE:
            for cid in str(step.fields.get("target_id", "")).split("+"):
                if cid:  # verified ones drop out of planning: their views do not matter
                    self.failed_views.setdefault(cid, []).append(self.robot_xy)
        ro = self.region_obs
        if ro is not None and step.action == "observe" and step.group_id == ro.group_id \
                and msg.state == DONE:
            if math.isnan(ro.start_s):
                ro.start_s = self._elapsed_s() - float(msg.duration_s)
            ro.points.append(self.robot_xy)
            ro.just_observed = True
        self.steps_done.append({
            "command_id": int(msg.command_id), "action": step.action, "group": step.group_id,
            "target_m": list(step.target_xy) if step.target_xy else list(self.robot_xy),
            "state": "done" if msg.state == DONE else "failed", "reason": msg.reason,
            "duration_s": float(msg.duration_s), "estimate_s": step.estimate_s,
            "t_s": self._elapsed_s(),
        })

    def _failed(self, step: Step, reason: str) -> None:
        log.warning("%s for %s failed: %s", step.action, step.group_id or "-", reason)
        self.queue.clear()
        if step.action == "move" and step.fields.get("path_x_m"):
            a, b = self._refused_segment(step, reason)
            log.info("the robot refused %s -> %s: planning around it", np.round(a, 2).tolist(),
                     np.round(b, 2).tolist())
            self.world.refuse(a, b, self.robot_xy)
        if step.action == "move" and step.group_id.startswith("region:") and step.target_xy:
            self.refused_entries.append(step.target_xy)
        if step.group_id and step.group_id not in ("initial", "home"):
            self.failures[step.group_id] += 1
            if self.failures[step.group_id] >= MAX_FAILURES:
                self._exclude(step.group_id, f"failed {MAX_FAILURES} times: {reason}")

    def _refused_segment(self, step: Step, reason: str
                         ) -> tuple[tuple[float, float], tuple[float, float]]:
        """The segment of a refused move the robot objected to: the one ending at the
        waypoint its reason names ("waypoint K", robot_io's wording), else the last one (a
        viewpoint too close to furniture the map shows only the legs of)."""
        f = step.fields
        path = [(float(x), float(y)) for x, y in zip(f["path_x_m"], f["path_y_m"], strict=True)]
        found = REFUSED_WAYPOINT.search(reason)
        k = int(found.group(1)) if found else len(path) - 1
        k = min(max(k, 0), len(path) - 1)
        return (self.robot_xy if k == 0 else path[k - 1]), path[k]

    def _exclude(self, group_id: str, reason: str) -> None:
        members = group_id.split(":", 1)[-1].split("+")
        log.warning("dropping group %s for the rest of the mission: %s", group_id, reason)
        self.excluded.update(members)

    def _maybe_continue(self) -> Sequence[Output]:
        if self.in_flight is not None or self.finished or self.wait_upto_ns is None:
            return ()
        if self.estopped:
            return ()
        if not self.world.consistent(self.wait_upto_ns):
            return ()
        self.wait_upto_ns = None
        if self.finishing:
            if self._new_since_home() and self.home_replans < MAX_HOME_REPLANS:
                self.home_replans += 1
                log.info("new candidate(s) seen on the way home (%s): planning again",
                         ", ".join(sorted(self._new_since_home())))
                self.finishing = ""
                return self._plan()
            return self._finish()
        return self._decide()

    def _new_since_home(self) -> set[str]:
        """Open candidates that were not known when the robot was sent home."""
        if self.home_known is None or not self.at_goal():
            return set()
        return {c.id for c in self.world.open_candidates(self.excluded)} - self.home_known

    def at_goal(self) -> bool:
        """The robot stands at home (within a grid cell)."""
        return math.dist(self.robot_xy, self.mission.goal_xy) < 0.1

    def _decide(self) -> Sequence[Output]:
        """The next command on a consistent state: the group's next step, or a new plan."""
        if self.queue:
            return self._issue(self.queue.pop(0))
        follow_up = self._continue_region()
        if follow_up:
            self.queue = follow_up[1:]
            return self._issue(follow_up[0])
        return self._plan()

    # -- the hard-deadline invariant -------------------------------------------------------
    def _issue(self, step: Step, charge: bool = False) -> Sequence[Output]:
        """Send ``step`` (and check the steps queued after it) unless, under the hard
        deadline, their estimated end plus the estimated way home would not be before
        t_limit; then drop the group and plan again without it."""
        why = self._deadline_problem([step, *self.queue], charge)
        if not why:
            return self._send(step, charge)
        log.info("deadline: not starting %s for %s: %s", step.action, step.group_id, why)
        self.queue.clear()
        self.region_obs = None
        self._exclude(step.group_id, why)
        self.deadline_dropped.add(step.group_id)
        return self._send(Step("observe", {"pan_rad": [0.0]}, group_id="replan"))

    def _deadline_problem(self, steps: Sequence[Step], charge: bool) -> str:
        """Why ``steps`` from now, then home, should not start ('' if they may): under the
        hard deadline, the robot would not be home before t_limit less the home reserve,
        after all of them or after any first part of them (a later step may still be refused,
        and the robot goes home from there); under the soft one, the loss they add (the
        robot home after them rather than now) exceeds their group's value."""
        hard, soft = self.mission.hard_deadline, self.mission.loss.kind == "soft"
        if not (hard or soft) or not steps or steps[0].group_id in GUARD_FREE:
            return ""
        start_s = self._elapsed_s() + (self.mission.planning_charge_s if charge else 0.0)
        t_limit = self.mission.loss.t_limit_s
        if hard:
            limit_s = t_limit - self._home_reserve_s()
            for k in range(len(steps), 0, -1):
                steps_s, home_s = self._projected_s(steps[:k])
                if not start_s + steps_s + home_s < limit_s:
                    part = "" if k == len(steps) else f" (after its first {k} step(s))"
                    return (f"it would end at {start_s + steps_s:.1f} s{part} and the robot "
                            f"be home at {start_s + steps_s + home_s:.1f} s, not before "
                            f"t_limit {t_limit:.1f} s less the {t_limit - limit_s:.1f} s "
                            f"home reserve")
            return ""
        steps_s, home_s = self._projected_s(steps)
        end_s = start_s + steps_s
        if end_s + home_s < t_limit:
            return ""
        now_s = self._elapsed_s() + self._home_s(self.robot_xy, self.robot_yaw) * self._scale()
        added = self.mission.loss(end_s + home_s) - self.mission.loss(now_s)
        value = self.group_values.get(steps[0].group_id, math.inf)
        if not added > value:
            return ""
        return (f"home at {end_s + home_s:.1f} s after it (t_limit {t_limit:.1f} s) adds "
                f"{added:.1f} of loss, more than its value {value:.1f}")

    def _home_reserve_s(self) -> float:
        """Kept free before a hard t_limit: the way home is estimated on the map of now, and
        what the robot sees on the way can add a corner to it; one corner costs about the
        turn a leg of unknown heading needs (a quarter turn at the declared yaw rate), times
        the learned margin. 0 without a motion model or a hard deadline."""
        if not self.mission.hard_deadline or self.mission.motion is None:
            return 0.0
        return self.mission.motion.leg_turn_allowance_s() * self._scale()

    def _planning_loss(self) -> Loss:
        """The loss the planner plans against: a hard t_limit less the home reserve, so it
        plans only what the guard will send."""
        loss = self.mission.loss
        if not self.mission.hard_deadline or loss.kind != "hard":
            return loss
        return replace(loss, t_limit_s=loss.t_limit_s - self._home_reserve_s())

    def _projected_s(self, steps: Sequence[Step], with_home: bool = True
                     ) -> tuple[float, float]:
        """(how long ``steps`` take from the robot's pose, the way home from where they
        end), by the motion model, each scaled by the learned margin."""
        scale = self._scale()
        xy, yaw, total_s = self.robot_xy, self.robot_yaw, 0.0
        for step in steps:
            est, xy, yaw = self._estimate_from(step, xy, yaw)
            total_s += est * scale
        return total_s, (self._home_s(xy, yaw) * scale if with_home else 0.0)

    def _home_s(self, xy: tuple[float, float], yaw: float) -> float:
        """The estimated way home from a pose (inf if there is none)."""
        if math.dist(xy, self.mission.goal_xy) < 0.05:
            return 0.0
        path = self._path(xy, self.mission.goal_xy)
        if path is None:
            return math.inf
        return self._estimate_from(Step("move", {"path_x_m": path[:, 0].tolist(),
                                                 "path_y_m": path[:, 1].tolist()}),
                                   xy, yaw)[0]

    def _estimate_from(self, step: Step, xy: tuple[float, float], yaw: float
                       ) -> tuple[float, tuple[float, float], float]:
        """(duration, end position, end heading) of ``step`` from a pose, by the declared
        motion model (services.planner.core.motion); without one, the step's own estimate."""
        m, f = self.mission.motion, step.fields
        est = step.estimate_s if math.isfinite(step.estimate_s) else 0.0
        end_yaw = f.get("yaw_rad", math.nan)
        if step.action == "move":
            path = np.column_stack([f["path_x_m"], f["path_y_m"]]).reshape(-1, 2)
            if m is not None:
                est, yaw = m.path_s(xy, yaw, path, end_yaw)
            end_xy = (float(path[-1, 0]), float(path[-1, 1])) if len(path) else xy
            return est, end_xy, yaw
        if m is None:
            return est, xy, end_yaw if math.isfinite(end_yaw) else yaw
        if step.action == "look_around":
            pans = f.get("pan_rad") or [0.0]
            return m.look_around_s(yaw, pans), xy, yaw + float(pans[-1])
        if step.action in ("observe", "verify"):
            turn = m.turn_s(yaw, end_yaw)
            dwell = m.dwell_s(step.action, len(f.get("pan_rad") or [0.0]))
            return turn + dwell, xy, end_yaw if math.isfinite(end_yaw) else yaw
        return est, xy, yaw

    # -- observing a region until it is mapped ------------------------------------------
    def _scale(self) -> float:
        """The learned margin on every estimate under a deadline (soft or hard): the same
        estimates that keep the hard deadline feed the soft loss."""
        return self.time_ratio if self.mission.loss.kind in ("soft", "hard") else 1.0

    def _travel_s(self, target: tuple[float, float]) -> float:
        """The planner's travel time from the robot to ``target`` (unscaled; inf if none)."""
        fn = self.world.travel_time_fn(self.mission.params.v_robot_m_s)
        t = np.asarray(fn(np.asarray([self.robot_xy], float), np.asarray([target], float)))
        return float(t.reshape(-1)[0]) if t.size else math.inf

    def _nearest_entry(self, entries: Sequence[Sequence[float]]
                       ) -> tuple[tuple[float, float], float] | None:
        """The reachable entry point nearest in travel time, skipping refused ones."""
        pts = [(float(e[0]), float(e[1])) for e in entries
               if not any(math.dist(e, r) < REVISIT_MIN_M for r in self.refused_entries)]
        if not pts:
            return None
        fn = self.world.travel_time_fn(self.mission.params.v_robot_m_s)
        tt = np.asarray(fn(np.asarray([self.robot_xy], float), np.asarray(pts, float)),
                        float).reshape(-1)
        if tt.size != len(pts) or not np.any(np.isfinite(tt)):
            return None
        i = int(np.argmin(np.where(np.isfinite(tt), tt, np.inf)))
        return pts[i], float(tt[i])

    def _continue_region(self) -> list[Step]:
        """Another move + observation of the region being observed (module docstring)."""
        ro = self.region_obs
        if ro is None or not ro.just_observed:
            return []
        ro.just_observed = False
        region = next((r for r in (self.world.regions.regions if self.world.regions else [])
                       if f"R{r.id}" == ro.region_id), None)
        if ro.region_id.startswith(UNLOOKED_PREFIX):  # looked at once; what remains of it
            self.excluded.add(ro.region_id)  # after the coverage update has another id
            return []
        if region is None or not region.entry_points:
            log.info("%s mapped after %d observation(s)", ro.group_id, len(ro.points))
            return []
        if len(ro.points) >= MAX_REGION_OBSERVES:
            return []
        entries = [(float(p.x), float(p.y)) for p in region.entry_points]
        centre = (float(region.centroid.x), float(region.centroid.y))
        view = self.world.centre_in_view(entries, centre)
        in_view = [e for e, v in zip(entries, view, strict=True) if v]
        entry = (self._nearest_entry(in_view) if in_view else None) or \
            self._nearest_entry(entries)
        if entry is None:
            return []
        target, travel_s = entry
        if min(math.dist(target, p) for p in ro.points) < REVISIT_MIN_M:
            return []
        move = self._move_step(target, ro.group_id, travel_s)
        if move is None:
            return []
        centroid = (float(region.centroid.x), float(region.centroid.y))
        observe = Step("observe", {"yaw_rad": bearing(target, centroid),
                                   "pan_rad": list(OBSERVE_PAN_RAD)},
                       self.mission.params.t_map_s, ro.group_id, target)
        steps = ([move] if move.fields["path_x_m"] else []) + [observe]
        spent = self._elapsed_s() - ro.start_s
        next_s, _ = self._projected_s(steps, with_home=False)
        if not spent + next_s <= ro.budget_s:
            log.info("%s: %.1f m2 still unknown, but %.1f s spent + %.1f s next > planned "
                     "t_obs %.1f s: re-planning", ro.group_id, float(region.area_m2), spent,
                     next_s, ro.budget_s)
            return []
        log.info("%s: %.1f m2 still unknown: observing again from %s", ro.group_id,
                 float(region.area_m2), np.round(target, 2).tolist())
        return steps

    # -- planning ------------------------------------------------------------------------
    def _elapsed_s(self) -> float:
        return 0.0 if self.start_ns is None else (self.now_ns - self.start_ns) / 1e9

    def _plan(self) -> Sequence[Output]:
        self.cycle += 1
        self.region_obs = None
        m = self.mission
        params = self._planning_params()
        elapsed = self._elapsed_s() + m.planning_charge_s
        # a robot inside the inflated map (it filled in around it) plans from its first step
        start = self.world.escape_xy(self.robot_xy) or self.robot_xy
        state = self.world.state(start, m.goal_xy, elapsed, self.excluded)
        plan = plan_observations(state, params, self._planning_loss(),
                                 self.world.travel_time_fn(m.params.v_robot_m_s, self._scale()),
                                 self.world.p_recog_fn(self.failed_views), self.tables,
                                 rng=self._rng,
                                 line_of_sight_fn=self.world.line_of_sight_fn(),
                                 budget=self._search_budget())
        for dropped in plan.dropped:
            log.info("group dropped by the planner: %s", dropped)
        self.plans.append(self._plan_record(plan))
        self.group_values = {g.id: float(g.value) for g in plan.groups}
        outputs = [Output(schema.PLAN, self._plan_msg(plan))]
        steps = self._steps_for(plan) or self._last_look(plan)
        if not steps:
            return outputs + self._go_home(self._why_home(plan))
        self.queue = steps[1:]
        return outputs + self._issue(steps[0], charge=True)

    def _last_look(self, plan: Plan) -> list[Step]:
        """Under the hard deadline, before going home: the most valuable single look that
        the planner rejected but that fits by the guard's own estimate ('' problem from
        ``_deadline_problem``). The planner prices every leg and verification with
        allowances for headings it does not know (a quarter turn each); here the robot's
        heading and both paths are known, so the look is estimated as it would be sent.
        At most ``MAX_LAST_LOOKS`` looks are estimated (a path each) per plan."""
        if not self.mission.hard_deadline or self.mission.motion is None:
            return []
        looks = sorted(((float(lk["value"]), d["id"], lk) for d in plan.dropped
                        for lk in d.get("looks", ())), key=lambda t: (-t[0], t[1]))
        for _, gid, lk in looks[:MAX_LAST_LOOKS]:
            cid = gid.removeprefix("obj:")
            c = self.world.candidate(cid)
            if c is None or c.state != 0 or gid in self.excluded or cid in self.excluded \
                    or self.verify_attempts[cid] >= MAX_VERIFY_ATTEMPTS:
                continue
            target = (float(lk["viewpoint_m"][0]), float(lk["viewpoint_m"][1]))
            move = self._move_step(target, gid, self._travel_s(target))
            if move is None:
                continue
            steps = [move] if move.fields["path_x_m"] else []
            steps.append(self._verify_step(target, [c], gid))
            if not self._deadline_problem(steps, charge=True):
                self.verify_attempts[cid] += 1
                log.info("last look at %s from %s: fits by the guard's estimate (the "
                         "planner's was %.1f s)", cid, np.round(target, 2).tolist(),
                         float(lk["look_s"]))
                return steps
        return []

    def _search_budget(self) -> SearchBudget | None:
        """The order search's deterministic work budget, capped by the mission's wall-clock
        limit if it has one (then a plan may depend on the machine's speed)."""
        if self.mission.search_wall_s is None or self.search_clock is None:
            return None
        return SearchBudget(time_s=self.mission.search_wall_s, clock=self.search_clock)

    def _why_home(self, plan: Plan) -> str:
        """Why a plan with no group sends the robot home: nothing worth observing is left,
        or (under a deadline) what is left is worth something but does not fit (in the plan,
        or by the hard-deadline guard's own estimate)."""
        left = sorted({g.id for g in plan.groups if g.value > 0.0} | self.deadline_dropped)
        if not left:
            given_up = sorted(c.id for c in self.world.open_candidates(set())
                              if c.id in self.excluded)
            if given_up:  # still candidates, but every way to verify them failed
                return ("nothing left worth observing (given up: " + ", ".join(given_up[:4])
                        + (f" and {len(given_up) - 4} more" if len(given_up) > 4 else "")
                        + ")")
            return "nothing left worth observing"
        kind = self.mission.loss.kind
        what = ", ".join(left[:4]) + (f" and {len(left) - 4} more" if len(left) > 4 else "")
        if kind == "hard":
            return f"deadline: {what} would not end before t_limit"
        if kind == "soft":
            return f"deadline: {what} not worth its lateness"
        return f"nothing left worth observing ({what}: no reachable plan)"

    def _planning_params(self) -> PlannerParams:
        """The parameters planning uses: the declared ones plus what the motion model says
        every leg, verification and observation costs in turning (heading unknown when
        planning: a quarter turn), times the learned margin, and the planning cycle that
        follows every group (``replan_s``: the charge a lockstep clock takes per cycle)."""
        m, scale = self.mission, self._scale()
        p = replace(m.params, replan_s=m.planning_charge_s)
        if m.motion is None:
            return replace(p, t_verify_s=p.t_verify_s * scale, t_map_s=p.t_map_s * scale)
        turn_s = m.motion.leg_turn_allowance_s()
        observe_s = turn_s + m.motion.dwell_s("observe", len(OBSERVE_PAN_RAD))
        return replace(p, t_verify_s=(p.t_verify_s + turn_s) * scale,
                       t_map_s=max(p.t_map_s, observe_s) * scale,
                       leg_turn_s=self._leg_turn_s(turn_s) * scale)

    def _leg_turn_s(self, allowance_s: float) -> float:
        """What a leg costs beyond field distance / v: its first turn, from a heading that
        planning does not know (the quarter turn of ``allowance_s``), plus the mean, over
        the moves sent so far, of what the path walked costs beyond that turn and the
        field's time (turns at corners, detours around unknown space), from a prior of one
        pseudo-leg with none. A sent leg's own first turn is not learned from: it depends
        on where the robot happened to face (after the look-around, typically half a turn
        away), not on the legs still to plan."""
        n = len(self.leg_excess_s)
        return max(allowance_s + sum(self.leg_excess_s) / (1 + n), 0.0)

    def _steps_for(self, plan: Plan) -> list[Step]:
        action = plan.next_action
        if action.kind not in ("verify", "observe_region") or not action.target_m:
            return []
        target = (float(action.target_m[0]), float(action.target_m[1]))
        group = next((g for g in plan.groups if g.id == action.group_id), None)
        if action.kind == "observe_region" and group is not None and any(
                math.dist(target, r) < REVISIT_MIN_M for r in self.refused_entries):
            entry = self._nearest_entry(group.entry_points_m)
            if entry is None:
                self._exclude(action.group_id, "the robot refused the way to every entry point")
                return self._replan_now()
            target = entry[0]
        move = self._move_step(target, action.group_id, self._travel_s(target))
        if move is None:
            self._exclude(action.group_id, f"no path to {np.round(target, 2).tolist()}")
            return self._replan_now()
        steps = [move] if move.fields["path_x_m"] else []
        if action.kind == "observe_region":
            centroid = self.world.region_centroid(group.members[0] if group else "")
            if group is not None:
                self.region_obs = RegionObservation(action.group_id, group.members[0],
                                                    float(group.t_obs_s))
            yaw = bearing(target, centroid) if centroid else math.nan
            steps.append(Step("observe", {"yaw_rad": yaw, "pan_rad": list(OBSERVE_PAN_RAD)},
                              self.mission.params.t_map_s, action.group_id, target))
            return steps
        members = [self.world.candidate(cid) for cid in (group.members if group else [])]
        members = [c for c in members if c is not None and c.state == 0]
        for c in members:
            self.verify_attempts[c.id] += 1
            if self.verify_attempts[c.id] > MAX_VERIFY_ATTEMPTS:
                self._exclude(c.id, f"not verified after {MAX_VERIFY_ATTEMPTS} attempts")
        members = [c for c in members if c.id not in self.excluded]
        if not members:
            return self._replan_now()
        steps.append(self._verify_step(target, members, action.group_id))
        return steps

    def _verify_step(self, target: tuple[float, float], members: Sequence[Any],
                     group_id: str) -> Step:
        """Verify ``members`` from ``target``: face their mean bearing, one head pan per
        member if they lie more than 20 deg apart."""
        bearings = [bearing(target, (c.position.x, c.position.y)) for c in members]
        yaw = math.atan2(np.mean(np.sin(bearings)), np.mean(np.cos(bearings)))
        spread = max(abs(math.remainder(b - yaw, 2 * math.pi)) for b in bearings)
        pans = [0.0] if spread < math.radians(20) else \
            [math.remainder(b - yaw, 2 * math.pi) for b in bearings]
        return Step("verify", {"yaw_rad": yaw, "pan_rad": pans,
                               "target_id": "+".join(c.id for c in members)},
                    self.mission.params.t_verify_s * len(pans), group_id, target)

    def _replan_now(self) -> list[Step]:
        """After dropping a group: plan again at once (no robot action in between)."""
        return [Step("observe", {"pan_rad": [0.0]}, group_id="replan")]

    def _move_step(self, target: tuple[float, float], group_id: str, estimate_s: float
                   ) -> Step | None:
        if math.dist(self.robot_xy, target) < 0.05:
            return Step("move", {"path_x_m": [], "path_y_m": []}, 0.0, group_id, target)
        path = self._path(self.robot_xy, target)
        if path is None:
            return None
        plan_s = estimate_s if math.isfinite(estimate_s) else self._travel_s(target)
        return Step("move", {"path_x_m": path[:, 0].tolist(), "path_y_m": path[:, 1].tolist()},
                    estimate_s, group_id, target, plan_s=plan_s)

    def _path(self, a: tuple[float, float], b: tuple[float, float]) -> np.ndarray | None:
        """Waypoints the robot walks from a to b (None if unreachable): the map's shortest
        path (clear of unknown space where possible), pulled straight wherever the straight
        line stays on cells the robot may stand on, so it turns at corners only (every turn
        costs time in place)."""
        return self.world.walk_path(a, b)

    def _go_home(self, reason: str) -> Sequence[Output]:
        self.finishing = reason
        self.home_known = {c.id for c in self.world.open_candidates(self.excluded)}
        move = self._move_step(self.mission.goal_xy, "home", math.nan)
        if move is None or not move.fields["path_x_m"]:
            if move is None:
                self.finishing = f"{reason}; no path home"
            return self._finish()
        return self._send(move)

    def _finish(self) -> Sequence[Output]:
        self.finished = True
        doc = mission_summary(self)
        log.info("mission done after %.1f s: %s", doc["total_time_s"], doc["stop_reason"])
        msg = codec.make(
            schema.SUMMARY.type, header=stamps.header(self.now_ns, schema.FRAME_MAP),
            stop_reason=doc["stop_reason"], verified_count=len(doc["verified"]),
            candidate_count=len(doc["candidates"]), unknown_area_m2=doc["unknown_area_m2"],
            total_time_s=doc["total_time_s"], json=json.dumps(doc, sort_keys=True),
        )
        return [Output(schema.SUMMARY, msg)]

    # -- commands and messages -------------------------------------------------------------
    def _send(self, step: Step, charge: bool = False) -> Sequence[Output]:
        if step.group_id == "replan":
            self.wait_upto_ns = -1
            return self._maybe_continue()
        if self.mission.motion is not None:  # unknown heading (the first action): no
            # estimate to learn the margin from
            step.estimate_s = (self._estimate_from(step, self.robot_xy, self.robot_yaw)[0]
                               if math.isfinite(self.robot_yaw) else math.nan)
            if step.action == "move" and math.isfinite(step.estimate_s) \
                    and math.isfinite(step.plan_s):
                path = np.column_stack([step.fields["path_x_m"], step.fields["path_y_m"]])
                first_s = self.mission.motion.first_turn_s(self.robot_xy, self.robot_yaw, path)
                self.leg_excess_s.append(step.estimate_s - first_s - step.plan_s)
        cid = self.next_id
        self.next_id += 1
        step.charge_s = self.mission.planning_charge_s if charge else 0.0
        self.in_flight, self.in_flight_id = step, cid
        fields = {"yaw_rad": math.nan, **step.fields}
        msg = codec.make(
            schema.ROBOT_COMMAND.type, header=stamps.header(self.now_ns, schema.FRAME_MAP),
            command_id=cid, action=step.action, target_id=fields.pop("target_id", ""),
            planning_charge_s=self.mission.planning_charge_s if charge else 0.0, **fields,
        )
        return [Output(schema.ROBOT_COMMAND, msg)]

    def _plan_record(self, plan: Plan) -> dict:
        return {"cycle": self.cycle, "elapsed_s": self._elapsed_s(),
                "groups": [s.group_id for s in plan.steps], "value": plan.total_value,
                "time_s": plan.total_time_s, "loss": plan.loss_value, "utility": plan.utility,
                "group_values": {g.id: g.value for g in plan.groups},
                "next_action": plan.next_action.kind}

    def _plan_msg(self, plan: Plan) -> Any:
        groups = {g.id: g for g in plan.groups}
        items = []
        for s in plan.steps:
            g = groups.get(s.group_id)
            target = g.entry_points_m[0] if g and g.entry_points_m else [math.nan, math.nan]
            items.append(codec.make(
                "eis_msgs/msg/PlanGroup", kind=s.kind, id=s.group_id,
                members=list(g.members) if g else [], value=float(s.value),
                t_mov_s=_f(s.t_mov_s), t_obs_s=_f(s.t_obs_s), t_cum_s=_f(s.t_cum_s),
                target=codec.make("geometry_msgs/msg/Point", x=float(target[0]),
                                  y=float(target[1])),
            ))
        return codec.make(
            schema.PLAN.type, header=stamps.header(self.now_ns, schema.FRAME_MAP),
            cycle=self.cycle, loss=self.mission.loss_name, elapsed_s=self._elapsed_s(),
            value=_f(plan.total_value), time_s=_f(plan.total_time_s),
            loss_value=_f(plan.loss_value), utility=_f(plan.utility), groups=items,
            next_action=plan.next_action.kind,
        )


def _f(x: float) -> float:
    return float(x)
