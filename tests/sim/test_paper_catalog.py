"""The paper catalog's committed images are exactly the reference textures (the simulator and
perception used to make them in code: runs stay bit for bit what they were), and the boxes
wear the catalog's images."""

from __future__ import annotations

import numpy as np

from services.mission.load import SCENARIO_DIR, class_faces, load_mission, read_image
from sim.textures import CATALOG_FACE_FILES, PAPER_CATALOG_CLASSES, class_colour, face_textures

CATALOG = SCENARIO_DIR / "catalog" / "paper"


def test_committed_images_equal_the_generated_textures() -> None:
    for name in PAPER_CATALOG_CLASSES:
        for face, texture in zip(CATALOG_FACE_FILES, face_textures(name), strict=True):
            assert np.array_equal(read_image(CATALOG / name / f"{face}.png"), texture), \
                f"{name}/{face}: run `python -m sim.textures sim/scenarios/catalog/paper`"


def test_missions_name_the_catalog_in_face_order() -> None:
    m = load_mission("paper_fig10")
    for name, entry in m.catalog.items():
        assert list(entry.faces) == list(CATALOG_FACE_FILES)
        faces = class_faces(entry)
        assert all(np.array_equal(a, b) for a, b in zip(faces, face_textures(name), strict=True))


def test_a_photo_class_gets_its_photos_colour_for_distractors() -> None:
    red = np.zeros((32, 32, 3), np.uint8)
    red[..., 0] = 200
    assert class_colour("mug", [red]) == (200, 0, 0)
    assert class_colour("A", [red]) == (215, 25, 30)  # the paper's classes keep theirs
