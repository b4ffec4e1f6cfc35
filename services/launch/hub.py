"""``eis hub``: the stack's Zenoh hub, a router listening on one endpoint.

Inputs: none. Outputs: none; it only routes. Services (embedded peers, no multicast) connect
to it and then link to each other directly by gossip. In compose the ``zenohd`` image plays
this part; on one machine ``eis up`` starts this one.
"""

from __future__ import annotations

import argparse
import logging

from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.zenoh_bus import DEFAULT_HUB, Bus, BusConfig

log = logging.getLogger("hub")


def main(argv: list[str]) -> int:
    """Run the hub until SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(prog="eis hub", description=__doc__)
    parser.add_argument("--listen", default=DEFAULT_HUB, help="endpoint to listen on")
    args = parser.parse_args(argv)
    setup_logging("hub")
    stop = stop_on_signals()
    with Bus(BusConfig().hub(args.listen), "hub") as bus:
        bus.declare_alive()
        log.info("listening on %s", args.listen)
        stop.wait()
    return 0
