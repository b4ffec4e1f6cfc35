"""robot_io service: executes ``/robot/command`` actions on a robot and publishes its sensors.

Inputs: ``/robot/command`` (move, look_around, observe, verify, stop, heartbeat),
``/robot/estop`` (std_msgs/Bool; true halts and latches until false).
Outputs: ``/clock``, ``/tf``, ``/odom``, ``/scan``, ``/camera/image_raw``, ``/camera/depth``,
``/camera/camera_info``, ``/robot/status`` (accepted, running, done, failed + reason).

One action runs at a time: a new command while one runs is rejected (``failed``, "busy"),
except ``stop``, which halts at once. A bad command (unknown action, NaN or out-of-room target,
a path through a wall) gets ``failed`` with the reason and the robot does not move. A command
asking for more than ``services.bus.limits`` allows (planning charge, path points or length,
pans) is refused the same way, logged once per kind and counted in ``RobotIo.rejected``; an
action still running after ``MAX_ACTION_S`` of robot time fails. The planning charge is
interruptible like the action itself (stop, e-stop, watchdog, SIGTERM). The watchdog halts a
running action when neither a command nor a heartbeat has arrived for ``--watchdog-s`` of wall
time (and none arrives in ``WATCHDOG_GRACE_S`` once robot_io waits for one: a busy robot_io is
not a silent commander); with the simulator in lockstep it first holds the robot still, its
clock stopped, for up to ``LOCKSTEP_HOLD_S`` (a crashed planner that ``eis up`` restarts finds
the action where it was, so the mission ends as if nothing happened); it holds likewise while
the recorder it has seen is down, so the restarted recorder misses nothing. Clock modes
(ARCHITECTURE.md): ``lockstep`` runs actions as fast as the machine allows, time advancing only
through them; ``realtime`` paces sim time to wall time times ``--rate``.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from services.bus import limits, schema
from services.bus.cli_args import add_bus_args, bus_config
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.node_runner import Output, RecorderWatch, Rejections
from services.bus.zenoh_bus import Bus, BusConfig, Inbox, Received
from services.robot_io import messages
from services.robot_io.backend import (
    Backend,
    BackendError,
    Command,
    PoseEvent,
    ScanEvent,
    SensorEvent,
)

log = logging.getLogger("robot_io")

ACCEPTED, RUNNING, DONE, FAILED = 0, 1, 2, 3
MOTION_ACTIONS = ("move", "look_around", "observe", "verify")
LOCKSTEP_HOLD_S = 60.0  # a restarted planner is back well within this (eis up retries)
# before the watchdog fires, how long robot_io waits for contact already on its way: when
# robot_io itself was busy (a long step, the GIL, a starved CPU), Zenoh's threads may not
# yet have queued the heartbeats that came meanwhile; a quarter of the planner's 0.2 s
# heartbeat period, a small part of any watchdog
WATCHDOG_GRACE_S = 0.05


def command_from_msg(msg: object) -> Command:
    """A :class:`Command` from a RobotCommand message (shapes checked by the backend)."""
    xs = np.asarray(msg.path_x_m, dtype=float)  # type: ignore[attr-defined]
    ys = np.asarray(msg.path_y_m, dtype=float)  # type: ignore[attr-defined]
    if xs.shape != ys.shape:
        raise ValueError(f"path_x_m has {xs.size} points but path_y_m has {ys.size}")
    return Command(
        command_id=int(msg.command_id),  # type: ignore[attr-defined]
        action=str(msg.action),  # type: ignore[attr-defined]
        path_xy_m=np.stack([xs, ys], axis=1) if xs.size else np.zeros((0, 2)),
        yaw_rad=float(msg.yaw_rad),  # type: ignore[attr-defined]
        pan_rad=tuple(float(p) for p in msg.pan_rad),  # type: ignore[attr-defined]
        target_id=str(msg.target_id),  # type: ignore[attr-defined]
        planning_charge_s=float(msg.planning_charge_s),  # type: ignore[attr-defined]
    )


def bounds_problem(cmd: Command) -> tuple[str, str] | None:
    """(kind, reason) if ``cmd`` asks for more time than ``services.bus.limits`` allows.

    Checked before the backend's own checks: these values set how long the node would be
    busy (and how many messages it would publish) before it looks at its inbox again.
    """
    charge = cmd.planning_charge_s
    if not (math.isfinite(charge) and 0.0 <= charge <= limits.MAX_PLANNING_CHARGE_S):
        return "planning_charge", (f"planning_charge_s must be within [0, "
                                   f"{limits.MAX_PLANNING_CHARGE_S:g}] s, got {charge:g}")
    n = len(cmd.path_xy_m)
    if n > limits.MAX_PATH_POINTS:
        return "path", f"path has {n} points (at most {limits.MAX_PATH_POINTS})"
    length_m = float(np.sum(np.hypot(*np.diff(cmd.path_xy_m, axis=0).T))) if n > 1 else 0.0
    if length_m > limits.MAX_PATH_LENGTH_M:  # NaN points fall through to the backend's check
        return "path", f"path is {length_m:.0f} m long (at most {limits.MAX_PATH_LENGTH_M:g})"
    if len(cmd.pan_rad) > limits.MAX_PANS:
        return "pans", f"pan_rad has {len(cmd.pan_rad)} angles (at most {limits.MAX_PANS})"
    return None


@dataclass
class Pacer:
    """Holds sim time to wall time x rate in realtime mode; does nothing in lockstep."""

    realtime: bool
    rate: float = 1.0
    _origin: tuple[int, float] | None = field(default=None)

    def wait_for(self, stamp_ns: int, stop: threading.Event) -> None:
        """Sleep until wall time catches up with ``stamp_ns``."""
        if not self.realtime:
            return
        now = time.monotonic()
        if self._origin is None:
            self._origin = (stamp_ns, now)
        due = self._origin[1] + (stamp_ns - self._origin[0]) / 1e9 / self.rate
        if due > now:
            stop.wait(due - now)

    def lag_s(self, stamp_ns: int) -> float:
        """How far sim time at ``stamp_ns`` is behind wall time (realtime; 0 in lockstep)."""
        if not self.realtime or self._origin is None:
            return 0.0
        elapsed_s = (time.monotonic() - self._origin[1]) * self.rate
        return elapsed_s - (stamp_ns - self._origin[0]) / 1e9


class RobotIo:
    """The command loop around a backend (see the module docstring)."""

    def __init__(
        self,
        backend: Backend,
        bus: Bus,
        pacer: Pacer,
        watchdog_s: float,
        stop: threading.Event,
        hold_s: float = 0.0,
    ) -> None:
        self.backend = backend
        self.bus = bus
        self.pacer = pacer
        self.watchdog_s = watchdog_s
        self.stop = stop
        self.inbox = Inbox(bus, (schema.ROBOT_COMMAND, schema.ESTOP))
        self.estopped = False
        self.last_contact = time.monotonic()
        self.last_sensor_ns = 0
        self.last_scan_ns = 0
        self.last_image_ns = 0
        self.last_pose: PoseEvent | None = None
        self.pending: list[Received] = []
        self.rejected = Rejections("robot_io")
        # lockstep: how long a silent planner holds the robot before the watchdog fails it
        self.hold_s = hold_s
        # lockstep: a recorder that went down holds the robot too (the log must miss nothing)
        self.recorder = RecorderWatch(bus) if hold_s > 0 else None

    # --- publishing -------------------------------------------------------------------
    def publish(self, outputs: Iterable[Output]) -> None:
        self._await_recorder()
        for out in outputs:
            self.bus.publish(out.topic, out.msg)

    def _await_recorder(self) -> None:
        """Lockstep: while the recorder is down (``eis up`` restarts it) hold the robot still,
        its clock stopped, for up to ``hold_s``; what was sent before this noticed, its new
        life gets from the publishers' caches (``services.bus.mission_log``)."""
        if self.recorder is None or not self.recorder.down():
            return
        log.warning("the recorder is down: holding the robot until it is back (up to %.0f s)",
                    self.hold_s)
        if self.recorder.wait(self.hold_s, self.stop):
            log.info("the recorder is back: going on")
        elif not self.stop.is_set():
            log.error("no recorder after %.0f s: going on unrecorded", self.hold_s)

    def emit(
        self, events: Iterable[SensorEvent], interrupt: _Interrupt | None = None
    ) -> None:
        """Publish the messages of each sensor event (paced in realtime); with ``interrupt``,
        stop taking events once it fires (the backend's generator is then closed)."""
        for ev in events:
            if interrupt is not None and interrupt():
                return
            self.pacer.wait_for(ev.stamp_ns, self.stop)
            if isinstance(ev, PoseEvent):
                self.last_pose = ev
            else:
                self.last_sensor_ns = max(self.last_sensor_ns, ev.stamp_ns)
                if isinstance(ev, ScanEvent):
                    self.last_scan_ns = ev.stamp_ns
                else:
                    self.last_image_ns = ev.stamp_ns
            self.publish(messages.event_outputs(ev, self.backend.laser, self.backend.camera))

    def status(
        self, cmd_id: int, action: str, state: int, reason: str = "", duration_s: float = 0.0,
        *, logged: bool = False,
    ) -> None:
        """Publish the status of a command (a failure is logged unless ``logged`` already)."""
        pose = None
        if self.last_pose is not None:
            pose = self.last_pose.map_to_odom.compose(self.last_pose.odom_pose)
        if state == FAILED and not logged:
            log.warning("command %d (%s) failed: %s", cmd_id, action, reason)
        self.publish(
            [
                messages.status(
                    self.backend.now_ns(),
                    cmd_id,
                    action,
                    state,
                    reason,
                    self.last_sensor_ns,
                    duration_s,
                    pose,
                    self.last_scan_ns,
                    self.last_image_ns,
                )
            ]
        )

    # --- the loop ---------------------------------------------------------------------
    def run(self) -> None:
        """Publish the initial state, then serve commands until stopped."""
        self.emit(self.backend.advance(0.0))
        self.bus.declare_alive()
        log.info("ready (backend %s)", type(self.backend).__name__)
        while not self.stop.is_set():
            item = self.pending.pop(0) if self.pending else self.inbox.get(timeout_s=0.1)
            if item is not None:
                self.serve(item)
            try:
                self.emit(self.backend.idle())
                lag_s = self.pacer.lag_s(self.backend.now_ns())
                if lag_s > 0.05:  # realtime: time passes while the robot stands
                    self.emit(self.backend.advance(lag_s))
            except BackendError as exc:
                self.status(0, "idle", FAILED, f"robot failure: {exc}")

    def serve(self, item: Received) -> None:
        """Handle one command or e-stop message outside an action."""
        self.last_contact = time.monotonic()
        if item.topic is schema.ESTOP:
            self.set_estop(bool(item.msg.data))
            return
        msg = item.msg
        cmd_id, action = int(msg.command_id), str(msg.action)
        if action == "heartbeat":
            return
        if action == "stop":
            self.emit(self.backend.halt())
            self.status(cmd_id, action, DONE)
            return
        if action not in schema.ACTIONS:
            self.status(cmd_id, action, FAILED, f"unknown action {action!r}")
            return
        if self.estopped:
            self.status(cmd_id, action, FAILED, "e-stop engaged")
            return
        try:
            cmd = command_from_msg(msg)
            bounds = bounds_problem(cmd)
            if bounds:
                self.rejected.reject(bounds[0], schema.ROBOT_COMMAND.name, bounds[1])
                self.status(cmd_id, action, FAILED, bounds[1], logged=True)
                return
            reason = self.backend.check(cmd)
        except (ValueError, TypeError) as exc:
            reason = f"malformed command: {exc}"
        if reason:
            self.status(cmd_id, action, FAILED, reason)
            return
        self.execute(cmd)

    def execute(self, cmd: Command) -> None:
        """Run one accepted action to completion, interruption or failure."""
        self.status(cmd.command_id, cmd.action, ACCEPTED)
        start_ns = self.backend.now_ns()
        interrupt = _Interrupt(self)
        try:
            if cmd.planning_charge_s > 0:
                self.emit(self.backend.advance(cmd.planning_charge_s), interrupt)
            if not interrupt.reason:
                self.status(cmd.command_id, cmd.action, RUNNING)
                interrupt.deadline_ns = self.backend.now_ns() + round(limits.MAX_ACTION_S * 1e9)
                self.emit(self.backend.execute(cmd, interrupt))
        except BackendError as exc:
            self.emit(self.backend.halt())
            self.status(cmd.command_id, cmd.action, FAILED, f"robot failure: {exc}")
            return
        duration_s = (self.backend.now_ns() - start_ns) / 1e9
        if interrupt.reason:
            self.emit(self.backend.halt())
            self.status(cmd.command_id, cmd.action, FAILED, interrupt.reason, duration_s)
            return
        self.status(cmd.command_id, cmd.action, DONE, duration_s=duration_s)

    def set_estop(self, engaged: bool) -> None:
        if engaged and not self.estopped:
            log.warning("e-stop engaged: halting")
            self.emit(self.backend.halt())
        elif not engaged and self.estopped:
            log.info("e-stop released")
        self.estopped = engaged


class _Interrupt:
    """Checked between steps: stop, e-stop, watchdog, shutdown, the action's time limit."""

    def __init__(self, io: RobotIo) -> None:
        self.io = io
        self.reason = ""
        self.deadline_ns: int | None = None  # robot time by which the action must be over

    def _take(self, item: Received) -> None:
        """One message that arrived during the action."""
        io = self.io
        io.last_contact = time.monotonic()
        if item.topic is schema.ESTOP:
            io.set_estop(bool(item.msg.data))
            if io.estopped:
                self.reason = "e-stop engaged"
        elif item.msg.action == "stop":
            self.reason = f"stopped by command {item.msg.command_id}"
            io.pending.append(item)  # acknowledged as done once halted
        elif item.msg.action != "heartbeat":
            io.status(int(item.msg.command_id), str(item.msg.action), FAILED,
                      "busy: another command is running (send stop first)")

    def __call__(self) -> bool:
        io = self.io
        for item in io.inbox.drain():
            self._take(item)
        if (time.monotonic() - io.last_contact > io.watchdog_s and not self.reason
                and not self._late_contact(io)):
            if io.hold_s > 0 and self._hold(io):
                return bool(self.reason)
            self.reason = f"watchdog: no command or heartbeat for {io.watchdog_s:.1f} s"
        if self.deadline_ns is not None and io.backend.now_ns() > self.deadline_ns:
            self.reason = f"action ran longer than MAX_ACTION_S ({limits.MAX_ACTION_S:g} s)"
        if io.stop.is_set():
            self.reason = "robot_io shutting down"
        return bool(self.reason)

    def _late_contact(self, io: RobotIo) -> bool:
        """Whether a command or heartbeat arrives within ``WATCHDOG_GRACE_S``: a commander
        is silent only if nothing is on its way once robot_io itself waits."""
        item = io.inbox.get(timeout_s=WATCHDOG_GRACE_S)
        if item is None:
            return False
        for got in (item, *io.inbox.drain()):
            self._take(got)
        return True

    def _hold(self, io: RobotIo) -> bool:
        """Lockstep: a silent planner (crashed, being restarted) holds the simulated robot
        still, its clock stopped, instead of failing the action; True once contact is back
        within ``hold_s`` (the action then goes on as if nothing happened)."""
        log.warning("no command or heartbeat for %.1f s: holding the robot (up to %.0f s)",
                    io.watchdog_s, io.hold_s)
        until = time.monotonic() + io.hold_s
        while time.monotonic() < until and not io.stop.is_set():
            item = io.inbox.get(timeout_s=0.1)
            if item is not None:
                self._take(item)
                log.info("contact again: going on")
                return True
        return False


def make_backend(args: argparse.Namespace) -> Backend:
    """The backend the flags ask for (imported lazily: PyBullet or the ROS 2 bridge)."""
    if args.backend == "pybullet":
        from services.robot_io.pybullet_backend import PyBulletBackend

        return PyBulletBackend.from_scenario(args.scenario, seed=args.seed, lrf_hz=args.lrf_hz,
                                             camera_walking_hz=args.camera_walking_hz,
                                             mission=args.mission)
    from services.robot_io.ros2_backend import Ros2Backend

    return Ros2Backend.from_env(args)


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="eis service robot_io", description=__doc__.split("\n")[0])
    p.add_argument("--backend", choices=("pybullet", "ros2"), default="pybullet")
    p.add_argument("--scenario", default="paper_fig10",
                   help="pybullet: the scenario (name or TOML path) whose world is simulated")
    p.add_argument("--mission", default=None,
                   help="pybullet: a mission file told instead of the scenario's (the simulated "
                        "robot and catalog are its)")
    p.add_argument("--seed", type=int, default=None, help="noise seed (default: scenario's)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--rate", type=float, default=1.0, help="realtime: sim s per wall s")
    p.add_argument("--lrf-hz", type=float, default=None, help="pybullet: LRF rate override")
    p.add_argument("--camera-walking-hz", type=float, default=None,
                   help="pybullet: camera rate while walking (0: only when observing)")
    p.add_argument(
        "--watchdog-s",
        type=float,
        default=2.0,
        help="halt after this long without a command or heartbeat while an action runs",
    )
    p.add_argument(
        "--hold-s", type=float, default=None,
        help="lockstep simulator: hold the robot this long when the watchdog would fire "
             f"(default {LOCKSTEP_HOLD_S:g}; 0: fail at once; realtime / real robot: 0)")
    add_bus_args(p)
    return p.parse_args(argv)


def main(argv: list[str]) -> int:
    """Entry point of ``eis service robot_io``."""
    args = parse_args(argv)
    setup_logging("robot_io")
    stop = stop_on_signals()
    try:
        backend = make_backend(args)
    except Exception as exc:  # a bad scenario or an unreachable robot: say so and exit
        log.error("cannot start the %s backend: %s", args.backend, exc)
        return 1
    try:
        config: BusConfig = bus_config(args)
        with Bus(config, "robot_io") as bus:
            pacer = Pacer(args.clock == "realtime" and backend.simulated, args.rate)
            hold_s = 0.0
            if args.clock == "lockstep" and backend.simulated:
                hold_s = LOCKSTEP_HOLD_S if args.hold_s is None else max(args.hold_s, 0.0)
            RobotIo(backend, bus, pacer, args.watchdog_s, stop, hold_s).run()
    finally:
        backend.close()
    return 0
