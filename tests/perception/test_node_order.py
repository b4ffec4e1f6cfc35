"""Perception's node decides by stamps, not by arrival: reordered inputs, same outputs.

Topics overtake each other on Zenoh (a 1.2 MB depth image behind many small /tf messages),
and how far depends on the machine's load. The recorded inputs of a golden mission are fed
once in log order and once with every depth image and camera_info held back behind the
next 40 messages: the candidates published must be identical. A frame whose depth never
comes is dropped only by the wall-clock fault path (``tick``), and the node keeps serving.
"""

from __future__ import annotations

from pathlib import Path

from services.bus import codec, schema
from services.bus.mcap_io import read_recording
from services.bus.node_runner import Output
from services.bus.zenoh_bus import Meta, Received
from services.perception import node
from services.replay.main import service_argv

GOLDEN = Path(__file__).resolve().parents[2] / "recordings" / "paper_fig10_hard.mcap"
HOLD_BACK = 40


def _inputs() -> list[tuple[schema.Topic, bytes]]:
    h = node.build_handler(service_argv(GOLDEN, "perception", None))
    wanted = set(h.inputs)
    return [(r.topic, r.payload) for r in read_recording(GOLDEN) if r.topic in wanted]


def _feed(h, records) -> list[Output]:
    out: list[Output] = list(h.start() or ())
    for topic, payload in records:
        msg = codec.decode(payload, topic.type)
        out += h.handle(Received(topic, msg, Meta(topic.name, "", len(payload), 0)))
    return out


def _candidates(outputs: list[Output]) -> list[bytes]:
    return [codec.encode(o.msg) for o in outputs if o.topic is schema.CANDIDATES]


def _held_back(records):
    """Every depth image and camera_info delivered HOLD_BACK messages late."""
    out, late = [], []
    for i, rec in enumerate(records):
        if rec[0] in (schema.DEPTH, schema.CAMERA_INFO):
            late.append((i + HOLD_BACK, rec))
        else:
            out.append(rec)
        while late and late[0][0] <= i:
            out.append(late.pop(0)[1])
    return out + [rec for _, rec in late]


def test_reordered_inputs_give_the_same_candidates() -> None:
    records = _inputs()
    argv = service_argv(GOLDEN, "perception", None)
    in_order = _candidates(_feed(node.build_handler(argv), records))
    shuffled = _held_back(records)
    assert shuffled != records
    reordered = _candidates(_feed(node.build_handler(argv), shuffled))
    assert len(in_order) > 5 and reordered == in_order


def test_a_frame_whose_depth_never_comes_is_dropped_by_the_fault_path_only() -> None:
    records = _inputs()
    first_depth = next(i for i, r in enumerate(records) if r[0] is schema.DEPTH)
    lost = records[:first_depth] + records[first_depth + 1:]
    h = node.build_handler(service_argv(GOLDEN, "perception", None))
    out = _feed(h, lost)
    assert h.frames_dropped == 0 and not _candidates(out)  # waits: nothing is decided early
    assert not h.tick(100.0)  # the wait starts
    late = list(h.tick(100.0 + node.FRAME_WAIT_WALL_S + 0.1))
    assert h.frames_dropped == 1
    assert _candidates(late)  # the later frames were processed and acknowledged


def test_opencv_threads_are_one_by_default_and_change_no_output() -> None:
    """The service runs OpenCV on one thread unless told otherwise (``--cv-threads``), and
    the candidates it publishes for a golden mission are the same bytes on one or two."""
    import cv2

    saved = cv2.getNumThreads()
    try:
        argv = service_argv(GOLDEN, "perception", None)
        records = _inputs()
        outputs = {}
        for threads in (1, 2):
            h = node.build_handler([*argv, "--cv-threads", str(threads)])
            assert cv2.getNumThreads() == threads
            outputs[threads] = _candidates(_feed(h, records))
        assert outputs[1] and outputs[1] == outputs[2]
        node.build_handler(argv)
        assert cv2.getNumThreads() == node.CV_THREADS == 1
    finally:
        cv2.setNumThreads(saved)
