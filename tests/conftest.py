"""Shared fixtures: a Zenoh hub on a free loopback port."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from services.bus.zenoh_bus import Bus, BusConfig


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def zenoh_hub() -> Iterator[str]:
    """A hub (Zenoh router) on a free loopback port; yields its endpoint string."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with Bus(BusConfig().hub(endpoint), "test-hub"):
        yield endpoint
