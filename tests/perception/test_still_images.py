"""SIFT on images taken standing still (``verify_still_images``), not only verify actions'.

The camera counts as still when its ``/tf`` pose did not change through ``still_s`` (half the
robot's capture dwell) before the image. Checked on poses built here (a dwell, a turn, a head
pan, no history) and on the golden paper_fig10 hard run, whose mission keeps the paper's
protocol: replayed with still images matched, the captures of its look-around and
observations verify objects its verify-only run left as candidates, and no image taken
during a move is matched.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from services.bus import codec, schema
from services.bus.mcap_io import read_recording
from services.bus.tf_buffer import Pose2D
from services.bus.zenoh_bus import Meta, Received
from services.mission.load import load_mission
from services.perception import node
from services.replay.main import service_argv

GOLDEN = Path(__file__).resolve().parents[2] / "recordings" / "paper_fig10_hard.mcap"
S = 1_000_000_000


def _handler_with_poses(poses: list[tuple[float, Pose2D]]) -> node.PerceptionHandler:
    """A handler (still_s 0.25 s) whose tf holds map -> camera at these (time s, pose)."""
    h = node.PerceptionHandler(core=None, still_s=0.25)  # type: ignore[arg-type]
    for t_s, pose in poses:
        assert h.tf.add(schema.FRAME_MAP, schema.FRAME_CAMERA, round(t_s * S), pose)
    return h


def _still(h: node.PerceptionHandler, t_s: float) -> bool:
    cam = h.tf.lookup(schema.FRAME_MAP, schema.FRAME_CAMERA, round(t_s * S))
    return h._is_still(schema.FRAME_CAMERA, round(t_s * S), cam)


def test_the_camera_is_still_only_after_standing_through_the_window() -> None:
    here = Pose2D(1.0, 2.0, 0.3, 1.4, 0.1)
    poses = [(0.1 * k, here) for k in range(6)]  # stands 0.0-0.5 s
    poses += [(0.5 + 0.1 * k, Pose2D(1.0, 2.0, 0.3 + 0.05 * k, 1.4, 0.1)) for k in range(1, 5)]
    poses += [(0.9 + 0.1 * k, Pose2D(1.0, 2.0, 0.5, 1.4, 0.1)) for k in range(1, 6)]
    h = _handler_with_poses(poses)  # turns 0.5-0.9 s, stands again from 0.9 s
    assert _still(h, 0.5)  # the capture at the end of a dwell
    assert not _still(h, 0.7) and not _still(h, 0.9)  # turning; the turn just ended
    assert not _still(h, 1.1) and _still(h, 1.2)  # the window must clear the turn
    assert not _still(h, 0.2)  # no pose that far back: not known to be still


@pytest.mark.parametrize("moved", [Pose2D(1.03, 2.0, 0.3, 1.4, 0.1),  # walked 3 cm
                                   Pose2D(1.0, 2.0, 0.32, 1.4, 0.1),  # head pan 1.1 deg
                                   Pose2D(1.0, 2.0, 0.3, 1.4, 0.12)])  # tilt 1.1 deg
def test_a_small_motion_in_the_window_is_not_still(moved: Pose2D) -> None:
    here = Pose2D(1.0, 2.0, 0.3, 1.4, 0.1)
    h = _handler_with_poses([(0.0, here), (0.1, here), (0.2, moved), (0.5, moved)])
    assert _still(h, 0.5) and not _still(h, 0.3)


def test_verify_only_never_calls_an_image_still() -> None:
    here = Pose2D(1.0, 2.0, 0.3, 1.4, 0.1)
    h = _handler_with_poses([(0.0, here), (1.0, here)])
    h.still_s = None
    assert not _still(h, 1.0)


def test_the_mission_switch_sets_the_window_from_the_capture_dwell() -> None:
    argv = service_argv(GOLDEN, "perception", None)
    assert node.build_handler(argv).still_s is None  # paper_fig10: the paper's protocol
    mission = load_mission("room_behind_start")
    assert mission.planner.verify_still_images
    h = node.build_handler(["--mission", "room_behind_start"])
    assert h.still_s == pytest.approx(mission.robot.capture_s / 2.0)


def _replay(still_s: float | None) -> tuple[dict[str, int], list[int], list[tuple[int, int]]]:
    """Perception fed the golden's inputs: final states by id, the stamps it matched, and
    the [start, end] of every move."""
    h = node.build_handler(service_argv(GOLDEN, "perception", None))
    h.still_s = still_s
    matched: list[int] = []
    process = h.core.process_frame

    def spy(stamp_s, *args, verify=True, **kwargs):
        if verify:
            matched.append(round(stamp_s * S))
        return process(stamp_s, *args, verify=verify, **kwargs)

    h.core.process_frame = spy  # type: ignore[method-assign]
    moves: list[tuple[int, int]] = []
    last: dict[str, int] = {}
    started = None
    for rec in read_recording(GOLDEN):
        if rec.topic not in h.inputs:
            continue
        msg = codec.decode(rec.payload, rec.topic.type)
        if rec.topic is schema.ROBOT_STATUS and msg.action == "move":
            stamp = msg.header.stamp.sec * S + msg.header.stamp.nanosec
            if msg.state == node.RUNNING:
                started = stamp
            elif msg.state in node.TERMINAL_STATES and started is not None:
                moves.append((started, stamp))
        for out in h.handle(Received(rec.topic, msg, Meta(rec.topic.name, "", 0, 0))):
            if out.topic is schema.CANDIDATES:
                last = {c.id: int(c.state) for c in out.msg.candidates}
    return last, matched, moves


def test_still_images_verify_what_the_verify_only_run_left_as_candidates() -> None:
    only, matched_only, _ = _replay(None)
    assert only and set(only.values()) == {0} and not matched_only  # the golden: no verify
    still, matched, moves = _replay(0.25)
    assert sum(v == 1 for v in still.values()) >= 2
    assert matched and moves
    # (a move starts at the stamp of the capture that ended the action before it)
    assert not [t for t in matched for a, b in moves if a < t <= b]
