"""Shared fixtures: a private Zenoh hub per test, and child processes that connect to it.

- ``zenoh_hub``: starts a Zenoh router in this process on a free loopback port and yields its
  endpoint (``tcp/127.0.0.1:PORT``); closed after the test.
- ``procs``: a :class:`Procs` that starts ``python -m MODULE ARGS`` (or ``eis ARGS``, through
  ``python -m services.cli``) with ``EIS_CONNECT`` set to the hub, each process's stdout and
  stderr going to a log file (``procs.output(p)`` reads it). Processes still running at the end
  of the test are stopped (SIGTERM, then SIGKILL).

Example::

    def test_x(procs, tmp_path):
        rec = procs.module("services.recorder.node", "-o", str(tmp_path / "r.mcap"))
        ...
        rec.send_signal(signal.SIGTERM)
        assert rec.wait(10) == 0, procs.output(rec)
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from services.bus.zenoh_bus import Bus, BusConfig


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bound to port 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def zenoh_hub() -> Iterator[str]:
    """Endpoint of a Zenoh router running in this process for the duration of the test."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with Bus(BusConfig().hub(endpoint), "test-hub"):
        yield endpoint


class Procs:
    """Starts child processes connected to one hub and cleans up after them."""

    def __init__(self, endpoint: str, log_dir: Path) -> None:
        self.endpoint = endpoint
        self.log_dir = log_dir
        self._started: list[tuple[subprocess.Popen[bytes], Path]] = []

    def env(self) -> dict[str, str]:
        """The environment of a child: ours, plus EIS_CONNECT and unbuffered output."""
        return {**os.environ, "EIS_CONNECT": self.endpoint, "PYTHONUNBUFFERED": "1"}

    def module(self, module: str, *args: str) -> subprocess.Popen[bytes]:
        """Start ``python -m module args``; its output goes to a log file."""
        log_path = self.log_dir / f"{len(self._started):02d}-{module.rsplit('.', 1)[-1]}.log"
        with open(log_path, "wb") as log_file:
            proc = subprocess.Popen(
                [sys.executable, "-m", module, *args],
                stdin=subprocess.DEVNULL,
                stdout=log_file,
                stderr=subprocess.STDOUT,
                env=self.env(),
            )
        self._started.append((proc, log_path))
        return proc

    def eis(self, *args: str) -> subprocess.Popen[bytes]:
        """Start ``eis args`` (as ``python -m services.cli args``)."""
        return self.module("services.cli", *args)

    def output(self, proc: subprocess.Popen[bytes]) -> str:
        """Everything ``proc`` printed so far (stdout and stderr)."""
        for started, log_path in self._started:
            if started is proc:
                return log_path.read_text(errors="replace")
        raise KeyError("not started by this Procs")

    def stop_all(self) -> None:
        """SIGTERM every child still running, SIGKILL those that do not exit within 5 s."""
        for proc, _ in self._started:
            if proc.poll() is None:
                proc.terminate()
        for proc, _ in self._started:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def procs(zenoh_hub: str, tmp_path: Path) -> Iterator[Procs]:
    """A :class:`Procs` for the test's hub; logs under ``tmp_path/logs``."""
    log_dir = tmp_path / "logs"
    log_dir.mkdir()
    started = Procs(zenoh_hub, log_dir)
    try:
        yield started
    finally:
        started.stop_all()
