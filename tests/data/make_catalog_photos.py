"""Made once: the photo-like face images of tests/data/catalog_photos/ (committed files).

    python tests/data/make_catalog_photos.py

Two objects that are not the paper's: ``mug`` (violet, 0.3 x 0.3 x 0.4 m: x depth, y width,
z height) and ``tin`` (teal, 0.36 x 0.24 x 0.3 m), each photographed on five faces (no bottom:
it stands on a table). Each photo is JPEG like a camera's, sized to its face's aspect ratio
at ~640 px/m, and drawn unlike ``sim.textures``: overlapping ellipses and bars of varying
hue, saturation and brightness around the class hue over a shaded gradient, then blurred a
little and JPEG-compressed. The tests read them as plain files (``eis catalog add``).
"""

from __future__ import annotations

import zlib
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent / "catalog_photos"
PX_PER_M = 640.0
OBJECTS = {  # name -> (hue in OpenCV units 0..180, size x, y, z in m)
    "mug": (140, (0.3, 0.3, 0.4)),
    "tin": (88, (0.36, 0.24, 0.3)),
}
FACES = {"front": (1, 2), "back": (1, 2), "left": (0, 2), "right": (0, 2), "top": (0, 1)}


def photo(name: str, face: str, hue: int, w: int, h: int) -> np.ndarray:
    """One face's photo, BGR uint8."""
    rng = np.random.default_rng(zlib.crc32(f"{name}/{face}".encode()))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    hsv = np.zeros((h, w, 3), np.float32)
    hsv[..., 0] = hue
    hsv[..., 1] = 170 + 40 * np.sin(xx / w * 3.1 + rng.uniform(0, 6))
    hsv[..., 2] = 150 + 50 * np.cos(yy / h * 2.3 + rng.uniform(0, 6))
    img = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2BGR)
    for _ in range(int(w * h / 180)):
        colour_hsv = np.uint8([[[int(np.clip(hue + rng.normal(0, 6), 0, 179)),
                                 int(rng.uniform(90, 255)), int(rng.uniform(20, 255))]]])
        colour = tuple(int(c) for c in cv2.cvtColor(colour_hsv, cv2.COLOR_HSV2BGR)[0, 0])
        cx, cy = int(rng.uniform(0, w)), int(rng.uniform(0, h))
        if rng.random() < 0.7:
            axes = (int(rng.uniform(2, 14)), int(rng.uniform(2, 9)))
            cv2.ellipse(img, (cx, cy), axes, float(rng.uniform(0, 180)), 0, 360, colour, -1,
                        cv2.LINE_AA)
        else:
            dx, dy = rng.uniform(-18, 18, 2).astype(int)
            cv2.line(img, (cx, cy), (cx + int(dx), cy + int(dy)), colour,
                     int(rng.integers(1, 4)), cv2.LINE_AA)
    return cv2.GaussianBlur(img, (0, 0), 0.7)


def main() -> None:
    for name, (hue, size) in OBJECTS.items():
        for face, (a, b) in FACES.items():
            w, h = int(round(size[a] * PX_PER_M)), int(round(size[b] * PX_PER_M))
            path = HERE / name / f"{face}.jpg"
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), photo(name, face, hue, w, h), [cv2.IMWRITE_JPEG_QUALITY, 88])
            print(path, w, h, path.stat().st_size)


if __name__ == "__main__":
    main()
