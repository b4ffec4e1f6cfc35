"""Procedural textures: deterministic, colour-dominated, SIFT-rich, mutually non-matching."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np
import pytest

from sim.textures import (
    CLASS_COLOURS,
    FACE_NAMES,
    dominant_fraction,
    face_texture,
    face_textures,
    texture_atlas,
)

CLASSES = ("A", "B", "C")


def _sift(img: np.ndarray):
    return cv2.SIFT_create().detectAndCompute(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), None)


def _inliers(fa, fb) -> int:
    """RANSAC homography inliers (ratio 0.75, 5 px), the perception scoring."""
    (ka, da), (kb, db) = fa, fb
    matches = cv2.BFMatcher().knnMatch(da, db, k=2)
    good = [m for m, n in matches if m.distance < 0.75 * n.distance]
    if len(good) < 4:
        return 0
    src = np.float32([ka[m.queryIdx].pt for m in good])
    dst = np.float32([kb[m.trainIdx].pt for m in good])
    _, mask = cv2.findHomography(src, dst, cv2.RANSAC, 5.0)
    return 0 if mask is None else int(mask.sum())


def test_shape_dtype_and_determinism():
    img = face_texture("A", 0)
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    assert np.array_equal(img, face_texture("A", 0))
    img[:] = 0  # a returned image is a private copy
    assert face_texture("A", 0).any()
    assert face_texture("B", 2, 128).shape == (128, 128, 3)
    assert len(face_textures("C")) == 6 == len(FACE_NAMES)
    assert not np.array_equal(face_texture("A", 0), face_texture("A", 1))
    assert not np.array_equal(face_texture("A", 0), face_texture("A", 0, texture_seed=3))


@pytest.mark.parametrize(
    "args",
    [("Z", 0, 256), ("A", 6, 256), ("A", -1, 256), ("A", 0, 8), ("A", 1.5, 256), ("A", 0, 99.0)],
)
def test_bad_arguments_raise(args):
    with pytest.raises(ValueError):
        face_texture(*args)


def test_class_hues_well_separated():
    hues = {c: colorsys.rgb_to_hsv(*(v / 255 for v in rgb))[0] * 360 for c, rgb in
            CLASS_COLOURS.items()}
    names = sorted(hues)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            d = abs(hues[a] - hues[b])
            assert min(d, 360 - d) >= 60, (a, b, hues)


@pytest.mark.parametrize("cls", CLASSES)
def test_dominant_colour_covers_most_of_each_face(cls):
    for seed in (None, 5):
        for img in face_textures(cls, texture_seed=seed):
            assert dominant_fraction(img, CLASS_COLOURS[cls]) > 0.85
            for other in CLASSES:
                if other != cls:
                    assert dominant_fraction(img, CLASS_COLOURS[other]) < 0.02


def test_sift_rich_and_faces_do_not_match_each_other():
    faces = {(c, i): f for c in CLASSES for i, f in enumerate(face_textures(c))}
    faces.update({("A*", i): f for i, f in enumerate(face_textures("A", texture_seed=3))})
    feats = {k: _sift(v) for k, v in faces.items()}
    for k, (kp, _) in feats.items():
        assert len(kp) >= 300, (k, len(kp))
    worst = 0
    keys = sorted(feats)
    for a in keys:
        for b in keys:
            if a != b and a[0] != b[0]:  # different classes (or a class vs its distractor)
                worst = max(worst, _inliers(feats[a], feats[b]))
    assert worst < 10
    # a face matches itself after a mild scale and rotation
    img = faces[("B", 3)]
    rot = cv2.warpAffine(img, cv2.getRotationMatrix2D((128, 128), 20, 0.8), (256, 256))
    assert _inliers(_sift(rot), feats[("B", 3)]) >= 50


def test_atlas_layout():
    faces = face_textures("A", 64)
    atlas = texture_atlas(faces)
    assert atlas.shape == (128, 192, 3)
    assert np.array_equal(atlas[64:, 0:64], faces[3])
    with pytest.raises(ValueError):
        texture_atlas(faces[:5])
