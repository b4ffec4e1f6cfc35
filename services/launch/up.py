"""``eis up``: the main job. One summarization mission with every service as a local process.

Starts the Zenoh hub (``eis hub``), the recorder, robot_io, mapper, perception and planner
(the list is ``services.bus.schema.SERVICES``, shared with docker-compose.yml), streams their
logs with a ``[name]`` prefix, follows the mission on the bus, and when the planner publishes
``/summary`` writes ``DIR/summary.json`` and ``DIR/summary.png`` beside ``DIR/recording.mcap``,
stops every process and exits 0. If a service dies first, it e-stops the robot (as the
operator), stops robot_io, then the rest, and exits 1, naming the service and its last log
lines; a timeout or an interruption e-stops the robot too.

Trust: each run gets fresh random credentials for every identity (``OUT/access/``, mode 0700,
passwords 0600, deleted at the end) and a hub config whose access control comes from the
topic table (``services.bus.access``); each service is the hub's client under its own name,
and ``eis up`` itself follows the mission as the operator (``eis estop on --auth
OUT/access`` works during the run). ``--no-auth`` runs the open stack of peers instead.
Children die with ``eis up``, kill -9 included (``services.launch.processes``). Each
service (and each restart) is a fork of a process that has imported their modules once
(``services.launch.zygote``); ``--no-fork`` starts each as a fresh interpreter instead.
Values that make no sense (a negative deadline, port or seed, a zero timeout) are refused,
exit 2.

Inputs: ``/summary``, ``/planner/plan``, ``/robot/status`` (for progress). Outputs: files.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import json
import logging
import math
import os
import socket
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn, TextIO

from services.bus import access, codec, schema
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.limits import grid_problem
from services.bus.mcap_io import recording_segments
from services.bus.node_runner import RECOVER_ENV
from services.bus.summary_check import summary_json_problem
from services.bus.zenoh_bus import Bus, BusConfig, Inbox, Publisher
from services.launch import credentials
from services.launch.estop import ENDPOINT_FILE
from services.launch.processes import Reaper, ServiceProcess, first_dead, stop_all, wait_until
from services.launch.summary_files import planner_facts, preload_drawing, write_summary_files
from services.launch.zygote import BACKENDS, Zygote, preload_modules

log = logging.getLogger("up")

LOSSES = ("none", "soft", "hard")
PLANNERS = ("eis", "greedy")
# what eis up follows (as the operator): progress lines, the map and the summary
FOLLOWED = (schema.SUMMARY, schema.PLAN, schema.ROBOT_STATUS, schema.MAP)
# rebuilt from the log; the recorder continues the recording in a new segment
RESTARTABLE = ("recorder", "mapper", "perception", "planner", "viewer")
MAX_RESTARTS = 3  # per service and mission
RESTART_BACKOFF_S = 0.5  # doubled after each restart
PRELOAD_NICE = 10  # the summary-drawing preload yields to the mission (services run at 0)
ESTOP_MATCH_S = 1.0  # how long a failing launcher waits for robot_io's e-stop subscriber
ESTOP_HALT_S = 0.5  # what robot_io gets to halt on the e-stop before it is stopped
# stopped after the rest, in this order: the viewer and the recorder once every publisher has
# exited (they have then received what it sent; the viewer forwards it to its clients, the
# recorder drains it to the file), the hub last (every session closes while it still
# routes); the others are stopped together
STOP_LAST = (schema.VIEWER, schema.RECORDER, "hub")


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and exit code 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(kind: type, low: float, low_ok: bool, what: str) -> Callable[[str], float]:
    """An argparse type: a finite ``kind`` above ``low`` (or equal to it if ``low_ok``)."""

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not math.isfinite(value) or value < low or (value == low and not low_ok):
            raise argparse.ArgumentTypeError(f"must be {what}, not {text}")
        return value

    return parse


POSITIVE_S = _number(float, 0.0, False, "a positive number of seconds")
POSITIVE_HZ = _number(float, 0.0, False, "a positive rate in Hz")
NON_NEGATIVE_HZ = _number(float, 0.0, True, "a rate >= 0 Hz")
SEED = _number(int, 0, True, "an integer >= 0")


def _port(text: str) -> int:
    port = _number(int, 0, True, "a port in 0..65535")(text)
    if port > 65535:
        raise argparse.ArgumentTypeError(f"must be a port in 0..65535, not {text}")
    return int(port)


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The flags of ``eis up`` (ARCHITECTURE.md, Command line); bad values exit 2."""
    p = _OneLineParser(prog="eis up", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper_fig10",
                   help="simulator scenario (name or TOML path): the world robot_io's PyBullet "
                        "backend builds, and the mission it tells the robot")
    p.add_argument("--mission", default=None,
                   help="mission file (or shipped name) the services are told instead of the "
                        "scenario's; with --backend ros2 the whole configuration")
    p.add_argument("--loss", choices=LOSSES, default=None,
                   help="deadline loss L1/L2/L3 (default: the mission's [planner] loss)")
    p.add_argument("--t-limit", type=POSITIVE_S, default=None, help="deadline t_limit in s")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--planner", choices=PLANNERS, default="eis",
                   help="eis: the paper's planner; greedy: nearest candidate/frontier baseline")
    p.add_argument("--backend", choices=BACKENDS, default=BACKENDS[0])
    p.add_argument("--seed", type=SEED, default=None, help="seed (default: the scenario's)")
    p.add_argument("--out", type=Path, default=None, help="output folder")
    p.add_argument("--port", type=_port, default=7447,
                   help="hub port on 127.0.0.1 (0: any free)")
    p.add_argument("--timeout-s", type=POSITIVE_S, default=1800.0, help="wall-time limit")
    p.add_argument("--max-restarts", type=_number(int, 0, True, "an integer >= 0"),
                   default=MAX_RESTARTS,
                   help="restarts of a crashed recorder, mapper, perception or planner "
                        "(0: none)")
    p.add_argument("--quiet", action="store_true", help="do not stream the services' logs")
    p.add_argument("--no-fork", action="store_true",
                   help="start each service as a fresh interpreter, not as a fork of one that "
                        "has imported their modules (services.launch.zygote): slower start")
    p.add_argument("--lrf-hz", type=POSITIVE_HZ, default=None,
                   help="simulated LRF rate override")
    p.add_argument("--camera-walking-hz", type=NON_NEGATIVE_HZ, default=None,
                   help="simulated camera rate while walking (0: only when observing)")
    p.add_argument("--no-auth", action="store_true",
                   help="no credentials nor access control: the open stack of peers "
                        "(to measure or debug; anyone on the host can then drive the robot)")
    p.add_argument("--view", action="store_true",
                   help="also start the viewer: the live stack in the Foxglove app")
    p.add_argument("--view-port", type=_port, default=8765,
                   help="the viewer's Foxglove WebSocket port on 127.0.0.1")
    return p.parse_args(argv)


def free_port() -> int:
    """A currently free TCP port on loopback."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_open(port: int) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:port."""
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def service_argv(name: str, args: argparse.Namespace, out_dir: Path) -> list[str]:
    """The ``eis`` arguments that start service ``name`` for this mission."""
    common = ["service", name]
    mission = ["--mission", mission_cli_arg(args, out_dir)]
    if name == "recorder":
        # the recording says how every service was started, so replays rebuild them
        services = {n: service_argv(n, args, out_dir)[2:] for n in schema.SERVICES
                    if n != "recorder"}
        mission = {k: str(v) for k, v in vars(args).items()
                   if k not in ("quiet", "no_fork") and not k.startswith("_")}
        return [*common, "-o", str(out_dir / "recording.mcap"),
                "--metadata", f"eis.services={json.dumps(services)}",
                "--metadata", f"eis.mission={json.dumps(mission)}"]
    if name == "robot_io":
        # the simulator builds the scenario's world; a real robot's drivers need no file
        world = ["--scenario", str(args.scenario)] if args.backend == "pybullet" else []
        told = mission if args.mission is not None and args.backend == "pybullet" else []
        argv = [*common, *world, *told, "--backend", args.backend, "--clock", args.clock]
        for flag, value in (("--seed", args.seed), ("--lrf-hz", args.lrf_hz),
                            ("--camera-walking-hz", args.camera_walking_hz)):
            argv += [flag, str(value)] if value is not None else []
        return argv
    if name == "planner":
        loss = ["--loss", args.loss] if args.loss is not None else []
        argv = [*common, *mission, *loss, "--clock", args.clock, "--planner", args.planner]
        return argv + (["--t-limit", str(args.t_limit)] if args.t_limit is not None else [])
    return [*common, *mission]


def mission_cli_arg(args: argparse.Namespace, out_dir: Path) -> str:
    """What the services' ``--mission`` says: ``--mission``, else the scenario's mission file
    (a shipped one by name, so recordings replay from any checkout); a scenario whose
    mission is an inline table has it written to ``out_dir/mission.toml``. Checked once
    (structure and files; a MissionError is the launcher's exit 2)."""
    cached = getattr(args, "_mission_arg", None)
    if cached is not None:
        return cached
    from services.mission.load import load_mission, mission_arg, scenario_mission
    from services.mission.write import write_mission

    m = load_mission(args.mission) if args.mission is not None else \
        scenario_mission(args.scenario)
    if m.source:
        arg = mission_arg(m.source)
    else:
        arg = str(write_mission(m, out_dir / "mission.toml").resolve())
    args._mission_arg = arg
    return arg


def default_out_dir() -> Path:
    """``recordings/runs/<UTC timestamp>/`` (ignored by git)."""
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path("recordings") / "runs" / stamp


def progress_line(received: object) -> str | None:
    """A line a person can follow for a plan or a robot status message."""
    topic, msg = received.topic, received.msg  # type: ignore[attr-defined]
    if topic is schema.PLAN:
        steps = " -> ".join(g.id for g in msg.groups) or "(go home)"
        return (
            f"plan #{msg.cycle}: {steps}  V={msg.value:.1f} t={msg.time_s:.1f}s "
            f"L={msg.loss_value:.2f} U={msg.utility:.2f}  elapsed {msg.elapsed_s:.1f}s"
        )
    if topic is schema.ROBOT_STATUS:
        state = ("accepted", "running", "done", "failed")[min(msg.state, 3)]
        reason = f" ({msg.reason})" if msg.reason else ""
        return f"robot: {msg.action} #{msg.command_id} {state}{reason}"
    return None


@dataclass(frozen=True)
class Trust:
    """Who each process is on this run's bus: credentials and the hub's config (or none)."""

    endpoint: str
    domain_id: int
    creds: credentials.Credentials | None = None  # None: --no-auth
    hub_config: Path | None = None

    @classmethod
    def make(cls, directory: Path, endpoint: str, auth: bool) -> Trust:
        """Fresh credentials and hub config in ``directory`` (nothing with ``auth`` off)."""
        domain_id = BusConfig.from_env(connect=endpoint).domain_id
        if not auth:
            return cls(endpoint, domain_id)
        creds = credentials.generate(directory.resolve())
        hub_config = creds.directory / "hub.json5"
        config = access.router_config([endpoint], str(creds.dictionary_file), domain_id)
        hub_config.write_text(access.to_json5(config, "the hub of one `eis up` run"))
        (creds.directory / ENDPOINT_FILE).write_text(endpoint + "\n")
        return cls(endpoint, domain_id, creds, hub_config)

    def hub_argv(self) -> list[str]:
        """The ``eis`` arguments of the hub."""
        if self.hub_config is None:
            return ["hub", "--listen", self.endpoint]
        return ["hub", "--config", str(self.hub_config)]

    def env(self, identity: str | None) -> dict[str, str]:
        """The environment of a child whose bus session is ``identity`` (None: the hub)."""
        env = {"EIS_CONNECT": self.endpoint, "EIS_ZENOH_USER": "", "EIS_ZENOH_PASSWORD_FILE": ""}
        if self.creds is not None and identity is not None:
            env |= {**self.creds.env(identity), "ZENOH_CONFIG": ""}  # a user's file would bypass
        return env

    def bus_config(self, identity: str) -> BusConfig:
        """The launcher's own session, as ``identity``."""
        if self.creds is None:
            return BusConfig(connect=(self.endpoint,), domain_id=self.domain_id)
        return BusConfig(connect=(self.endpoint,), mode="client", domain_id=self.domain_id,
                         user=identity, password_file=str(self.creds.password_file(identity)))

    def close(self) -> None:
        """Delete the passwords (the hub config stays, for the record)."""
        if self.creds is not None:
            self.creds.remove_secrets()


def run(args: argparse.Namespace) -> int:
    """Start the stack, follow the mission, stop everything; the exit code of ``eis up``."""
    stop = stop_on_signals()
    out_dir = args.out or default_out_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    port = args.port or free_port()
    if port_open(port):
        log.error("port %d is in use (another hub?): pass --port 0 for a free one", port)
        return 1
    endpoint = f"tcp/127.0.0.1:{port}"
    trust = Trust.make(out_dir / "access", endpoint, auth=not args.no_auth)
    out = sys.stdout if not args.quiet else open("/dev/null", "w")  # noqa: SIM115
    reaper = Reaper()
    zygote = None if args.no_fork else Zygote(preload_modules(args.backend))
    procs = [ServiceProcess("hub", trust.hub_argv(), env=trust.env(None), out=out,
                            reaper=reaper)]
    try:
        codec.typestore()  # load the message types once, while the hub starts
        if not wait_until(lambda: port_open(port) or procs[0].returncode is not None, 20):
            return _failed(procs, procs[0], "the hub did not start listening")
        # the summary files' imports, while this waits for the fork server's preload (one
        # core is idle then) rather than during the mission, which has both busy
        threading.Thread(target=_preload_drawing, name="preload-drawing", daemon=True).start()
        with Bus(trust.bus_config(schema.OPERATOR), "launcher") as bus:
            inbox = Inbox(bus, FOLLOWED)
            estop = bus.publisher(schema.ESTOP)  # declared now: matched when it is needed
            start_viewer(args, trust, out, reaper, procs, zygote)
            for name in schema.SERVICES:
                procs.append(ServiceProcess(name, service_argv(name, args, out_dir),
                                            env=trust.env(name), out=out, reaper=reaper,
                                            zygote=zygote))
                if name == "recorder" and bus.wait_for_nodes(["recorder"], 30, stop):
                    dead = first_dead(procs)
                    return _failed(procs, dead or procs[-1], "the recorder did not come up")
            log.info("stack up on %s; mission %s (%s), loss %s", endpoint,
                     mission_cli_arg(args, out_dir), args.backend, args.loss or "the mission's")
            if trust.creds is not None:
                log.info("e-stop: eis estop on --auth %s", trust.creds.directory)
            latest: dict[str, object] = {}
            supervisor = Supervisor(
                lambda name: ServiceProcess(name, service_argv(name, args, out_dir),
                                            env={**trust.env(name), RECOVER_ENV: "1"},
                                            out=out, reaper=reaper, zygote=zygote),
                args.max_restarts)
            summary = _follow(procs, inbox, stop, args.timeout_s, latest, supervisor)
            if isinstance(summary, ServiceProcess):
                why = supervisor.why(summary)
                write_failure(out_dir, summary, why)
                return _failed(procs, summary, why, estop)
            if summary is None:
                log.error("no summary: %s", "interrupted" if stop.is_set() else "timed out")
                halt_robot(procs, estop)
                stop_all(procs, last=STOP_LAST)
                return 1
        # the summary files are drawn while the stack stops (that is mostly waiting for exits)
        planner_argv = service_argv("planner", args, out_dir)[2:]
        with ThreadPoolExecutor(1, thread_name_prefix="summary-files") as pool:
            drawing = pool.submit(_write_summary_files, out_dir, summary,
                                  latest.get(schema.MAP.name), planner_argv)
            codes = stop_all(procs, last=STOP_LAST)
            written = drawing.result()
        bad = {n: c for n, c in codes.items() if c not in (0, -15)}
        if bad:
            log.warning("services exited with non-zero codes at stop: %s", bad)
        print(f"mission done: {summary.stop_reason}")  # type: ignore[attr-defined]
        for path in [*recording_segments(out_dir / "recording.mcap"), *written]:
            print(f"wrote {path}")
        return 0
    finally:
        stop_all(procs, last=STOP_LAST)
        if zygote is not None:
            zygote.close()
        reaper.close()
        trust.close()
        if out is not sys.stdout:
            out.close()


def _preload_drawing() -> None:
    """The summary files' imports, ahead of the mission's end (``preload_drawing``); at a low
    priority on Linux (this thread alone: ``setpriority`` on its thread id), so it takes the
    CPU the mission leaves idle, not the robot's."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), PRELOAD_NICE)
    try:
        preload_drawing()
    except Exception as exc:  # the summary files then import it themselves, and say why
        log.debug("could not preload the drawing: %s", exc)


def _write_summary_files(out_dir: Path, summary: object, grid: object | None,
                         planner_argv: list[str]) -> list[Path]:
    """The summary files, the timeline's deadline and class values from the flags the planner
    was started with (what the recording's ``eis.services`` metadata says too)."""
    return write_summary_files(out_dir, summary, grid, planner_facts(planner_argv))


def start_viewer(args: argparse.Namespace, trust: Trust, out: TextIO, reaper: Reaper,
                 procs: list[ServiceProcess], zygote: Zygote | None = None) -> None:
    """With ``--view``: start the viewer (``services.viewer.node``, identity ``viewer``,
    subscribe-only) before the services, so it sees the mission from its start."""
    if not args.view:
        return
    argv = ["service", schema.VIEWER, "--port", str(args.view_port),
            "--mission", mission_cli_arg(args, args.out or Path("."))]
    argv += ["--loss", args.loss] if args.loss is not None else []
    argv += ["--t-limit", str(args.t_limit)] if args.t_limit is not None else []
    procs.append(ServiceProcess(schema.VIEWER, argv, env=trust.env(schema.VIEWER), out=out,
                                reaper=reaper, zygote=zygote))
    log.info("live view: open https://app.foxglove.dev/?ds=foxglove-websocket&ds.url="
             "ws://localhost:%d and import services/viewer/foxglove_layout.json",
             args.view_port)


def halt_robot(procs: list[ServiceProcess], estop: Publisher | None) -> bool:
    """Before anything else stops: e-stop the robot, give it time to halt, stop robot_io.

    Returns whether the e-stop was sent (robot_io running and subscribed).
    """
    robot = next((p for p in procs if p.name == "robot_io"), None)
    if robot is None or robot.returncode is not None:
        return False
    sent = estop is not None and wait_until(estop.matched, ESTOP_MATCH_S)
    if sent:
        assert estop is not None
        estop.publish(codec.make(schema.ESTOP.type, data=True), time.time_ns())
        log.warning("e-stop sent to robot_io")
        time.sleep(ESTOP_HALT_S)
    else:
        log.error("could not e-stop robot_io (no subscriber): stopping it")
    robot.stop()
    return sent


def _follow(
    procs: list[ServiceProcess],
    inbox: Inbox,
    stop: object,
    timeout_s: float,
    latest: dict[str, object],
    supervisor: Supervisor | None = None,
) -> object | ServiceProcess | None:
    """Print progress until the summary arrives (returned), a service dies for good (it
    is returned; ``supervisor`` restarts the ones that may be), or time is up.

    ``latest`` keeps the newest message per topic (the map for the summary files).
    """
    deadline = time.monotonic() + timeout_s
    refused: dict[str, int] = {}  # reason -> count, each reason logged once
    while time.monotonic() < deadline and not stop.is_set():  # type: ignore[attr-defined]
        dead = first_dead(procs)
        if dead is not None:
            if supervisor is None or not supervisor.restart(procs, dead):
                return dead
            continue
        received = inbox.get(timeout_s=0.2)
        if received is None:
            continue
        problem = _unusable(received)
        if problem:
            if problem not in refused:
                log.error("ignoring a %s that cannot be used: %s", received.topic.name, problem)
            refused[problem] = refused.get(problem, 0) + 1
            continue
        latest[received.topic.name] = received.msg
        if received.topic is schema.SUMMARY:
            return received.msg
        line = progress_line(received)
        if line:
            print(f"[mission] {line}", flush=True)
    return None


class Supervisor:
    """Restarts a crashed recorder, mapper, perception or planner (bounded, with backoff).

    A restarted mapper, perception or planner rebuilds its state from the mission's log
    before it rejoins (``services.bus.node_runner.recover``); a restarted recorder continues
    the recording in its next segment file (``recording.1.mcap``, ...), serves the log from
    every segment and gets what it missed from the publishers' caches
    (``services.recorder.node``). Meanwhile the lockstep robot holds still (robot_io's
    watchdog hold, and its hold while the recorder is down). Each restart has
    ``RECOVER_ENV`` set. robot_io is not restarted (a real robot's drivers are the truth, and
    the simulator's state cannot be restored): its crash ends the mission with the robot
    stopped, as does a service that crashed ``MAX_RESTARTS`` times.
    """

    def __init__(self, start: Callable[[str], ServiceProcess],
                 max_restarts: int = MAX_RESTARTS) -> None:
        self._start = start
        self.max_restarts = max_restarts
        self.restarts: dict[str, int] = {}

    def restart(self, procs: list[ServiceProcess], dead: ServiceProcess) -> bool:
        """Replace ``dead`` in ``procs`` by a recovering copy; False if it may not be."""
        n = self.restarts.get(dead.name, 0)
        if dead.name not in RESTARTABLE or n >= self.max_restarts:
            return False
        self.restarts[dead.name] = n + 1
        delay_s = RESTART_BACKOFF_S * 2 ** n
        log.warning("%s exited (code %s): restart %d of %d in %.1f s, recovering from the "
                    "mission's log", dead.name, dead.returncode, n + 1, self.max_restarts,
                    delay_s)
        dead.stop()
        time.sleep(delay_s)
        procs[procs.index(dead)] = self._start(dead.name)
        return True

    def why(self, dead: ServiceProcess) -> str:
        """The stop reason of a mission that ``dead`` ended."""
        n = self.restarts.get(dead.name, 0)
        if n and n >= self.max_restarts:
            return f"{dead.name} kept crashing ({n} restarts)"
        return f"{dead.name} exited before the summary"


def write_failure(out_dir: Path, dead: ServiceProcess, why: str) -> Path:
    """``failure.json`` of a mission a service ended: its stop reason (no summary.json is
    written: nothing was summarised, and a pretend summary would be scored as one)."""
    path = out_dir / "failure.json"
    doc = {"stop_reason": why, "service": dead.name, "exit_code": dead.returncode,
           "last_log_lines": list(dead.tail)}
    path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return path


def _unusable(received: object) -> str | None:
    """Why a followed message cannot be used (a /summary that is not a summary, a /map that
    is not a map: the summary files would crash on them), or None."""
    topic, msg = received.topic, received.msg  # type: ignore[attr-defined]
    if topic is schema.SUMMARY:
        return summary_json_problem(msg.json)
    if topic is schema.MAP:
        return grid_problem(msg)
    return None


def _failed(
    procs: list[ServiceProcess], dead: ServiceProcess, why: str, estop: Publisher | None = None
) -> int:
    code = dead.returncode
    halt_robot(procs, estop)
    stop_all(procs, last=STOP_LAST)
    tail = "\n".join(f"    {line}" for line in dead.tail) or "    (no output)"
    print(
        f"eis up: service '{dead.name}' failed (exit code {code}): {why}\n"
        f"  last log lines of {dead.name}:\n{tail}",
        file=sys.stderr,
    )
    return 1


def main(argv: list[str]) -> int:
    """Entry point of ``eis up``."""
    setup_logging("up")
    args = parse_args(argv)
    args.out = args.out or default_out_dir()
    from services.mission.load import MissionError

    try:
        mission_cli_arg(args, args.out)
    except MissionError as exc:  # a bad mission file: one line naming the key or file
        print(f"eis up: {exc}", file=sys.stderr)
        return 2
    return run(args)
