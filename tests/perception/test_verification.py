"""SIFT verification on synthetic views: targets verified, distractors and wrong classes not."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.core.verification import Verifier

from .conftest import synthetic_face_view


@pytest.fixture(scope="module")
def verifier(references):
    return Verifier(references)


def _bbox_of(img, depth):
    ys, xs = np.nonzero(depth < 7.0)
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


@pytest.mark.parametrize("face", [0, 3])
@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_reference_face_verified_on_the_right_surface(references, verifier, name, face):
    rng = np.random.default_rng(6)
    img, depth, _, _ = synthetic_face_view(references[name][face], 1.5, 20.0, 0.4, rng)
    s = verifier.verify(img, name, _bbox_of(img, depth))
    assert s.verified and s.best_surface == face
    assert s.best_inliers >= 3 * verifier.cfg.threshold
    others = np.delete(s.inliers, face)
    assert np.all(others < verifier.cfg.threshold)
    assert s.corners_px is not None


@pytest.mark.parametrize(("name", "seed"), [("A", 11), ("B", 12), ("C", 13), ("A", 3)])
def test_same_coloured_distractor_not_verified(verifier, name, seed):
    from sim.textures import face_textures

    rng = np.random.default_rng(seed)
    for face, tex in enumerate(face_textures(name, texture_seed=seed)[:4]):
        img, depth, _, _ = synthetic_face_view(tex, 1.0 + 0.3 * face, 10.0 * face, 0.4, rng)
        s = verifier.verify(img, name, _bbox_of(img, depth))
        assert not s.verified, (face, s.inliers)


def test_whole_image_mode_and_wrong_class(references, verifier):
    rng = np.random.default_rng(7)
    img, _, _, _ = synthetic_face_view(references["B"][2], 2.0, 0.0, 0.4, rng)
    assert verifier.verify(img, "B").verified  # no ROI: whole image
    assert not verifier.verify(img, "A").verified
    assert not verifier.verify(img, "C").verified


def test_featureless_and_empty_queries(references):
    v = Verifier({"A": references["A"]})
    flat = np.full((480, 640, 3), 120, np.uint8)
    s = v.verify(flat, "A", (10, 10, 50, 50))
    assert not s.verified and s.best_inliers == 0 and s.corners_px is None
    s = v.verify(flat, "A", (700, 500, 10, 10))  # ROI outside the image: empty crop
    assert not s.verified and s.best_inliers == 0
