"""``eis estop on|off``: set or release the robot's e-stop, as the operator.

``/robot/estop`` (std_msgs/Bool) is the operator's topic: the hub's access control lets only
the ``operator`` identity publish it, so releasing an e-stop takes the operator's credentials.
``--auth DIR`` names a credentials directory (``eis up`` prints its run's, ``OUT/access``;
compose's is ``deploy/secrets``): the password is ``DIR/operator.password`` and the hub's
endpoint ``DIR/endpoint`` unless ``--connect`` says otherwise. Without ``--auth`` the session
takes ``EIS_ZENOH_USER`` / ``EIS_ZENOH_PASSWORD_FILE`` / ``EIS_CONNECT`` like any service.

It waits until robot_io is alive and the message has a subscriber, sends it once (reliable),
and exits 0; 1 if robot_io was not seen within ``--timeout-s``, 2 for bad flags.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from pathlib import Path

from services.bus import codec, schema
from services.bus.lifecycle import setup_logging
from services.bus.zenoh_bus import Bus, BusConfig
from services.launch.credentials import Credentials

log = logging.getLogger("estop")

ENDPOINT_FILE = "endpoint"
DELIVERY_S = 0.3  # what a reliable put on loopback needs to leave before the session closes


def send_estop(bus: Bus, engaged: bool, timeout_s: float) -> bool:
    """Publish the e-stop once robot_io is alive and it has a subscriber; False if not seen."""
    if bus.wait_for_nodes(["robot_io"], timeout_s):
        return False
    publisher = bus.publisher(schema.ESTOP)
    deadline = time.monotonic() + timeout_s
    while not publisher.matched():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    publisher.publish(codec.make(schema.ESTOP.type, data=engaged), time.time_ns())
    return True


def operator_config(auth: Path | None, connect: str | None) -> BusConfig:
    """The operator's bus config from ``--auth`` / ``--connect`` (else from the environment)."""
    if auth is None:
        return BusConfig.from_env(connect=connect)
    creds = Credentials(auth)
    endpoint_file = auth / ENDPOINT_FILE
    if connect is None and endpoint_file.is_file():
        connect = endpoint_file.read_text().strip()
    base = BusConfig.from_env(connect=connect)
    return BusConfig(connect=base.connect, mode="client", domain_id=base.domain_id,
                     user=schema.OPERATOR, password_file=str(creds.password_file(schema.OPERATOR)))


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, not {text}")
    return value


def main(argv: list[str]) -> int:
    """Entry point of ``eis estop``."""
    p = argparse.ArgumentParser(prog="eis estop", description=__doc__.split("\n\n")[0])
    p.add_argument("state", choices=("on", "off"), help="on: halt and latch; off: release")
    p.add_argument("--auth", type=Path, default=None, help="credentials directory")
    p.add_argument("--connect", default=None, help="the hub's endpoint")
    p.add_argument("--timeout-s", type=_positive, default=10.0, help="wait for robot_io")
    args = p.parse_args(argv)
    setup_logging("estop")
    engaged = args.state == "on"
    try:
        with Bus(operator_config(args.auth, args.connect), schema.OPERATOR) as bus:
            sent = send_estop(bus, engaged, args.timeout_s)
            if sent:
                time.sleep(DELIVERY_S)
    except Exception as exc:  # no hub, refused credentials, unreadable password file
        print(f"eis estop: cannot open the bus as {schema.OPERATOR}: {exc}", file=sys.stderr)
        return 1
    if not sent:
        print(f"eis estop: no robot_io to take /robot/estop within {args.timeout_s:g} s "
              f"(not running, or these are not the operator's credentials)", file=sys.stderr)
        return 1
    print(f"e-stop {'engaged' if engaged else 'released'}")
    return 0
