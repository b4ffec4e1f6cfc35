"""The TF buffer chains and interpolates planar transforms, and refuses what it cannot know."""

from __future__ import annotations

import math

import pytest

from services.bus import codec
from services.bus.tf_buffer import Pose2D, TfBuffer, TfLookupError, transform_stamped, yaw_of


def test_chain_and_interpolate() -> None:
    buf = TfBuffer()
    buf.add("map", "odom", 0, Pose2D(0, 0, 0))
    buf.add("odom", "base_link", 0, Pose2D(1.0, 0.0, 0.0))
    buf.add("odom", "base_link", 1_000_000_000, Pose2D(2.0, 0.0, math.pi / 2))
    buf.add("base_link", "laser", 0, Pose2D(0.1, 0.0, 0.0, 0.3))
    pose = buf.lookup("map", "laser", 500_000_000, tolerance_ns=10**10)
    assert pose.x_m == pytest.approx(1.5 + 0.1 * math.cos(math.pi / 4))
    assert pose.y_m == pytest.approx(0.1 * math.sin(math.pi / 4))
    assert pose.yaw_rad == pytest.approx(math.pi / 4)
    assert pose.z_m == pytest.approx(0.3)


def test_yaw_interpolates_across_pi() -> None:
    buf = TfBuffer()
    buf.add("map", "b", 0, Pose2D(0, 0, math.pi - 0.1))
    buf.add("map", "b", 10, Pose2D(0, 0, -math.pi + 0.1))
    assert abs(buf.lookup("map", "b", 5).yaw_rad) == pytest.approx(math.pi)


def test_out_of_range_and_unconnected_raise() -> None:
    buf = TfBuffer()
    buf.add("map", "b", 100, Pose2D(0, 0, 0))
    with pytest.raises(TfLookupError):
        buf.lookup("map", "b", 200)
    with pytest.raises(TfLookupError):
        buf.lookup("map", "c", 100)
    assert buf.lookup("map", "b", 150, tolerance_ns=50).x_m == 0.0


def test_message_round_trip_and_nan_ignored() -> None:
    buf = TfBuffer()
    good = transform_stamped("map", "b", 5, Pose2D(1, 2, 0.7, 0.4))
    bad = transform_stamped("map", "c", 5, Pose2D(float("nan"), 0, 0))
    msg = codec.make("tf2_msgs/msg/TFMessage", transforms=[good, bad])
    assert buf.add_message(codec.decode(codec.encode(msg), msg.__msgtype__)) == 1
    assert yaw_of(good.transform.rotation) == pytest.approx(0.7)
    got = buf.lookup("map", "b", 5)
    assert (got.x_m, got.y_m, got.yaw_rad, got.z_m) == pytest.approx((1, 2, 0.7, 0.4))


def test_pitch_survives_the_message() -> None:
    from services.bus.tf_buffer import pitch_of, quaternion

    q = quaternion(0.8, 0.26)
    assert yaw_of(q) == pytest.approx(0.8) and pitch_of(q) == pytest.approx(0.26)
    buf = TfBuffer()
    buf.add("map", "base", 0, Pose2D(1, 0, 0.5))
    tf = transform_stamped("base", "camera", 0, Pose2D(0, 0, 0.3, 1.4, 0.26))
    buf.add_message(codec.make("tf2_msgs/msg/TFMessage", transforms=[tf]))
    got = buf.lookup("map", "camera", 0)
    assert (got.yaw_rad, got.pitch_rad, got.z_m) == pytest.approx((0.8, 0.26, 1.4))
