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


def test_depth_cuts_split_layers_not_one_noisy_surface():
    from services.perception.core.detection import _depth_cuts

    rng = np.random.default_rng(0)
    # one box face at 8 m with the stereo noise of sigma 0.005 z^2 (0.32 m): never cut
    far = 8.0 + 0.005 * 64 * rng.standard_normal(3000)
    assert _depth_cuts(far, 0.3, 20).size == 0
    # a near box (1 m, 0.4 m deep) in front of a far one (2.4 m): one cut between them
    two = np.concatenate([rng.uniform(1.0, 1.4, 5000), rng.uniform(2.35, 2.6, 800),
                          np.full(50, np.nan)])
    cuts = _depth_cuts(two, 0.3, 20)
    assert cuts.size == 1 and 1.4 < cuts[0] < 2.35
    # a few stray pixels far behind do not make a layer of their own
    stray = np.concatenate([rng.uniform(1.0, 1.4, 5000), np.full(10, 3.5)])
    assert _depth_cuts(stray, 0.3, 20).size == 0


def test_a_box_seen_past_a_same_coloured_one_is_its_own_candidate():
    """Generated room 7001: from (1.63, 3.18) facing +x, a B-coloured distractor on a
    table (1 m away) and the B box on the floor behind it (2.4 m) touch in the image and
    were one blob, localised at the distractor, so the box was never verified. Cut by
    depth, each is a candidate, the box where it stands, and SIFT verifies it."""
    from sim.random_room import generate_room

    from .sim_helpers import SimRig

    rig = SimRig(generate_room(7001))
    try:
        core = rig.new_core()
        rgb, depth, pose = rig.frame((1.63, 3.18, 0.0), 0.0, np.random.default_rng(0))
        res = core.process_frame(0.0, rgb, "rgb8", depth, rig.intr, pose)
    finally:
        rig.close()
    b = [o for o in res.observations if o.detection.class_name == "B"]
    box = next(o for o in rig.scenario.objects if o.id == "B2")
    dis = next(d for d in rig.scenario.distractors if d.id == "dB3")
    assert len(b) == 2
    err = sorted(min(np.linalg.norm(o.detection.position_m[:2] - np.asarray(xy))
                     for o in b) for xy in (box.position_m, dis.position_m))
    assert err[-1] < 0.2, err
    on_box = min(b, key=lambda o: np.linalg.norm(o.detection.position_m[:2]
                                                  - np.asarray(box.position_m)))
    assert on_box.detection.occluded_frac > 0.1  # partly behind the distractor
    assert on_box.scores is not None and on_box.scores.verified
