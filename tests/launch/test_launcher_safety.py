"""`eis up` as a safe launcher: nonsensical values are refused with one line (exit 2); its
children die with it, kill -9 included; and when a service dies mid-mission it e-stops the
robot (as the operator) before it stops anything."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.bench.run import service_pid
from services.bus import codec, schema
from services.bus.mcap_io import read_recording
from services.launch.processes import reaper_main
from services.launch.up import parse_args

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv", [
    ["--t-limit", "-5"], ["--t-limit", "0"], ["--t-limit", "nan"], ["--timeout-s", "0"],
    ["--timeout-s", "-1"], ["--port", "-1"], ["--port", "65536"], ["--seed", "-3"],
    ["--lrf-hz", "0"], ["--camera-walking-hz", "-1"], ["--t-limit", "soon"],
])
def test_nonsense_values_are_refused_in_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        parse_args(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and argv[0] in err, err


def test_sensible_values_pass() -> None:
    args = parse_args(["--t-limit", "60", "--timeout-s", "5", "--port", "0", "--seed", "0",
                       "--camera-walking-hz", "0", "--lrf-hz", "10"])
    assert (args.t_limit, args.port, args.seed, args.camera_walking_hz) == (60.0, 0, 0, 0.0)


def test_the_command_exits_2_before_starting_anything(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "up", "--t-limit", "-5", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.splitlines() == [
        "eis up: error: argument --t-limit: must be a positive number of seconds, not -5 "
        "(see eis up --help)"]
    assert not any(tmp_path.iterdir())


def _stat(pid: int) -> tuple[int, str, int] | None:
    """(ppid, state, start time) of a process, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return int(fields[1]), fields[0], int(fields[19])


def _descendants(root: int) -> dict[int, int]:
    """pid -> start time of every descendant of ``root``."""
    parents: dict[int, list[int]] = {}
    starts: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (st := _stat(int(entry.name))) is not None:
            parents.setdefault(st[0], []).append(int(entry.name))
            starts[int(entry.name)] = st[2]
    found: dict[int, int] = {}
    todo = [root]
    while todo:
        for child in parents.get(todo.pop(), []):
            found[child] = starts[child]
            todo.append(child)
    return found


def _alive(tree: dict[int, int]) -> list[int]:
    """Processes of ``tree`` still running (same start time, not a zombie)."""
    out = []
    for pid, start in tree.items():
        st = _stat(pid)
        if st is not None and st[2] == start and st[1] not in ("Z", "X"):
            out.append(pid)
    return out


def _start_up(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen[bytes], Path]:
    log = tmp_path / "up.log"
    with log.open("wb") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "services.cli", "up", "--scenario", "paper_fig10",
             "--port", "0", "--out", str(tmp_path / "run"), *extra],
            stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=ROOT,
        )
    return proc, log


def test_kill_9_of_eis_up_leaves_no_process(tmp_path: Path) -> None:
    proc, log = _start_up(tmp_path, "--quiet")
    tree: dict[int, int] = {}
    try:
        deadline = time.monotonic() + 90
        # the hub, five services and the reaper
        while len(tree) < len(schema.SERVICES) + 2 and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.5)
            tree = _descendants(proc.pid)
        assert len(tree) >= len(schema.SERVICES) + 2, tree
        time.sleep(2.0)  # the services are past their start
        tree = _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 15
        while _alive(tree) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _alive(tree)
        assert left == [], [Path(f"/proc/{p}/cmdline").read_bytes()[:120] for p in left]
    finally:
        for pid in _alive(tree):  # never leave our own processes behind, even on failure
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_the_reaper_kills_a_child_that_ignores_sigterm() -> None:
    """What is left when the launcher's pipe closes gets SIGTERM, then SIGKILL."""
    stubborn = subprocess.Popen(
        [sys.executable, "-c", "import signal, time; signal.signal(signal.SIGTERM, "
         "signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, start_new_session=True,
    )
    try:
        assert stubborn.stdout is not None and stubborn.stdout.readline() == b"ready\n"
        gone = subprocess.Popen([sys.executable, "-c", "pass"], start_new_session=True)
        gone.wait()
        t0 = time.monotonic()
        # no "done": the launcher died; the second group has exited already
        assert reaper_main(iter([f"+{stubborn.pid}\n", f"+{gone.pid}\n"]), grace_s=0.5) == 0
        assert stubborn.wait(5) == -signal.SIGKILL
        assert time.monotonic() - t0 < 3
        # a launcher that says goodbye leaves its groups alone
        assert reaper_main(iter(["+1\n", "done\n"])) == 0
    finally:
        if stubborn.poll() is None:
            stubborn.kill()
            stubborn.wait()


def test_a_service_failure_estops_the_robot_first(tmp_path: Path) -> None:
    proc, log = _start_up(tmp_path, "--max-restarts", "0")  # no restart: the mission ends
    try:
        deadline = time.monotonic() + 120
        while "[mission] robot:" not in log.read_text(errors="replace"):
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.2)
        mapper = service_pid(proc.pid, "mapper")
        assert mapper is not None
        os.kill(mapper, signal.SIGKILL)
        assert proc.wait(60) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text(errors="replace")
    assert "service 'mapper' failed (exit code -9)" in text
    robot = [ln for ln in text.splitlines() if ln.startswith("[robot_io]")]
    engaged = [i for i, ln in enumerate(robot) if "e-stop engaged" in ln]
    stopped = [i for i, ln in enumerate(robot) if "signal 15" in ln]
    assert engaged and stopped and engaged[0] < stopped[0], "\n".join(robot[-20:])
    estops = [codec.decode(r.payload, schema.ESTOP.type).data
              for r in read_recording(tmp_path / "run" / "recording.mcap")
              if r.topic.name == schema.ESTOP.name]
    assert estops == [True]  # recorded: the e-stop went over the bus, as the operator


class _Inbox:
    """Queued messages, as the launcher's Inbox hands them out."""

    def __init__(self, items: list) -> None:
        self.items = list(items)

    def get(self, timeout_s: float = 0.0):
        return self.items.pop(0) if self.items else None


def test_a_fake_summary_or_map_does_not_end_or_crash_the_mission() -> None:
    """Invalid /summary JSON and a /map whose size is not its data are ignored (logged once);
    the genuine summary that follows ends the mission."""
    import json
    import threading

    from services.bus import codec, schema
    from services.bus.zenoh_bus import Meta, Received
    from services.launch.up import _follow

    def rx(topic, msg):
        return Received(topic, msg, Meta(topic.name, topic.key_name, 0, 0))

    bad_map = codec.make(schema.MAP.type, info=codec.make("nav_msgs/msg/MapMetaData",
                                                          width=10, height=10, resolution=0.05),
                         data=[0, 0, 0])
    genuine = {"scenario": "x", "loss": "none", "stop_reason": "done", "total_time_s": 1.0,
               "verified": [], "candidates": [], "rejected": [], "steps": [], "plans": []}
    items = [rx(schema.SUMMARY, codec.make(schema.SUMMARY.type, json="{not json")),
             rx(schema.MAP, bad_map),
             rx(schema.SUMMARY, codec.make(schema.SUMMARY.type, json="{not json")),
             rx(schema.SUMMARY, codec.make(schema.SUMMARY.type, json=json.dumps(genuine)))]
    latest: dict = {}
    out = _follow([], _Inbox(items), threading.Event(), 5.0, latest)
    assert json.loads(out.json)["stop_reason"] == "done"
    assert schema.MAP.name not in latest
