"""``eis hub``: a router that routes messages, started without the codec stack."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from services.bus import codec, schema
from services.bus.zenoh_bus import Bus, BusConfig, Inbox
from services.cli import MODULES_REPORT_ENV
from services.launch.processes import wait_until
from services.launch.up import port_open
from tests.conftest import free_tcp_port


def test_the_hub_routes_without_loading_numpy_or_rosbags(tmp_path: Path) -> None:
    """Two sessions exchange a message through a fresh ``eis hub``; the hub process never
    imported NumPy, rosbags or the codec (it only routes: they were 0.25 s of its 0.4 s of
    CPU at start-up, while the fork server's preload needs the cores)."""
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = {**os.environ, MODULES_REPORT_ENV: str(tmp_path)}
    hub = subprocess.Popen([sys.executable, "-m", "services.cli", "hub", "--listen", endpoint],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait_until(lambda: port_open(port), 20)
        config = BusConfig(connect=(endpoint,))
        with Bus(config, "listener") as rx, Bus(config, "talker") as tx:
            inbox = Inbox(rx, (schema.ESTOP,))
            publisher = tx.publisher(schema.ESTOP)
            received = None
            deadline = time.monotonic() + 10.0
            while received is None and time.monotonic() < deadline:
                publisher.publish(codec.make(schema.ESTOP.type, data=True))
                received = inbox.get(timeout_s=0.2)
            assert received is not None and received.msg.data is True
    finally:
        hub.send_signal(signal.SIGTERM)
        assert hub.wait(20) == 0
    (report,) = tmp_path.glob("hub.*.modules")
    loaded = set(report.read_text().split())
    assert "zenoh" in loaded
    assert not loaded & {"numpy", "rosbags", "services.bus.codec"}
