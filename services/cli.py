"""The ``eis`` command: one entry point for every service and tool of the testbed.

Each subcommand is a module with ``main(argv: list[str]) -> int``; modules are imported only
when their subcommand runs, so ``eis info`` does not pay for PyBullet or OpenCV.
"""

from __future__ import annotations

import importlib
import sys

from services.bus.ros_graph import DistroError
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
  calibrate   build the perception appearance models from the simulator
  scenario    write a generated room as a scenario file, list or show scenarios
  bench       run many rooms against the oracle and greedy baselines (eis bench rooms)
  estop       set or release the robot's e-stop as the operator (eis estop on|off)
  access      the bus's credentials and the hub's access control (eis access secrets|config)
  msgs        write (or --check) the ament package ros/eis_msgs from services/bus/msg

'eis COMMAND --help' explains each one.
"""


def _run(module_name: str, argv: list[str]) -> int:
    module = importlib.import_module(module_name)
    try:
        return int(module.main(argv) or 0)
    except DistroError as exc:  # EIS_ROS_DISTRO names what the bus cannot speak: one line
        print(f"eis: {exc}", file=sys.stderr)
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
    """Dispatch ``eis COMMAND ...``."""
    die_with_parent()  # a child of `eis up` dies with it (a no-op otherwise)
    args = list(sys.argv[1:] if argv is None else argv)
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
    return _run(COMMANDS[command], rest)


if __name__ == "__main__":
    sys.exit(main())
