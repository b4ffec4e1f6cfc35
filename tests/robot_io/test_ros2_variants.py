"""Key formats, type hashes and namespaces: each variant of the robot side drives a short move.

- bridge: zenoh-bridge-ros2dds keys (``robot0/scan``, no type, no attachment);
- humble: ``TypeHashNotSupported`` in every key, our cmd_vel hash set explicitly;
- humble-auto (slow): the same, found from the emulator's rmw_zenoh liveliness tokens;
- foreign: an unknown RIHS01 hash and sensors without attachments (accepted by type name; our
  cmd_vel still carries its attachment: the emulator, like rmw_zenoh, drops samples without);
- namespace: rmw_zenoh on our own domain 0 under ``/robot0`` (no mixing with our ``/scan``);
- realtime: robot_io's ``--clock realtime`` (as in docker-compose's real profile): its pacer
  must not hold the control loop back.
A cmd_vel hash mismatch is refused before moving; a colliding configuration does not start.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.bus import schema
from services.bus.zenoh_bus import Bus
from tests.bus.rmw_zenoh_format import gid, parse_token
from tests.ros2_emulator.client import DONE, FAILED
from tests.ros2_emulator.rig import TEST_ENV, Rig

VARIANTS = {
    "bridge": (
        ("--key-format", "bridge", "--namespace", "/robot0"),
        {"EIS_ROS2_KEY_FORMAT": "bridge", "EIS_ROS2_NAMESPACE": "/robot0"},
        "robot0/cmd_vel",
    ),
    "humble": (
        ("--type-hash", "humble", "--no-liveliness"),
        {"EIS_ROS2_TYPE_HASH": "humble"},
        "Twist_/TypeHashNotSupported",
    ),
    "foreign": (
        ("--type-hash", "foreign", "--no-attachment"),
        {},
        "Twist_/RIHS01_",
    ),
    "namespace": (
        ("--domain", "0", "--namespace", "/robot0"),
        {"EIS_ROS2_DOMAIN": "0", "EIS_ROS2_NAMESPACE": "/robot0"},
        "0/robot0/cmd_vel/",
    ),
    "realtime": ((), {}, "1/cmd_vel/", ("--clock", "realtime")),
}
SLOW_VARIANTS = {
    "humble-auto": (("--type-hash", "humble"), {}, "Twist_/TypeHashNotSupported"),
}


def _scan_publisher_gid(bus: Bus) -> bytes:
    """The GID of robot_io's /scan publisher on our domain, from its rmw_zenoh token."""
    keys: set[str] = set()
    deadline = time.monotonic() + 10.0
    while not keys and time.monotonic() < deadline:
        replies = bus.session.liveliness().get(f"@ros2_lv/{bus.config.domain_id}/**",
                                               timeout=2.0)
        tokens = [parse_token(str(r.ok.key_expr)) for r in replies if r.ok is not None]
        keys = {t.key for t in tokens
                if (t.entity, t.node, t.topic) == ("MP", "robot_io", schema.SCAN.name)}
    (key,) = keys
    return gid(key)


def drive(tmp_path: Path, emulator_args: tuple[str, ...], env: dict[str, str], key: str,
          robot_io_args: tuple[str, ...] = ()) -> Rig:
    rig = Rig(tmp_path, emulator_args, env, robot_io_args=robot_io_args)
    try:
        w = rig.watch
        x, y, _ = w.pose()
        st = w.wait_final(w.move([(x + 0.6, y)]), 20.0)
        assert st.state == DONE, st.reason + rig.output("robot_io")[-2000:]
        # 0.6 m at 0.5 m/s with 1 m/s^2: ~1.7 s; a pacer holding the control loop back is slower
        assert st.duration_s < 3.0
        time.sleep(0.2)
        x2, y2, _ = w.pose()
        assert math.hypot(x2 - x - 0.6, y2 - y) < 0.1
        truth = w.truth_now()
        assert truth["cmd_ok"] > 10 and truth["cmd_rejected"] == 0
        keys = [ln for ln in rig.output("robot_io").splitlines() if "commands go to" in ln]
        assert keys and key in keys[-1], keys
        # what we republish is ours only: the robot's samples never reach our contract topics
        # (every /scan there carries the GID of robot_io's own publisher, rmw_zenoh's from
        # its graph token)
        ours = _scan_publisher_gid(w.bus)
        assert w.messages(schema.SCAN) and all(r.meta.gid == ours for r in w.messages(schema.SCAN))
    except BaseException:
        rig.close()
        raise
    return rig


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_variant_drives_the_robot(tmp_path: Path, variant: str) -> None:
    drive(tmp_path, *VARIANTS[variant]).close()


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(SLOW_VARIANTS))
def test_slow_variant_drives_the_robot(tmp_path: Path, variant: str) -> None:
    drive(tmp_path, *SLOW_VARIANTS[variant]).close()


def test_type_hash_mismatch_is_refused_before_moving(tmp_path: Path) -> None:
    """A Humble robot without liveliness tokens, our cmd_vel keyed with the Jazzy hash."""
    rig = Rig(tmp_path, ("--type-hash", "humble", "--no-liveliness"),
              {"EIS_ROS2_TYPE_HASH": "jazzy", "EIS_ROS2_STARTUP_S": "1"})
    try:
        w = rig.watch
        x, y, _ = w.pose()
        st = w.wait_final(w.move([(x + 0.6, y)]), 10.0)
        assert st.state == FAILED
        assert "not ready" in st.reason and "EIS_ROS2_TYPE_HASH" in st.reason
        assert w.truth_now()["cmd_ok"] == 0
    finally:
        rig.close()


def test_colliding_configuration_does_not_start(tmp_path: Path) -> None:
    """The robot's rmw_zenoh /scan on our own domain would mix with ours: refused."""
    env = {**TEST_ENV, "EIS_ROS2_DOMAIN": "0", "EIS_CONNECT": "tcp/127.0.0.1:9"}
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "service", "robot_io", "--backend", "ros2"],
        env={**os.environ, **env}, capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 1
    assert "robot topic /scan on domain 0 is robot_io's own /scan" in out.stderr
