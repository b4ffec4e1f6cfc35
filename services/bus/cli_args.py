"""Command-line flags every service shares: where the bus is, and the domain id."""

from __future__ import annotations

import argparse

from services.bus.zenoh_bus import BusConfig


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--connect`` and ``--domain-id`` (defaults from EIS_CONNECT / ROS_DOMAIN_ID)."""
    parser.add_argument(
        "--connect",
        default=None,
        help="Zenoh endpoint(s) to connect to, comma-separated (default: $EIS_CONNECT or "
        "tcp/127.0.0.1:7447); $ZENOH_CONFIG names a JSON5 config file that overrides all",
    )
    parser.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default 0)")


def bus_config(args: argparse.Namespace) -> BusConfig:
    """The bus config the parsed flags ask for."""
    return BusConfig.from_env(connect=args.connect, domain_id=args.domain_id)
