"""docker-compose.yml parses, runs only real `eis` commands, and starts what `eis up` starts.

No Docker engine runs here, so the file is checked statically; the launcher and compose read
their service list from one place (services.bus.schema.SERVICES).
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from services.bus.schema import OPTIONAL_SERVICES, SERVICES, VIEWER
from services.cli import COMMANDS, SERVICE_MODULES

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def _project_services(compose: dict) -> dict[str, dict]:
    return {name: svc for name, svc in compose["services"].items() if name != "zenohd"}


def test_router_image_matches_zenoh_version(compose: dict) -> None:
    image = compose["services"]["zenohd"]["image"]
    assert image.startswith("eclipse/zenoh:")
    assert image.split(":")[1] == importlib.metadata.version("eclipse-zenoh")


def test_same_services_as_the_launcher(compose: dict) -> None:
    labels = {svc["labels"]["eis.service"] for svc in _project_services(compose).values()}
    assert labels == set(SERVICES) | set(OPTIONAL_SERVICES)
    robot = [
        s for s in _project_services(compose).values() if s["labels"]["eis.service"] == "robot_io"
    ]
    assert sorted(p for s in robot for p in s["profiles"]) == ["real", "sim"]


def test_the_viewer_is_optional_and_published_on_loopback(compose: dict) -> None:
    """`docker compose --profile view` adds the live view; its WebSocket port is the host's
    loopback only, like zenohd's."""
    viewer = _project_services(compose)[VIEWER]
    assert viewer["profiles"] == ["view"]
    assert viewer["ports"] == ["127.0.0.1:8765:8765"]
    command = viewer["command"]
    assert command[command.index("--host") + 1] == "0.0.0.0"  # inside its container
    assert command[command.index("--port") + 1] == "8765"


def test_every_container_runs_a_real_eis_command(compose: dict) -> None:
    for name, svc in _project_services(compose).items():
        command = svc["command"]
        assert command[0] == "service" and command[1] in SERVICE_MODULES, name
        assert command[command.index("--connect") + 1] == "tcp/zenohd:7447"
        assert svc["restart"] == "on-failure"
        assert any("/app/recordings" in v for v in svc["volumes"])
        # the command's flags are accepted by the real service (its --help parses them)
        argv = [
            a.replace("${EIS_SCENARIO:-paper_fig10}", "paper_fig10").replace(
                "${EIS_LOSS:-none}", "none").replace("${EIS_MISSION:-paper_fig10}", "paper_fig10")
            for a in command
        ]
        out = subprocess.run(
            [sys.executable, "-m", "services.cli", *argv[:2], "--help"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode == 0, f"{name}: {out.stderr[-500:]}"
        for flag in (a for a in argv[2:] if a.startswith("--")):
            assert flag in out.stdout, f"{name}: {flag} is not a flag of eis {argv[:2]}"


def test_cli_commands_exist() -> None:
    for module in [*COMMANDS.values(), *SERVICE_MODULES.values()]:
        spec = importlib.util.find_spec(module)
        assert spec is not None, f"{module} is missing"


def test_router_config_is_generated_from_the_schema(compose: dict) -> None:
    """deploy/zenohd.json5 is what `eis access config` makes from the topic table now."""
    from services.bus import access
    from services.launch.credentials import COMPOSE_CONFIG, COMPOSE_HEADER

    committed = (ROOT / COMPOSE_CONFIG).read_text()
    assert committed == access.to_json5(access.compose_router_config(), COMPOSE_HEADER), (
        "deploy/zenohd.json5 is stale: run `eis access config -o deploy/zenohd.json5`")
    out = subprocess.run([sys.executable, "-m", "services.cli", "access", "config"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0 and out.stdout == committed
    zenohd = compose["services"]["zenohd"]
    config_path = zenohd["command"][zenohd["command"].index("-c") + 1]
    assert f"./{COMPOSE_CONFIG}:{config_path}:ro" in zenohd["volumes"]


def test_zenohd_requires_auth_and_is_published_on_loopback_only(compose: dict) -> None:
    from services.bus import access

    zenohd = compose["services"]["zenohd"]
    assert all(str(p).startswith("127.0.0.1:") for p in zenohd.get("ports", [])), zenohd["ports"]
    assert "--listen" not in zenohd["command"]  # endpoints and auth come from the config only
    config = access.compose_router_config()
    assert config["access_control"]["default_permission"] == "deny"
    secret = Path(config["transport"]["auth"]["usrpwd"]["dictionary_file"]).name
    assert secret in zenohd["secrets"]
    assert compose["secrets"][secret]["file"] == "./deploy/secrets/credentials.txt"


def test_each_container_is_its_own_identity(compose: dict) -> None:
    """Each service logs in under its own name with its own secret; none is committed."""
    for name, svc in _project_services(compose).items():
        identity = svc["labels"]["eis.service"]
        env = svc["environment"]
        assert env["EIS_ZENOH_USER"] == identity, name
        assert env["EIS_CONNECT"] == "tcp/zenohd:7447", name
        secret = f"{identity}_password"
        assert svc["secrets"] == [secret], name
        assert env["EIS_ZENOH_PASSWORD_FILE"] == f"/run/secrets/{secret}", name
        assert compose["secrets"][secret]["file"] == f"./deploy/secrets/{identity}.password"
        assert not any("PASSWORD" in k and not k.endswith("_FILE") for k in env), name
    assert "deploy/secrets/" in (ROOT / ".gitignore").read_text().splitlines()


def test_the_real_profile_runs_on_a_mission_file(compose: dict) -> None:
    """On a real robot nothing reads a simulator scenario: robot_io's ros2 backend takes none,
    and mapper, perception, planner and viewer are told the mission file (EIS_MISSION, in the
    mounted deploy/mission/)."""
    services = _project_services(compose)
    real = services["robot_io-real"]["command"]
    assert "--scenario" not in real and real[real.index("--backend") + 1] == "ros2"
    for name in ("mapper", "perception", "planner", "viewer"):
        command = services[name]["command"]
        assert "--scenario" not in command, name
        assert command[command.index("--mission") + 1] == "${EIS_MISSION:-paper_fig10}", name
        assert "./deploy/mission:/app/mission:ro" in services[name]["volumes"], name
