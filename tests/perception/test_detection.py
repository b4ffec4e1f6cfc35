"""Colour candidates on synthetic RGB-D images (warped reference faces with known geometry)."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core.colour import ColourConfig, ColourModels
from services.perception.core.detection import detect

from .conftest import INTR, SIZES_M, synthetic_face_view


@pytest.fixture(scope="module")
def colours(references):
    return ColourModels.from_textures(references)


def _push(name):
    s = SIZES_M[name]
    return {name: 0.25 * (s[0] + s[1])}


@pytest.mark.parametrize("dist_m", [1.0, 2.5, 5.0])
@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_face_on_face_localised(references, colours, name, dist_m):
    rng = np.random.default_rng(3)
    side = SIZES_M[name][0]
    img, depth, pose, face_c = synthetic_face_view(references[name][1], dist_m, 0.0, side, rng,
                                                   offset_x_m=0.3)
    dets, _ = detect(img, depth, INTR, pose, colours, _push(name), max_size_m={name: side})
    mine = [d for d in dets if d.class_name == name]
    others = [d for d in dets if d.class_name != name]
    assert len(mine) == 1 and not others
    d = mine[0]
    # object centre = face centre pushed half the object depth along the ray; the blob is
    # the class-coloured part of the face (black/white specks excluded), hence cm-level bias
    expected = face_c + d.ray_map * side / 2
    assert np.linalg.norm(d.position_m - expected) < 0.03 + 0.01 * dist_m
    true_bearing = np.arctan2(face_c[1], face_c[0])
    assert abs(d.bearing_rad - true_bearing) < np.radians(1.5)


def test_no_detection_on_grey(colours):
    img = np.full((480, 640, 3), 128, np.uint8)
    depth = np.full((480, 640), 3.0, np.float32)
    from services.perception.core.camera import CameraPose

    dets, _ = detect(img, depth, INTR, CameraPose.from_yaw_pitch([0, 0, 1], 0.0), colours, {})
    assert dets == []


def test_blob_without_depth_skipped_and_counted(references, colours):
    rng = np.random.default_rng(4)
    img, depth, pose, _ = synthetic_face_view(references["A"][0], 2.0, 0.0, 0.4, rng)
    depth[:] = np.nan
    dets, counts = detect(img, depth, INTR, pose, colours, _push("A"))
    assert dets == [] and counts["no_depth"] >= 1


def test_tiny_blobs_ignored(colours):
    from services.perception.core.camera import CameraPose

    img = np.full((480, 640, 3), 128, np.uint8)
    img[100:103, 100:103] = (215, 25, 30)  # 9 px of class-A red
    depth = np.full((480, 640), 3.0, np.float32)
    cfg = ColourConfig()
    assert 9 < cfg.min_area_px
    dets, _ = detect(img, depth, INTR, CameraPose.from_yaw_pitch([0, 0, 1], 0.0), colours, {})
    assert dets == []
