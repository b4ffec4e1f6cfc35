"""The ``eis`` entry point itself."""

from __future__ import annotations

import subprocess
import sys

from services.bus.schema import SERVICES


def test_service_help_lists_every_service_and_its_flags() -> None:
    out = subprocess.run([sys.executable, "-m", "services.cli", "service", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for name in SERVICES:
        assert f"== eis service {name} ==" in out.stdout
    assert "--backend" in out.stdout and "--loss" in out.stdout  # robot_io's, planner's
    bad = subprocess.run([sys.executable, "-m", "services.cli", "service", "nosuch"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "name one of" in bad.stderr
