"""Child processes of the launcher: start, stream prefixed logs, keep a tail, stop cleanly.

Each service runs as ``python -m services.cli ...`` (or as a fork of the launcher's fork
server that behaves as one, ``services.launch.zygote``) in its own process group, so a stop
reaches it (and anything it started) even if the launcher is interrupted. Children die with
the launcher, kill -9 included, twice over:

- each child asks the kernel for SIGTERM when its parent dies (Linux ``PR_SET_PDEATHSIG``,
  set by ``services.cli`` at start from ``EIS_PARENT_PID``: after exec, so not in a
  ``preexec_fn``, which is unsafe in a process with threads); the parent is the *thread*
  that started the child, so start children from the main thread (a fork's parent is the
  fork server, which exits when the launcher does);
- a :class:`Reaper` (``python -m services.launch.processes``, its own session) holds a pipe
  from the launcher; when the pipe closes without a goodbye it SIGTERMs every process group
  it was told of, and SIGKILLs those still there after ``REAPER_GRACE_S``.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from services.launch.zygote import ForkedProcess, Zygote

TAIL_LINES = 20
PARENT_ENV = "EIS_PARENT_PID"
PR_SET_PDEATHSIG = 1
REAPER_GRACE_S = 5.0
_OUTPUT_LOCK = threading.Lock()  # one line at a time from every child's log pump


def die_with_parent() -> None:
    """In a child of the launcher (``EIS_PARENT_PID`` set): get SIGTERM when it dies.

    Exits at once if the launcher is already gone. The variable is removed so that the
    child's own children do not apply it to the wrong parent. No-op off Linux.
    """
    expected = os.environ.pop(PARENT_ENV, "")
    if not expected or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        return  # nothing more to do: the reaper still stops us
    if os.getppid() != int(expected):
        os._exit(1)  # the launcher died before prctl took effect


class Reaper:
    """The launcher's side of the reaper process (see the module docstring)."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "services.launch.processes"],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
            start_new_session=True,
        )

    def _say(self, line: str) -> None:
        with contextlib.suppress(BrokenPipeError, ValueError, OSError):
            assert self.proc.stdin is not None
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()

    def watch(self, pgid: int) -> None:
        """Kill process group ``pgid`` if the launcher dies."""
        self._say(f"+{pgid}")

    def forget(self, pgid: int) -> None:
        """``pgid`` was stopped cleanly."""
        self._say(f"-{pgid}")

    def close(self) -> None:
        """The launcher ends normally: the reaper exits without killing anything."""
        self._say("done")
        with contextlib.suppress(OSError, ValueError):
            assert self.proc.stdin is not None
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def reaper_main(lines: Iterable[str], grace_s: float = REAPER_GRACE_S) -> int:
    """The reaper process: follow ``lines`` until "done", or kill what is left at EOF."""
    groups: set[int] = set()
    for line in lines:
        line = line.strip()
        if line == "done":
            return 0
        if line[:1] in "+-" and line[1:].isdigit():
            (groups.add if line[0] == "+" else groups.discard)(int(line[1:]))
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pgid in list(groups):
            try:
                os.killpg(pgid, sig)
            except ProcessLookupError:
                groups.discard(pgid)
            except PermissionError:
                groups.discard(pgid)  # recycled by someone else's group: not ours
        deadline = time.monotonic() + grace_s
        while groups and time.monotonic() < deadline:
            time.sleep(0.1)
            groups = {g for g in groups if _group_exists(g)}
        if not groups:
            break
    return 0


def _group_exists(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


class ServiceProcess:
    """One child process with its log streamed line by line under a ``[name]`` prefix: a
    fresh ``python -m services.cli ARGV``, or with ``zygote`` a fork of that fork server
    (``services.launch.zygote``), which behaves the same and starts without importing."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        *,
        env: dict[str, str] | None = None,
        out: TextIO | None = None,
        on_line: Callable[[str, str], None] | None = None,
        reaper: Reaper | None = None,
        zygote: Zygote | None = None,
    ) -> None:
        self.name = name
        self.argv = [sys.executable, "-m", "services.cli", *argv]
        self.tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
        self._out = out if out is not None else sys.stdout
        self._on_line = on_line
        self._reaper = reaper
        self._terminated = False
        child_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.proc: subprocess.Popen[str] | ForkedProcess
        if zygote is not None:
            self.proc = zygote.start(list(argv), child_env, name)
        else:
            self.proc = subprocess.Popen(
                self.argv,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env={**child_env, PARENT_ENV: str(os.getpid())},
                text=True,
                bufsize=1,
                start_new_session=True,
            )
        if reaper is not None:
            reaper.watch(self.proc.pid)  # a new session: its process group id is its pid
        self._reader = threading.Thread(target=self._pump, name=f"log-{name}", daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            with _OUTPUT_LOCK:  # children stop together: their last lines must not mix
                print(f"[{self.name}] {line}", file=self._out, flush=True)
            if self._on_line is not None:
                self._on_line(self.name, line)

    @property
    def returncode(self) -> int | None:
        """None while running."""
        return self.proc.poll()

    def terminate(self) -> None:
        """Send SIGTERM (once) without waiting: :meth:`stop` then waits."""
        if self.proc.poll() is None and not self._terminated:
            self._terminated = True
            self._signal(signal.SIGTERM)

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM (unless :meth:`terminate` sent it), then SIGKILL after ``timeout_s``;
        returns the exit code."""
        if self.proc.poll() is None:
            self.terminate()
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self._signal(signal.SIGKILL)
                self.proc.wait()
        if self._reaper is not None:
            self._reaper.forget(self.proc.pid)
            self._reaper = None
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


def stop_all(processes: Sequence[ServiceProcess], timeout_s: float = 5.0,
             last: Sequence[str] = ()) -> dict[str, int]:
    """Stop every process; returns their exit codes. Those not named in ``last`` are
    stopped together (SIGTERM to each, then waited for, each within ``timeout_s``), so the
    stop takes as long as the slowest of them, not their sum; then those named in ``last``,
    one after the other in that order."""
    early = [p for p in processes if p.name not in last]
    for proc in early:
        proc.terminate()
    codes = {proc.name: proc.stop(timeout_s) for proc in early}
    for name in last:
        for proc in processes:
            if proc.name == name:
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


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the launcher's to handle
    sys.exit(reaper_main(sys.stdin))
