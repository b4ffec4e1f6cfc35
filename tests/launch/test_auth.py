"""Authentication and access control on a hub run with the generated config (the one `eis up`
writes): a session without (or with wrong) credentials cannot connect, and a peer without
credentials reaches nobody; another service's identity cannot command the robot (robot_io's
subscriber never sees the message), nor set the e-stop, nor pretend a node is alive; only
the operator's `eis estop` reaches robot_io; the credential files are private; and
(slow) the whole paper_fig10 mission runs under it and ends with a summary."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from services.bus import access, codec, schema
from services.bus.zenoh_bus import Bus, BusConfig, Inbox
from services.launch.credentials import Credentials, generate
from tests.conftest import free_tcp_port

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class SecureHub:
    endpoint: str
    creds: Credentials

    def config(self, identity: str, password_file: Path | None = None) -> BusConfig:
        """A client config of ``identity`` (its own password unless told otherwise)."""
        return BusConfig(connect=(self.endpoint,), mode="client", user=identity,
                         password_file=str(password_file or self.creds.password_file(identity)),
                         connect_timeout_ms=0)


@pytest.fixture
def secure_hub(tmp_path: Path) -> Iterator[SecureHub]:
    """A hub in this process with fresh credentials and the schema's access control."""
    creds = generate(tmp_path / "access")
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub_config = tmp_path / "access" / "hub.json5"
    hub_config.write_text(access.to_json5(
        access.router_config([endpoint], str(creds.dictionary_file))))
    (tmp_path / "access" / "endpoint").write_text(endpoint)
    with Bus(BusConfig(connect=(), mode="router", config_file=str(hub_config)), "hub"):
        yield SecureHub(endpoint, creds)


def _command(command_id: int) -> object:
    return codec.make(schema.ROBOT_COMMAND.type, command_id=command_id, action="move",
                      path_x_m=[1.0], path_y_m=[1.0])


def _received(inbox: Inbox, wait_s: float = 1.0) -> list:
    time.sleep(wait_s)
    return inbox.drain()


def test_no_credentials_no_connection(secure_hub: SecureHub, tmp_path: Path) -> None:
    with pytest.raises(Exception, match="Unable to connect"):
        Bus(BusConfig(connect=(secure_hub.endpoint,), mode="client", connect_timeout_ms=0),
            "anonymous")
    wrong = tmp_path / "wrong.password"
    wrong.write_text("not-the-password")
    with pytest.raises(Exception, match="Unable to connect"):
        Bus(secure_hub.config("planner", wrong), "impostor")
    # a peer without credentials opens its session but links to nobody: robot_io hears nothing
    with Bus(secure_hub.config("robot_io"), "robot_io") as robot:
        inbox = Inbox(robot, (schema.ROBOT_COMMAND,))
        with Bus(BusConfig(connect=(secure_hub.endpoint,)), "stray-peer") as peer:
            time.sleep(0.5)
            peer.publish(schema.ROBOT_COMMAND, _command(7))
            assert _received(inbox) == []


def test_only_the_planner_commands_the_robot(secure_hub: SecureHub) -> None:
    with Bus(secure_hub.config("robot_io"), "robot_io") as robot:
        inbox = Inbox(robot, (schema.ROBOT_COMMAND,))
        others = [i for i in schema.IDENTITIES if i != "planner"]
        for number, identity in enumerate(others, start=100):
            with Bus(secure_hub.config(identity), identity) as bus:
                publisher = bus.publisher(schema.ROBOT_COMMAND)
                time.sleep(0.3)
                assert not publisher.matched(), identity  # the hub does not even say who listens
                publisher.publish(_command(number))
                time.sleep(0.2)
        with Bus(secure_hub.config("planner"), "planner") as planner:
            publisher = planner.publisher(schema.ROBOT_COMMAND)
            deadline = time.monotonic() + 5
            while not publisher.matched() and time.monotonic() < deadline:
                time.sleep(0.05)
            publisher.publish(_command(1))
            got = _received(inbox)
    assert [r.msg.command_id for r in got] == [1]  # the planner's alone


def test_nobody_else_sets_the_estop_or_reads_commands(secure_hub: SecureHub) -> None:
    with (Bus(secure_hub.config("robot_io"), "robot_io") as robot,
          Bus(secure_hub.config("mapper"), "mapper") as mapper,
          Bus(secure_hub.config("planner"), "planner") as planner):
        estops = Inbox(robot, (schema.ESTOP,))
        snooped = Inbox(mapper, (schema.ROBOT_COMMAND,))  # the hub refuses the subscription
        commands = Inbox(robot, (schema.ROBOT_COMMAND,))
        time.sleep(0.5)
        planner.publish(schema.ESTOP, codec.make(schema.ESTOP.type, data=False))
        planner.publish(schema.ROBOT_COMMAND, _command(2))
        assert [r.msg.command_id for r in _received(commands)] == [2]
        assert estops.drain() == [] and snooped.drain() == []


def test_no_identity_pretends_another_is_alive(secure_hub: SecureHub) -> None:
    with (Bus(secure_hub.config("mapper"), "mapper") as mapper,
          Bus(secure_hub.config("planner"), "planner") as planner):
        mapper.declare_alive()  # its own token: allowed
        fake = mapper.session.liveliness().declare_token("eis/@alive/0/robot_io")
        time.sleep(0.5)
        alive = planner.alive_nodes()
        fake.undeclare()
    assert "mapper" in alive and "robot_io" not in alive


def _estop(
    hub: SecureHub, state: str, env: dict[str, str], *args: str
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "services.cli", "estop", state, "--timeout-s", "5", *args],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
        env={**os.environ, "EIS_CONNECT": hub.endpoint, **env},
    )


def test_eis_estop_is_the_operators(secure_hub: SecureHub) -> None:
    with Bus(secure_hub.config("robot_io"), "robot_io") as robot:
        estops = Inbox(robot, (schema.ESTOP,))
        robot.declare_alive()
        out = _estop(secure_hub, "on", {}, "--auth", str(secure_hub.creds.directory))
        assert out.returncode == 0, out.stderr
        assert "e-stop engaged" in out.stdout
        assert [r.msg.data for r in _received(estops, 0.5)] == [True]
        # the planner's credentials cannot release it: refused, and nothing arrives
        out = _estop(secure_hub, "off", secure_hub.creds.env("planner"))
        assert out.returncode == 1 and out.stderr.count("\n") == 1, out.stderr
        assert _received(estops, 0.5) == []
        out = _estop(secure_hub, "off", secure_hub.creds.env(schema.OPERATOR))
        assert out.returncode == 0, out.stderr
        assert [r.msg.data for r in _received(estops, 0.5)] == [False]


def test_credential_files_are_private(tmp_path: Path) -> None:
    creds = generate(tmp_path / "c")
    assert stat.S_IMODE(creds.directory.stat().st_mode) == 0o700
    files = [creds.dictionary_file, *(creds.password_file(i) for i in schema.IDENTITIES)]
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in files)
    lines = creds.dictionary_file.read_text().splitlines()
    assert [ln.split(":")[0] for ln in lines] == list(schema.IDENTITIES)
    passwords = [creds.password_file(i).read_text().strip() for i in schema.IDENTITIES]
    assert len(set(passwords)) == len(passwords) and all(len(p) >= 32 for p in passwords)
    assert generate(tmp_path / "d").password_file("planner").read_text() != (
        creds.password_file("planner").read_text())  # per run
    creds.remove_secrets()
    assert not any(f.exists() for f in files)


@pytest.mark.slow
def test_the_mission_runs_under_access_control(tmp_path: Path) -> None:
    out_dir = tmp_path / "run"
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "up", "--scenario", "paper_fig10", "--port", "0",
         "--quiet", "--out", str(out_dir)],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "mission done:" in out.stdout
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["verified"], summary["stop_reason"]
    hub_config = json.loads((out_dir / "access" / "hub.json5").read_text().split("\n", 1)[1])
    assert hub_config["access_control"]["default_permission"] == "deny"
    assert not list((out_dir / "access").glob("*.password"))  # deleted at the end
    assert not (out_dir / "access" / "credentials.txt").exists()
    print(f"mission with authentication: {time.monotonic() - t0:.1f} s wall")


def test_the_recorder_loses_nothing_under_access_control(secure_hub: SecureHub,
                                                         tmp_path: Path) -> None:
    """The recorder test's load (100 Hz scans + 10 Hz 640x480 images, ten times the
    mission's LRF rate) through the authenticated hub: every message recorded, in order."""
    from tests.bus.test_recorder import check_against_generator

    def env(identity: str) -> dict[str, str]:
        return {**os.environ, "EIS_CONNECT": secure_hub.endpoint, "PYTHONUNBUFFERED": "1",
                "EIS_ZENOH_USER": identity,
                "EIS_ZENOH_PASSWORD_FILE": str(secure_hub.creds.password_file(identity))}

    path, duration_s = tmp_path / "rec.mcap", 3.0
    rec = subprocess.Popen([sys.executable, "-m", "services.recorder.node", "-o", str(path)],
                           env=env("recorder"), stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT)
    try:
        gen = subprocess.run([sys.executable, "-m", "services.recorder.loadgen",
                              "--duration-s", str(duration_s)], env=env("robot_io"),
                             capture_output=True, text=True, timeout=120)
        assert gen.returncode == 0, gen.stdout + gen.stderr
        report = json.loads(gen.stdout.strip().splitlines()[-1])
        assert report["published"] == {"/scan": 300, "/camera/image_raw": 30}
    finally:
        rec.terminate()
        out = rec.communicate(timeout=30)[0].decode()
    assert rec.returncode == 0, out
    assert "recorded 330 messages" in out, out
    check_against_generator(path, report)
