"""The ``eis`` command: one entry point for every service and tool of the testbed.

Each subcommand is a module with ``main(argv: list[str]) -> int``; modules are imported only
when their subcommand runs, so ``eis info`` does not pay for PyBullet or OpenCV.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import os
import sys
import threading
from pathlib import Path
from typing import NoReturn

from services import memory
from services.bus.schema import OPTIONAL_SERVICES, SERVICES
from services.launch.processes import die_with_parent

# subcommand -> module whose main(argv) implements it
COMMANDS: dict[str, str] = {
    "up": "services.launch.up",
    "hub": "services.launch.hub",
    "record": "services.recorder.node",
    "info": "services.recorder.info",
    "replay": "services.replay.main",
    "plan": "services.planner.offline",
    "calibrate": "services.perception.calibrate",
    "scenario": "services.scenario_cli",
    "mission": "services.mission.cli",
    "catalog": "services.mission.catalog",
    "bench": "services.bench.main",
    "estop": "services.launch.estop",
    "access": "services.launch.credentials",
    "msgs": "services.bus.ros_package",
}

# `eis service NAME` -> the node module of that service (the viewer runs only on request)
SERVICE_MODULES: dict[str, str] = {name: f"services.{name}.node"
                                   for name in (*SERVICES, *OPTIONAL_SERVICES)}

USAGE = f"""usage: eis COMMAND [ARGS]

commands:
  up          run the mission: hub + every service as local processes, recording to MCAP
  service     run one service: eis service {{{",".join(SERVICE_MODULES)}}} [--connect ENDPOINT]
  hub         run a Zenoh router (the stack's hub) on one endpoint
  record      record every project topic to an MCAP file (eis record -o FILE)
  info        print what an MCAP recording holds
  replay      feed a recording to a service and diff its outputs, or play it onto the bus
  plan        offline order planning on a scenario's known state (paper Table II)
  calibrate   build a mission's appearance model by rendering its catalog in the simulator
  scenario    write a generated room as a scenario file, list or show scenarios
  mission     check a mission file (what the robot is told) and print a summary
  catalog     add reference photos of an object class to a mission's catalog
  bench       run many rooms against the oracle and greedy baselines (eis bench rooms)
  estop       set or release the robot's e-stop as the operator (eis estop on|off)
  access      the bus's credentials and the hub's access control (eis access secrets|config)
  msgs        write (or --check) the ament package ros/eis_msgs from services/bus/msg

'eis COMMAND --help' explains each one.
"""


#: A directory: every ``eis`` process writes the names of the modules it had loaded when it
#: ended to ``DIR/<command>.<pid>.modules`` (tests check that no service loads ``sim``).
MODULES_REPORT_ENV = "EIS_MODULES_REPORT"


def _report_modules_at_exit(args: list[str]) -> None:
    """With ``EIS_MODULES_REPORT`` set: at exit, write ``sorted(sys.modules)`` there."""
    directory = os.environ.get(MODULES_REPORT_ENV)
    if not directory:
        return
    name = "-".join(args[:2]) if args[:1] == ["service"] else (args[0] if args else "eis")
    path = Path(directory) / f"{name}.{os.getpid()}.modules"

    def write() -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(sorted(sys.modules)) + "\n")

    atexit.register(write)


def _run(module_name: str, argv: list[str]) -> int:
    module = importlib.import_module(module_name)
    try:
        return int(module.main(argv) or 0)
    except ValueError as exc:
        # imported here, not at the top: the bus's modules (numpy, rosbags: ~0.1 s) would
        # otherwise load before `eis up` starts its fork server; whoever raised it has them
        from services.bus.ros_graph import DistroError

        if not isinstance(exc, DistroError):
            raise
        print(f"eis: {exc}", file=sys.stderr)  # EIS_ROS_DISTRO names what the bus cannot speak
        return 2


def _service_help() -> int:
    """``eis service --help``: every service and its flags (each service's own --help)."""
    print(f"usage: eis service {{{','.join(SERVICE_MODULES)}}} [FLAGS]\n")
    for name in SERVICE_MODULES:
        module = importlib.import_module(SERVICE_MODULES[name])
        print(f"== eis service {name} ==", flush=True)
        try:
            module.parse_args(["--help"])
        except SystemExit:
            pass
        print(flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``eis COMMAND ...``; as the process's entry point (``argv`` None: the ``eis``
    script, ``python -m services.cli``) it then ends the process (:func:`exit_now`)."""
    code = _dispatch(argv)
    if argv is None:
        exit_now(code)
    return code


def exit_now(code: int) -> NoReturn:
    """End this process with ``code``, skipping the interpreter's teardown of every module:
    0.3-0.6 s of CPU in a process that loaded SciPy and matplotlib, which ``eis up`` waits
    for at each stop and ``eis replay`` pays at its end. What a normal exit does that matters
    is kept: the atexit handlers run (logging's flush, the modules report) and stdout and
    stderr are flushed. With another non-daemon thread still running it exits normally
    instead (that thread would be killed)."""
    main_thread = threading.main_thread()
    if any(t is not main_thread and t.is_alive() and not t.daemon
           for t in threading.enumerate()):
        sys.exit(code)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def _dispatch(argv: list[str] | None) -> int:
    die_with_parent()  # a child of `eis up` dies with it (a no-op otherwise)
    memory.tune()  # glibc keeps freed heap: every service frees MB-sized arrays per message
    args = list(sys.argv[1:] if argv is None else argv)
    _report_modules_at_exit(args)
    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0
    command, rest = args[0], args[1:]
    if command == "service":
        if rest and rest[0] in ("-h", "--help", "help"):
            return _service_help()
        if not rest or rest[0] not in SERVICE_MODULES:
            print(f"eis service: name one of {', '.join(SERVICE_MODULES)}", file=sys.stderr)
            return 2
        return _run(SERVICE_MODULES[rest[0]], rest[1:])
    if command not in COMMANDS:
        print(f"eis: unknown command {command!r}\n\n{USAGE}", file=sys.stderr)
        return 2
    if command == "up":  # its fork server's imports start before the launcher's own
        from services.launch.zygote import start_early

        start_early(rest)
    return _run(COMMANDS[command], rest)


if __name__ == "__main__":
    sys.exit(main())
