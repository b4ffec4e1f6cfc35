"""The greedy baseline as a planner mode (``--planner greedy``): nearest candidate, else nearest
frontier, home when the deadline leaves only the way home.

Same protocol as the executive (it is one, with another decision step): one action at a time,
decide only on a consistent state (map, regions and candidates up to the action's last sensor
stamp), so decisions depend on stamps, never on arrival time. Each decision:

1. Verify the nearest unverified candidate that can be reached: go to the nearest reachable
   of the 8 viewpoints on the circle of radius min(max recognisable range, 1.5 m) around it
   (viewpoints tried before for that candidate are skipped) and send ``verify`` facing it; a
   candidate is given up after ``MAX_VERIFY_ATTEMPTS`` attempts, as in the executive.
2. Else go to the nearest frontier (``core.frontiers``: explore_lite-style clusters of free
   cells bordering unknown room cells, at least one robot diameter long) by travel time and
   ``observe`` there facing the unknown cells near it. A frontier goal is blacklisted once
   observed (a frontier still there afterwards did not change) or when its move failed.
3. Else go home: ``greedy: no frontier or candidate left``. Once home (and consistent), it
   decides once more: a candidate or frontier seen on the way home is taken up, so with no
   deadline it stops only when none is left.

Deadline (soft and hard losses): before sending each command it checks that now + the
command's estimate (the decision's moves and observations, plus the planning charge) + the
travel home from where the command ends fits within t_limit; if not, it goes home and ends
(``greedy: deadline, time left = travel home``). Estimates are the executive's (path length /
v, t_map, t_verify per pan), scaled under the hard loss by the worst measured/estimated ratio
seen (``Executive._scale``), exactly as the executive plans. With no deadline it stops when no
frontier and no candidate is left.

Every decision publishes a ``/planner/plan`` with one group (the candidate or the frontier,
with its estimated move and observation times) or none (going home); the mission ends like
the executive's: move home, then ``/summary`` (``summary.mission_summary``).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.bus import codec, schema, stamps
from services.bus.node_runner import Output
from services.mapper.core.room import polygon_mask
from services.planner.core.frontiers import (
    Frontier,
    FrontierParams,
    find_frontiers,
    nearest_frontier,
    nearest_point,
    verification_viewpoints,
    with_targets,
)
from services.planner.executive import (
    FAILED,
    MAX_VERIFY_ATTEMPTS,
    OBSERVE_PAN_RAD,
    REVISIT_MIN_M,
    Executive,
    Step,
)
from services.planner.world_model import bearing

log = logging.getLogger("planner")

VERIFY_RANGE_CAP_M = 1.5
MAX_DECISIONS = 400
MAX_TRIES_PER_DECISION = 8
REASON_DONE = "greedy: no frontier or candidate left"
REASON_DEADLINE = "greedy: deadline, time left = travel home"
REASON_LIMIT = f"greedy: {MAX_DECISIONS} decisions"


@dataclass
class Decision:
    """One greedy choice: its group, commands and estimated times (unscaled)."""

    kind: str  # "objects" or "frontier"
    group_id: str
    members: list[str]
    value: float
    target_m: tuple[float, float]
    steps: list[Step]
    t_mov_s: float
    t_obs_s: float


@dataclass
class GreedyExecutive(Executive):
    """See the module docstring."""

    room_outline_m: tuple[tuple[float, float], ...] = ()
    frontier_params: FrontierParams = field(
        default_factory=lambda: FrontierParams(min_size_m=0.6, blacklist_radius_m=0.6))
    blacklist_m: list[tuple[float, float]] = field(default_factory=list)
    tried_viewpoints: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    _room_mask: tuple[Any, np.ndarray] | None = field(default=None, repr=False)
    _homing_done: bool = False  # walking home because nothing was left (look again there)

    # -- the decision step (replaces the executive's plan -> group steps) --------------
    def _decide(self) -> Sequence[Output]:
        if self.queue:
            step = self.queue[0]
            fits, _ = self._fits(self.queue, charge_s=0.0)
            if not fits:
                self.queue.clear()
                log.info("greedy: %s for %s no longer fits before t_limit with the way home",
                         step.action, step.group_id)
                return self._home_decision(REASON_DEADLINE)
            return self._send(self.queue.pop(0))
        return self._next_decision()

    def _next_decision(self, at_home: bool = False) -> Sequence[Output]:
        if self.cycle >= MAX_DECISIONS:
            return self._home_decision(REASON_LIMIT)
        decision = self._verify_decision() or self._frontier_decision()
        if decision is None:
            return self._end_at_home() if at_home else self._home_decision(REASON_DONE)
        fits, time_s = self._fits(decision.steps, charge_s=self.mission.planning_charge_s)
        if not fits:
            log.info("greedy: %s would end at %.1f s with the way home > t_limit %.1f s",
                     decision.group_id, time_s, self.mission.loss.t_limit_s)
            return self._home_decision(REASON_DEADLINE)
        self.cycle += 1
        outputs = [Output(schema.PLAN, self._decision_msg(decision, time_s))]
        self.queue = decision.steps[1:]
        return outputs + list(self._send(decision.steps[0], charge=True))

    def _home_decision(self, reason: str) -> Sequence[Output]:
        """Publish a plan with no group (going home) and send the robot home."""
        self.cycle += 1
        home_s = self._home_s(self.robot_xy, self.robot_yaw)
        outputs = [Output(schema.PLAN, self._decision_msg(None, self._elapsed_s() + home_s))]
        outputs += self._go_home(reason)
        self._homing_done = reason == REASON_DONE and self.in_flight is not None
        return outputs

    def _new_since_home(self) -> set[str]:
        """The executive's re-plan at home is replaced by :meth:`_finish`'s own decision."""
        return set()

    def _finish(self) -> Sequence[Output]:
        """Home with nothing left: unless the way home showed something new (no deadline)."""
        if self._homing_done:
            self._homing_done = False
            self.finishing = ""
            return self._next_decision(at_home=True)
        return super()._finish()

    def _end_at_home(self) -> Sequence[Output]:
        self.finishing = REASON_DONE
        return super()._finish()

    # -- deadline -------------------------------------------------------------------------
    def _fits(self, steps: Sequence[Step], charge_s: float) -> tuple[bool, float]:
        """(fits, projected mission end): now + charge + the steps' estimates + the way home
        from where they end (the executive's motion-model estimates, turns included, times
        the learned margin) against t_limit."""
        steps_s, home_s = self._projected_s(steps)
        end_s = self._elapsed_s() + charge_s + steps_s + home_s
        if self.mission.loss.kind == "none":
            return True, end_s
        return end_s < self.mission.loss.t_limit_s, end_s

    # -- candidates -----------------------------------------------------------------------
    def _travel_from_robot(self, points: np.ndarray) -> np.ndarray:
        fn = self.world.travel_time_fn(self.mission.params.v_robot_m_s)
        return np.asarray(fn(np.asarray([self.robot_xy], float), points), float).reshape(-1)

    def _verify_decision(self) -> Decision | None:
        """Verify the candidate whose nearest untried viewpoint is reached soonest."""
        for _ in range(MAX_TRIES_PER_DECISION):
            choice = self._nearest_viewpoint()
            if choice is None:
                return None
            cand, target, travel_s = choice
            move = self._move_step(target, f"obj:{cand.id}", travel_s)
            if move is None:
                self.tried_viewpoints.setdefault(cand.id, []).append(target)
                continue
            self.verify_attempts[cand.id] += 1
            c_xy = (float(cand.position.x), float(cand.position.y))
            t_verify_s = self.mission.params.t_verify_s
            verify = Step("verify", {"yaw_rad": bearing(target, c_xy), "pan_rad": [0.0],
                                     "target_id": cand.id},
                          t_verify_s, move.group_id, target)
            steps = ([move] if move.fields["path_x_m"] else []) + [verify]
            value = float(self.world.classes[cand.class_name].value)
            return Decision("objects", move.group_id, [cand.id], value, target, steps,
                            move.estimate_s, t_verify_s)
        return None

    def _nearest_viewpoint(self) -> tuple[Any, tuple[float, float], float] | None:
        owners: list[Any] = []
        points: list[np.ndarray] = []
        for c in self.world.open_candidates(self.excluded):
            if self.verify_attempts[c.id] >= MAX_VERIFY_ATTEMPTS:
                self._exclude(c.id, f"not verified after {MAX_VERIFY_ATTEMPTS} attempts")
                continue
            radius_m = min(self.world.classes[c.class_name].max_range_m, VERIFY_RANGE_CAP_M)
            vps = verification_viewpoints((c.position.x, c.position.y), radius_m,
                                          self.tried_viewpoints.get(c.id, ()), REVISIT_MIN_M)
            owners += [c] * len(vps)
            points.append(vps)
        if not owners:
            return None
        pts = np.concatenate(points, axis=0)
        best = nearest_point(pts, self._travel_from_robot)
        if best is None:
            return None
        i, travel_s = best
        return owners[i], (float(pts[i, 0]), float(pts[i, 1])), travel_s

    # -- frontiers ------------------------------------------------------------------------
    def _room(self, geometry: Any) -> np.ndarray:
        """The room prior rasterised on the map's grid (cached per grid geometry)."""
        if self._room_mask is None or self._room_mask[0] != geometry:
            self._room_mask = (geometry, polygon_mask(geometry, self.room_outline_m))
        return self._room_mask[1]

    def frontiers(self) -> list[Frontier]:
        """The current map's frontiers with targets (reachable ones, blacklist applied)."""
        occ = self.world.field().map
        found = find_frontiers(occ.data, self._room(occ.geometry), occ.origin_m,
                               occ.resolution_m, self.frontier_params, self.blacklist_m)
        return with_targets(found, self._travel_from_robot)

    def _frontier_decision(self) -> Decision | None:
        """Observe from the frontier reached soonest (refused paths are blacklisted)."""
        candidates = self.frontiers()
        for _ in range(MAX_TRIES_PER_DECISION):
            f = nearest_frontier(candidates)
            if f is None:
                return None
            move = self._move_step(f.target_m, f.id, f.travel_s)
            if move is None:
                self.blacklist_m.append(f.target_m)
                candidates = [g for g in candidates if g is not f]
                continue
            t_map_s = self.mission.params.t_map_s
            observe = Step("observe", {"yaw_rad": bearing(f.target_m, f.unknown_centroid_m),
                                       "pan_rad": list(OBSERVE_PAN_RAD)},
                           t_map_s, f.id, f.target_m)
            steps = ([move] if move.fields["path_x_m"] else []) + [observe]
            return Decision("frontier", f.id, [], 0.0, f.target_m, steps, move.estimate_s,
                            t_map_s)
        return None

    # -- bookkeeping ----------------------------------------------------------------------
    def _record(self, step: Step, msg: Any) -> None:
        """The executive's record, plus the greedy's blacklist and tried viewpoints."""
        super()._record(step, msg)
        if step.target_xy is None:
            return
        done_or_failed = step.action in ("observe", "verify") or msg.state == FAILED
        if step.group_id.startswith("frontier:") and done_or_failed:
            self.blacklist_m.append(step.target_xy)
        elif step.group_id.startswith("obj:") and done_or_failed:
            cid = step.group_id.split(":", 1)[1]
            self.tried_viewpoints.setdefault(cid, []).append(step.target_xy)

    def _decision_msg(self, d: Decision | None, time_s: float) -> Any:
        """``/planner/plan`` for one decision (and its record in the summary's plans)."""
        scale = self._scale()
        value = d.value if d else 0.0
        loss = float(self.mission.loss(time_s))
        self.plans.append({
            "cycle": self.cycle, "elapsed_s": self._elapsed_s(), "planner": "greedy",
            "groups": [d.group_id] if d else [], "value": value, "time_s": time_s,
            "loss": loss, "utility": value - loss,
            "group_values": {d.group_id: value} if d else {},
            "next_action": self._next_action(d),
        })
        groups = [] if d is None else [codec.make(
            "eis_msgs/msg/PlanGroup", kind=d.kind, id=d.group_id, members=d.members,
            value=float(d.value), t_mov_s=float(d.t_mov_s * scale),
            t_obs_s=float(d.t_obs_s * scale), t_cum_s=float((d.t_mov_s + d.t_obs_s) * scale),
            target=codec.make("geometry_msgs/msg/Point", x=d.target_m[0], y=d.target_m[1]))]
        return codec.make(
            schema.PLAN.type, header=stamps.header(self.now_ns, schema.FRAME_MAP),
            cycle=self.cycle, loss=self.mission.loss_name, elapsed_s=self._elapsed_s(),
            value=float(value), time_s=float(time_s), loss_value=loss,
            utility=float(value - loss), groups=groups, next_action=self._next_action(d))

    @staticmethod
    def _next_action(d: Decision | None) -> str:
        if d is None:
            return "go_home"
        return "verify" if d.kind == "objects" else "observe_frontier"
