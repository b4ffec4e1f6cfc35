"""Bad input to the perception core is logged and counted, never a crash."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from services.perception.core.camera import CameraPose, Intrinsics
from services.perception.core.pipeline import PerceptionCore

from .conftest import INTR, SIZES_M, synthetic_face_view
from .test_appearance import toy_model
from .test_recognition import CAM_META


@pytest.fixture(scope="module")
def core(references):
    m = toy_model()
    classes = {k: m.classes["A"] for k in ("A", "B", "C")}
    return PerceptionCore(references, SIZES_M, type(m)(classes, m.noise_pmf, 12, m.eps, CAM_META))


@pytest.fixture(scope="module")
def frame(references):
    return synthetic_face_view(references["A"][0], 1.5, 10.0, 0.4, np.random.default_rng(12))


POSE = CameraPose.from_yaw_pitch([0.0, 0.0, 1.0], 0.0)
GOOD_DEPTH = np.full((480, 640), 2.0, np.float32)


@pytest.mark.parametrize(
    ("image", "encoding", "depth", "intr", "pose", "why"),
    [
        (np.zeros((0, 0, 3), np.uint8), "rgb8", GOOD_DEPTH, INTR, POSE, "empty image"),
        (np.zeros((240, 320, 3), np.uint8), "rgb8", GOOD_DEPTH, INTR, POSE, "image size"),
        (np.zeros((480, 640, 3), np.uint8), "yuv422", GOOD_DEPTH, INTR, POSE, "unknown image"),
        (np.zeros((480, 640), np.uint8), "rgb8", GOOD_DEPTH, INTR, POSE, "does not match"),
        (np.zeros((480, 640, 3), np.float32), "rgb8", GOOD_DEPTH, INTR, POSE, "does not match"),
        (np.zeros((480, 640, 3), np.uint8), "rgb8", np.zeros((10, 10), np.float32), INTR, POSE,
         "not registered"),
        (np.zeros((480, 640, 3), np.uint8), "rgb8", np.zeros((480, 640), np.uint16), INTR, POSE,
         "float metres"),
        (np.zeros((480, 640, 3), np.uint8), "rgb8", np.zeros((0,), np.float32), INTR, POSE,
         "empty depth"),
        (np.zeros((480, 640, 3), np.uint8), "rgb8", GOOD_DEPTH,
         Intrinsics(np.nan, 1.0, 1.0, 1.0, 640, 480), POSE, "bad intrinsics"),
        (np.zeros((480, 640, 3), np.uint8), "rgb8", GOOD_DEPTH, INTR,
         CameraPose(np.full((3, 3), np.nan), np.zeros(3)), "not finite"),
        (np.zeros((480, 640, 3), np.uint8), "rgb8", GOOD_DEPTH, INTR,
         CameraPose(2 * np.eye(3), np.zeros(3)), "orthonormal"),
    ],
)
def test_bad_frames_are_refused_with_a_reason(core, image, encoding, depth, intr, pose, why,
                                              caplog):
    before = core.counts["bad_input"]
    with caplog.at_level(logging.WARNING):
        res = core.process_frame(1.0, image, encoding, depth, intr, pose)
    assert res.observations == [] and res.error is not None and why in res.error
    assert core.counts["bad_input"] == before + 1
    assert why in caplog.text


def test_depth_all_nan_gives_no_candidate_but_no_crash(core, frame, caplog):
    img, depth, pose, _ = frame
    n_tracks = len(core.candidates())
    with caplog.at_level(logging.WARNING):
        res = core.process_frame(2.0, img, "rgb8", np.full_like(depth, np.nan), INTR, pose)
    assert res.error is None and res.observations == []
    assert core.counts["depth_all_nan"] >= 1 and core.counts["no_depth"] >= 1
    assert len(core.candidates()) == n_tracks
    assert "no valid pixel" in caplog.text


def test_bgr_and_rgba_encodings_accepted(core, frame):
    img, depth, pose, _ = frame
    r1 = core.process_frame(3.0, img[:, :, ::-1].copy(), "bgr8", depth, INTR, pose)
    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
    r2 = core.process_frame(4.0, rgba, "rgba8", depth, INTR, pose)
    for r in (r1, r2):
        assert r.error is None
        assert [o.detection.class_name for o in r.observations] == ["A"]
        assert r.observations[0].scores is not None and r.observations[0].scores.verified


@pytest.mark.parametrize("stamp", [float("nan"), float("inf"), None, "t"])
def test_bad_stamp_refused(core, frame, stamp):
    img, depth, pose, _ = frame
    res = core.process_frame(stamp, img, "rgb8", depth, INTR, pose)
    assert res.error is not None and res.observations == []


def test_unknown_class_in_p_recog_is_a_value_error(core):
    from services.perception.core.recognition import p_recog_by_bin

    with pytest.raises(ValueError, match="no class"):
        p_recog_by_bin(np.zeros((2, 2)), [1.0, 1.0], "Z", 1.4, 0.9, core.model)
