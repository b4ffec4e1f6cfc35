"""The fork server of ``eis up`` (``services.launch.zygote``): a forked service behaves as a
fresh ``python -m services.cli ...`` would: its own process group and command line, the
environment it was given, its output on its own pipe, its exit code (or signal)."""

from __future__ import annotations

import multiprocessing.forkserver
import os
from pathlib import Path

import pytest

from services.cli import MODULES_REPORT_ENV
from services.launch import zygote as zygote_module
from services.launch.processes import ServiceProcess, wait_until
from services.launch.up import port_open
from services.launch.zygote import Zygote, preload_modules
from tests.conftest import free_tcp_port


@pytest.fixture(scope="module")
def zygote() -> Zygote:
    z = Zygote(["services.launch.zygote_warm"])
    yield z
    z.close()


def test_a_fork_reports_its_output_and_exit_code(zygote: Zygote) -> None:
    lines: list[str] = []
    proc = ServiceProcess("x", ["service"], out=open(os.devnull, "w"),  # noqa: SIM115
                          on_line=lambda _, line: lines.append(line), zygote=zygote)
    assert proc.stop(timeout_s=30) == 2
    assert any("name one of" in line for line in lines), lines


def test_a_fork_has_its_group_command_line_and_environment(zygote: Zygote, tmp_path: Path
                                                           ) -> None:
    port = free_tcp_port()
    env = {**os.environ, MODULES_REPORT_ENV: str(tmp_path)}  # the launcher's own has none
    assert MODULES_REPORT_ENV not in os.environ
    proc = ServiceProcess("hub", ["hub", "--listen", f"tcp/127.0.0.1:{port}"],
                          env=env, out=open(os.devnull, "w"), zygote=zygote)  # noqa: SIM115
    try:
        pid = proc.proc.pid
        assert wait_until(lambda: b"services.cli hub --listen" in
                          Path(f"/proc/{pid}/cmdline").read_bytes(), 20), \
            Path(f"/proc/{pid}/cmdline").read_bytes()[:200]
        assert os.getpgid(pid) == pid  # its own group: the launcher's stop reaches all of it
        assert wait_until(lambda: port_open(port), 30), list(proc.tail)  # up and serving
        assert proc.returncode is None
    finally:
        code = proc.stop(timeout_s=30)
    assert code == 0, list(proc.tail)  # its own SIGTERM handler ended it
    (report,) = tmp_path.glob(f"hub.{pid}.modules")  # written at exit: it had that variable
    assert "zenoh" in report.read_text().split()


def test_the_simulator_is_preloaded_only_for_its_backend() -> None:
    assert "services.launch.zygote_sim" in preload_modules("pybullet")
    ros2 = preload_modules("ros2")
    assert not any("sim" in m.split(".")[-1] or "pybullet" in m for m in ros2), ros2


def test_closing_the_server_ends_it_and_the_next_fork_gets_a_new_one(zygote: Zygote) -> None:
    server = multiprocessing.forkserver._forkserver
    first = ServiceProcess("x", ["service"], out=open(os.devnull, "w"),  # noqa: SIM115
                           zygote=zygote)
    assert first.stop(timeout_s=30) == 2
    pid = server._forkserver_pid
    zygote.close()  # killed, then reaped by us: no process, no zombie
    assert server._forkserver_pid is None and not Path(f"/proc/{pid}").exists()
    again = ServiceProcess("x", ["service"], out=open(os.devnull, "w"),  # noqa: SIM115
                           zygote=zygote)
    assert again.stop(timeout_s=30) == 2
    assert server._forkserver_pid not in (None, pid)


@pytest.mark.parametrize(("argv", "preload"), [
    ([], preload_modules("pybullet")),
    (["--loss", "hard", "--backend", "ros2"], preload_modules("ros2")),
    (["--backend=ros2", "--mission", "m.toml"], preload_modules("ros2")),
    (["--no-fork"], None),
    (["--help"], None),
    (["--backend", "gazebo"], None),  # eis up's own parser rejects it
])
def test_eis_up_starts_its_fork_server_before_its_imports(monkeypatch: pytest.MonkeyPatch,
                                                          argv: list[str], preload) -> None:
    """``start_early`` reads only the flags that decide the server's preload, as eis up does."""
    started: list[list[str]] = []
    monkeypatch.setattr(zygote_module.Zygote, "__init__",
                        lambda self, modules: started.append(list(modules)))
    zygote_module.start_early(argv)
    assert started == ([] if preload is None else [preload])
