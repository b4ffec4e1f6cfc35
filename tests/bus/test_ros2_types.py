"""``services/bus/ros2_types.py``, the copy of rosbags' Jazzy definitions that the codec's
store is built from: up to date, the same definitions and RIHS01 hashes as rosbags' full
store, and a type outside it still works (taken from the full store when first named)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from services.bus import codec, ros2_types, schema
from services.bus.gen_ros2_types import ROOTS

ROOT = Path(__file__).resolve().parents[2]
FULL = get_typestore(Stores.ROS2_JAZZY)


def test_the_copy_is_what_the_generator_writes_now() -> None:
    out = subprocess.run([sys.executable, "-m", "services.bus.gen_ros2_types", "--check"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("name", sorted(ros2_types.FIELDDEFS))
def test_each_copied_type_has_rosbags_definition_and_hash(name: str) -> None:
    assert codec.msgdef(name) == FULL.generate_msgdef(name, ros_version=2)[0]
    assert codec.type_hash(name) == FULL.hash_rihs01(name)


def test_every_contract_type_is_in_the_store_without_the_full_one() -> None:
    store = codec.typestore()
    for topic in schema.TOPICS:
        assert topic.type in store.fielddefs, topic.name
    for name in ROOTS:
        assert name in store.fielddefs, name


def test_a_type_outside_the_copy_comes_from_the_full_store() -> None:
    name = "sensor_msgs/msg/Imu"
    assert name not in ros2_types.FIELDDEFS
    msg = codec.make(name, linear_acceleration=codec.make("geometry_msgs/msg/Vector3", z=9.81))
    back = codec.decode(codec.encode(msg), name)
    assert back.linear_acceleration.z == pytest.approx(9.81)
    assert codec.type_hash(name) == FULL.hash_rihs01(name)
    with pytest.raises(KeyError):
        codec.message_class("no_pkg/msg/Nothing")


def test_a_fresh_process_does_not_load_the_full_store() -> None:
    code = ("import sys; from services.bus import codec; "
            "codec.decode(codec.encode(codec.make('sensor_msgs/msg/LaserScan')), "
            "'sensor_msgs/msg/LaserScan'); "
            "print(any(m.startswith('rosbags.typesys.stores.ros2_') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.stdout.strip() == "False", out.stderr
