"""Hostile stamps to perception: a /robot/status (or an image) stamped far in the future is
rejected (logged once, counted) and never holds back a later, genuine acknowledgement."""

from __future__ import annotations

import logging

import numpy as np

from services.bus import schema
from services.bus.tf_buffer import Pose2D
from services.bus.zenoh_bus import Meta, Received
from services.perception.node import build_handler
from services.robot_io import messages
from services.robot_io.backend import CameraEvent, CameraModel, LaserMount, PoseEvent

S = 1_000_000_000
LASER = LaserMount(0.0, 0.3)
CAMERA = CameraModel(64, 48, 50.0, 50.0, 32.0, 24.0, 1.4)


def _received(out) -> Received:
    return Received(out.topic, out.msg, Meta(out.topic.name, "", 0, 0))


def _tf(stamp_ns: int) -> Received:
    pose = PoseEvent(stamp_ns, Pose2D(1.0, 2.75, 0.0), Pose2D(0.0, 0.0, 0.0))
    return next(_received(o) for o in messages.pose_outputs(pose, LASER, CAMERA)
                if o.topic is schema.TF)


def _done(cmd_id: int, stamp_ns: int, image_ns: int = 0) -> Received:
    out = messages.status(stamp_ns, cmd_id, "move", 2, "", stamp_ns, 1.0, None, 0, image_ns)
    return _received(out)


def _acks(outputs) -> list[int]:
    return [o.msg.last_image_stamp.sec for o in outputs if o.topic is schema.CANDIDATES]


def test_future_status_is_rejected_and_never_blocks_acks(caplog) -> None:
    perception = build_handler(["--scenario", "paper_fig10"])
    inputs = [_tf(1 * S), _done(99, 10**6 * S, 10**6 * S), _done(1, 1 * S),
              _tf(2 * S), _done(2, 2 * S)]
    outputs = []
    with caplog.at_level(logging.ERROR, logger="perception"):
        for item in inputs:
            outputs += perception.handle(item)
    assert _acks(outputs) == [1, 2]
    assert perception.rejected["future_stamp"] == 1 and not perception.acks
    assert sum("future_stamp" in r.getMessage() for r in caplog.records) == 1


def test_status_queued_before_any_sensor_is_judged_later() -> None:
    perception = build_handler(["--scenario", "paper_fig10"])
    outputs = list(perception.handle(_done(99, 10**6 * S, 10**6 * S)))  # nothing seen yet
    for item in (_tf(1 * S), _done(1, 1 * S)):
        outputs += perception.handle(item)
    assert _acks(outputs) == [1] and perception.rejected["future_stamp"] == 1


def test_far_future_image_is_rejected() -> None:
    perception = build_handler(["--scenario", "paper_fig10"])
    perception.handle(_tf(1 * S))
    frame = CameraEvent(10**6 * S, np.zeros((48, 64, 3), np.uint8),
                        np.ones((48, 64), np.float32), 0.0)
    for out in messages.camera_outputs(frame, CAMERA):
        perception.handle(_received(out))
    assert perception.rejected["future_stamp"] == 2  # the image and its depth
    assert not perception.images and not perception.depths
