"""Fixtures of the bus tests: ``acl_hub``, a hub run with the generated access control."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from services.bus import access
from services.bus.zenoh_bus import Bus, BusConfig
from services.launch.credentials import Credentials, generate
from tests.conftest import free_tcp_port


@pytest.fixture
def acl_hub(tmp_path: Path) -> Iterator[tuple[str, Credentials]]:
    """(endpoint, credentials) of a hub in this process with fresh credentials and the
    schema's access control, as `eis up` runs it."""
    creds = generate(tmp_path / "access")
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    config = tmp_path / "hub.json5"
    config.write_text(access.to_json5(access.router_config([endpoint],
                                                           str(creds.dictionary_file))))
    with Bus(BusConfig(connect=(), mode="router", config_file=str(config)), "hub"):
        yield endpoint, creds


def client_of(hub: tuple[str, Credentials], identity: str) -> BusConfig:
    """The bus config of ``identity``, a client of ``hub`` with its own password."""
    endpoint, creds = hub
    return BusConfig(connect=(endpoint,), mode="client", user=identity,
                     password_file=str(creds.password_file(identity)), connect_timeout_ms=0)
