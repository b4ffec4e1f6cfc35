"""``eis hub``: the stack's Zenoh hub, a router listening on one endpoint.

Inputs: none. Outputs: none; it only routes. With ``--config`` (what ``eis up`` passes: a
router config from ``services.bus.access``) it requires a password of every session and
enforces the access control generated from the topic table, and services are its clients.
Without, it is open: services (embedded peers, no multicast) connect to it and then link to
each other directly by gossip. In compose the ``zenohd`` image plays this part, with the same
kind of config (``deploy/zenohd.json5``); on one machine ``eis up`` starts this one.
"""

from __future__ import annotations

import argparse
import logging

from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.zenoh_bus import DEFAULT_HUB, Bus, BusConfig

log = logging.getLogger("hub")


def main(argv: list[str]) -> int:
    """Run the hub until SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(prog="eis hub", description=__doc__.split("\n\n")[0])
    parser.add_argument("--listen", default=DEFAULT_HUB, help="endpoint to listen on")
    parser.add_argument("--config", default=None,
                        help="JSON5 router config (eis access config); its endpoints win")
    args = parser.parse_args(argv)
    setup_logging("hub")
    stop = stop_on_signals()
    config = BusConfig().hub(args.listen)
    where = args.listen
    if args.config:
        config = BusConfig(connect=(), mode="router", config_file=args.config)
        where = f"the endpoints of {args.config} (password required, access control on)"
    with Bus(config, "hub") as bus:
        bus.declare_alive()
        log.info("listening on %s", where)
        stop.wait()
    return 0
