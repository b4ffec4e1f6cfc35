"""Child processes of the launcher: start, stream prefixed logs, keep a tail, stop cleanly.

Each service runs as ``python -m services.cli ...`` in its own process group, so a stop
reaches it (and anything it started) even if the launcher is interrupted.
"""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TextIO

TAIL_LINES = 20


class ServiceProcess:
    """One child process with its log streamed line by line under a ``[name]`` prefix."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        *,
        env: dict[str, str] | None = None,
        out: TextIO | None = None,
        on_line: Callable[[str, str], None] | None = None,
    ) -> None:
        self.name = name
        self.argv = [sys.executable, "-m", "services.cli", *argv]
        self.tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
        self._out = out if out is not None else sys.stdout
        self._on_line = on_line
        self._lock = threading.Lock()
        self.proc = subprocess.Popen(
            self.argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self._reader = threading.Thread(target=self._pump, name=f"log-{name}", daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            with self._lock:
                print(f"[{self.name}] {line}", file=self._out, flush=True)
            if self._on_line is not None:
                self._on_line(self.name, line)

    @property
    def returncode(self) -> int | None:
        """None while running."""
        return self.proc.poll()

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, then SIGKILL after ``timeout_s``; returns the exit code."""
        if self.proc.poll() is None:
            self._signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self._signal(signal.SIGKILL)
                self.proc.wait()
        self._reader.join(timeout=1.0)
        return self.proc.returncode

    def _signal(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass


def first_dead(processes: Sequence[ServiceProcess]) -> ServiceProcess | None:
    """The first process that has exited, if any."""
    for proc in processes:
        if proc.returncode is not None:
            return proc
    return None


def stop_all(processes: Sequence[ServiceProcess], timeout_s: float = 5.0) -> dict[str, int]:
    """Stop every process, last started first; returns their exit codes."""
    codes: dict[str, int] = {}
    for proc in reversed(processes):
        codes[proc.name] = proc.stop(timeout_s)
    return codes


def wait_until(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.05) -> bool:
    """Poll ``predicate`` until true or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return predicate()
