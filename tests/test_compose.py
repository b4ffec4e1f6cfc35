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

from services.bus.schema import SERVICES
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
    assert labels == set(SERVICES)
    robot = [
        s for s in _project_services(compose).values() if s["labels"]["eis.service"] == "robot_io"
    ]
    assert sorted(p for s in robot for p in s["profiles"]) == ["real", "sim"]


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
                "${EIS_LOSS:-none}", "none"
            )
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
