"""``eis up``: the main job. One summarization mission with every service as a local process.

Starts the Zenoh hub (``eis hub``), the recorder, robot_io, mapper, perception and planner
(the list is ``services.bus.schema.SERVICES``, shared with docker-compose.yml), streams their
logs with a ``[name]`` prefix, follows the mission on the bus, and when the planner publishes
``/summary`` writes ``DIR/summary.json`` and ``DIR/summary.png`` beside ``DIR/recording.mcap``,
stops every process and exits 0. If a service dies first, it stops the rest and exits 1,
naming the service and its last log lines.

Inputs: ``/summary``, ``/planner/plan``, ``/robot/status`` (for progress). Outputs: files.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import logging
import socket
import sys
import time
from pathlib import Path

from services.bus import codec, schema
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.zenoh_bus import Bus, BusConfig, Inbox
from services.launch.processes import ServiceProcess, first_dead, stop_all, wait_until
from services.launch.summary_files import write_summary_files

log = logging.getLogger("up")

LOSSES = ("none", "soft", "hard")
PLANNERS = ("eis", "greedy")


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The flags of ``eis up`` (ARCHITECTURE.md, Command line)."""
    p = argparse.ArgumentParser(prog="eis up", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper_fig10", help="scenario name or TOML path")
    p.add_argument("--loss", choices=LOSSES, default="none", help="deadline loss L1/L2/L3")
    p.add_argument("--t-limit", type=float, default=None, help="deadline t_limit in s")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--planner", choices=PLANNERS, default="eis",
                   help="eis: the paper's planner; greedy: nearest candidate/frontier baseline")
    p.add_argument("--backend", choices=("pybullet", "ros2"), default="pybullet")
    p.add_argument("--seed", type=int, default=None, help="seed (default: the scenario's)")
    p.add_argument("--out", type=Path, default=None, help="output folder")
    p.add_argument("--port", type=int, default=7447, help="hub port on 127.0.0.1 (0: any free)")
    p.add_argument("--timeout-s", type=float, default=1800.0, help="wall-time limit")
    p.add_argument("--quiet", action="store_true", help="do not stream the services' logs")
    p.add_argument("--lrf-hz", type=float, default=None, help="simulated LRF rate override")
    p.add_argument("--camera-walking-hz", type=float, default=None,
                   help="simulated camera rate while walking (0: only when observing)")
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
    mission = ["--scenario", str(args.scenario)]
    if name == "recorder":
        # the recording says how every service was started, so replays rebuild them
        services = {n: service_argv(n, args, out_dir)[2:] for n in schema.SERVICES
                    if n != "recorder"}
        mission = {k: str(v) for k, v in vars(args).items() if k not in ("quiet",)}
        return [*common, "-o", str(out_dir / "recording.mcap"),
                "--metadata", f"eis.services={json.dumps(services)}",
                "--metadata", f"eis.mission={json.dumps(mission)}"]
    if name == "robot_io":
        argv = [*common, *mission, "--backend", args.backend, "--clock", args.clock]
        for flag, value in (("--seed", args.seed), ("--lrf-hz", args.lrf_hz),
                            ("--camera-walking-hz", args.camera_walking_hz)):
            argv += [flag, str(value)] if value is not None else []
        return argv
    if name == "planner":
        argv = [*common, *mission, "--loss", args.loss, "--clock", args.clock,
                "--planner", args.planner]
        return argv + (["--t-limit", str(args.t_limit)] if args.t_limit is not None else [])
    return [*common, *mission]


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
    env = {"EIS_CONNECT": endpoint}
    out = sys.stdout if not args.quiet else open("/dev/null", "w")  # noqa: SIM115
    procs = [ServiceProcess("hub", ["hub", "--listen", endpoint], env=env, out=out)]
    try:
        if not wait_until(lambda: port_open(port) or procs[0].returncode is not None, 20):
            return _failed(procs, procs[0], "the hub did not start listening")
        with Bus(BusConfig(connect=(endpoint,)), "launcher") as bus:
            inbox = Inbox(bus, (schema.SUMMARY, schema.PLAN, schema.ROBOT_STATUS, schema.MAP))
            for name in schema.SERVICES:
                procs.append(
                    ServiceProcess(name, service_argv(name, args, out_dir), env=env, out=out)
                )
                if name == "recorder" and bus.wait_for_nodes(["recorder"], 30, stop):
                    dead = first_dead(procs)
                    return _failed(procs, dead or procs[-1], "the recorder did not come up")
            log.info("stack up on %s; mission on %s, loss %s", endpoint, args.scenario, args.loss)
            latest: dict[str, object] = {}
            summary = _follow(procs, inbox, stop, args.timeout_s, latest)
            if isinstance(summary, ServiceProcess):
                return _failed(procs, summary, "it exited before the summary")
            if summary is None:
                log.error("no summary: %s", "interrupted" if stop.is_set() else "timed out")
                stop_all(procs)
                return 1
            time.sleep(0.5)  # let the recorder take the last messages
        codes = stop_all(procs)
        written = write_summary_files(out_dir, summary, latest.get(schema.MAP.name))
        bad = {n: c for n, c in codes.items() if c not in (0, -15)}
        if bad:
            log.warning("services exited with non-zero codes at stop: %s", bad)
        print(f"mission done: {summary.stop_reason}")  # type: ignore[attr-defined]
        for path in [out_dir / "recording.mcap", *written]:
            print(f"wrote {path}")
        return 0
    finally:
        stop_all(procs)
        if out is not sys.stdout:
            out.close()


def _follow(
    procs: list[ServiceProcess],
    inbox: Inbox,
    stop: object,
    timeout_s: float,
    latest: dict[str, object],
) -> object | ServiceProcess | None:
    """Print progress until the summary arrives (returned), a service dies, or time is up.

    ``latest`` keeps the newest message per topic (the map for the summary files).
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not stop.is_set():  # type: ignore[attr-defined]
        dead = first_dead(procs)
        if dead is not None:
            return dead
        received = inbox.get(timeout_s=0.2)
        if received is None:
            continue
        latest[received.topic.name] = received.msg
        if received.topic is schema.SUMMARY:
            return received.msg
        line = progress_line(received)
        if line:
            print(f"[mission] {line}", flush=True)
    return None


def _failed(procs: list[ServiceProcess], dead: ServiceProcess, why: str) -> int:
    code = dead.returncode
    stop_all(procs)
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
    codec.typestore()  # load message types once, before the stack starts
    return run(parse_args(argv))
