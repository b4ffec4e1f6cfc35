"""A fork server for ``eis up``: the services' imports paid once, each service a fork of it.

Every service process of a local stack imports NumPy, SciPy, OpenCV, Zenoh, pydantic and the
message type store before it does anything: about a CPU second each, five times over on two
cores, which is most of ``eis up``'s start-up (and of each restart of a crashed service). A
:class:`Zygote` is :mod:`multiprocessing`'s fork server (a clean process that has only imported
modules: no thread, no Zenoh session) preloaded with the services' node modules
(:func:`preload_modules`); :meth:`Zygote.start` forks it into one service: its own session
(process group), its stdout and stderr on a pipe to the launcher, the environment it was given,
``ps`` showing the command line it would have had as a fresh ``python -m services.cli ...``
(``setproctitle``), then ``services.cli.main(argv)``. What that child then does is exactly what
the fresh interpreter would do: the modules it finds loaded are the ones it would import, and
nothing in them reads the environment at import.

The simulator (``sim``, PyBullet) is preloaded only for the PyBullet backend: with a real
robot no process of the stack loads it (``tests/robot_io/test_ros2_mission.py``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import multiprocessing
import multiprocessing.connection
import multiprocessing.forkserver
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence

import setproctitle

#: the services' node modules and the libraries they load lazily once running
SERVICE_PRELOAD = (
    "services.launch.zygote_warm",
    "services.recorder.node",
    "services.mapper.node",
    "services.perception.node",
    "services.planner.node",
    "services.robot_io.node",
)
#: added for the PyBullet backend (robot_io imports them when it builds the backend)
SIM_PRELOAD = ("services.launch.zygote_sim",)


#: robot_io's backends, the default first (``eis up --backend``)
BACKENDS = ("pybullet", "ros2")


def preload_modules(backend: str) -> list[str]:
    """What the fork server imports before it forks a service, for robot_io's ``backend``."""
    return [*SERVICE_PRELOAD, *(SIM_PRELOAD if backend == "pybullet" else ())]


def start_early(up_argv: Sequence[str]) -> None:
    """Start ``eis up``'s fork server now, before the launcher imports its own modules: the
    server's imports (most of the stack's start-up) then overlap the launcher's and the
    hub's instead of following them. ``up_argv`` is read only for ``--no-fork`` and
    ``--backend`` (nothing for ``--help``); ``eis up`` parses it again, and its
    :class:`Zygote` finds this server running (``ensure_running``)."""
    if any(a in ("-h", "--help") for a in up_argv):
        return
    early = argparse.ArgumentParser(add_help=False)
    early.add_argument("--no-fork", action="store_true")
    early.add_argument("--backend", choices=BACKENDS, default=BACKENDS[0])
    try:
        known, _ = early.parse_known_args(list(up_argv))
    except SystemExit:  # a bad value: eis up's own parser says so
        return
    if not known.no_fork:
        Zygote(preload_modules(known.backend))


class Zygote:
    """The launcher's side of the fork server (see the module docstring).

    One server per launcher process (multiprocessing keeps it in a module global), until
    :meth:`close`. It also exits when the launcher does (it reads a pipe from it), and each
    child gets SIGTERM when the server goes (``die_with_parent``).
    """

    def __init__(self, preload: Sequence[str]) -> None:
        self._ctx = multiprocessing.get_context("forkserver")
        self._ctx.set_forkserver_preload(list(preload))
        multiprocessing.forkserver.ensure_running()  # imports start now, while the hub does

    def start(self, argv: Sequence[str], env: dict[str, str], name: str) -> ForkedProcess:
        """Fork one ``eis`` process (``argv`` as after ``python -m services.cli``)."""
        read_fd, write_fd = os.pipe()
        out = multiprocessing.connection.Connection(write_fd, readable=False)
        try:
            proc = self._ctx.Process(target=_child_main, args=(list(argv), dict(env), out),
                                     name=name, daemon=True)
            proc.start()
        except BaseException:
            os.close(read_fd)
            raise
        finally:
            out.close()  # the child has its copy
        stdout = io.TextIOWrapper(io.FileIO(read_fd, "r"), encoding="utf-8", errors="replace",
                                  line_buffering=True)
        return ForkedProcess(proc, stdout)

    def close(self) -> None:
        """Stop the server and wait for it (its children must have been stopped): its CPU
        time, and that of the services it reaped, then counts as the launcher's children's.

        The server is killed rather than asked to exit: it holds nothing to save, and its
        normal exit tears down every module it preloaded (NumPy, SciPy, OpenCV, PyBullet),
        0.2-0.25 s of the launcher's shutdown (measured) for nothing."""
        server = multiprocessing.forkserver._forkserver
        pid = getattr(server, "_forkserver_pid", None)
        if pid is not None:  # our unreaped child: the pid cannot have been reused
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        stop = getattr(server, "_stop", None)
        if stop is not None:  # CPython's own (3.8+); without it the server exits with us
            stop()


class ForkedProcess:
    """The part of :class:`subprocess.Popen` that ``ServiceProcess`` uses, for a fork."""

    def __init__(self, proc: multiprocessing.process.BaseProcess, stdout: io.TextIOWrapper
                 ) -> None:
        self._proc = proc
        self.pid: int = int(proc.pid or 0)
        self.stdout = stdout

    def poll(self) -> int | None:
        """The exit code (negative: killed by that signal), None while it runs."""
        return self._proc.exitcode

    @property
    def returncode(self) -> int | None:
        return self.poll()

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the exit; ``subprocess.TimeoutExpired`` after ``timeout`` seconds."""
        self._proc.join(timeout)
        code = self._proc.exitcode
        if code is None:
            raise subprocess.TimeoutExpired(self._proc.name, timeout or 0.0)
        return code


def _child_main(argv: list[str], env: dict[str, str],
                out: multiprocessing.connection.Connection) -> None:
    """In the fork: become what ``python -m services.cli ARGV`` would be, then run it."""
    os.setsid()  # its own process group, as start_new_session gives a fresh process
    fd = out.fileno()
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    out.close()
    with contextlib.suppress(OSError):
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, ValueError):
            stream.reconfigure(line_buffering=True)  # as PYTHONUNBUFFERED has it
    # before the environment changes: setproctitle finds argv's memory through environ's
    setproctitle.setproctitle(" ".join([sys.executable, "-m", "services.cli", *argv]))
    os.environ.clear()
    os.environ.update(env)
    from services.launch.processes import PARENT_ENV

    os.environ[PARENT_ENV] = str(os.getppid())  # the fork server: die with it
    from services import cli

    sys.argv = [str(cli.__file__), *argv]
    code = cli.main(argv)
    # as the interpreter's own exit would: wait for non-daemon threads, then the atexit
    # handlers (multiprocessing's exit would skip them) and the flushes of exit_now
    main_thread = threading.main_thread()
    for thread in threading.enumerate():
        if thread is not main_thread and not thread.daemon:
            thread.join()
    cli.exit_now(code)
