"""Deterministic procedural textures for the target objects and distractors.

Each (class, face) gets its own rich, high-contrast pattern in the class's dominant colour:
multi-octave "camouflage" blobs (smooth Gaussian noise quantised into six shades of the class
colour, with black and white specks at the extremes), so that

* a colour histogram of the face is dominated by the class hue (candidate detection: ~94% of
  the pixels lie within 12 deg of the class hue at S>=60, V>=40), and
* SIFT finds hundreds of distinctive keypoints (~380-700 at 256 px) that match only the same
  face (verification: wrong-face homography-RANSAC inliers max 6 among all 36 faces of A, B,
  C and their distractors, ratio test 0.75, 5 px).

Generic primitives (circles, dots, straight-stroke glyphs, drawn text) were tried and dropped:
identical shapes on different faces raised wrong-face inliers to a max of 28.

These are the paper catalog's photos: :func:`write_catalog` writes them as image files
(`sim/scenarios/catalog/paper/`, ``python -m sim.textures DIR``); missions name those files,
perception builds its SIFT references and colour models from them and the simulator pastes
them on the boxes. Distractors wear :func:`face_texture` with a ``texture_seed``.

Face order (index 0..5): ``+x, -x, +y, -y, +z, -z`` of the object's own frame. A side face
(0..3) is drawn as seen from outside the box, looking at the face, with image up = +z. The top
face (+z) is seen from above with image up = +y; the bottom (-z) from below with image up = +y.

Pure numpy/OpenCV, no global RNG: every pattern comes from a Generator seeded by a stable
CRC32 of ``(class_name, face_index, texture_seed)``.
"""

from __future__ import annotations

import zlib
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

#: Dominant RGB colour per class, well separated in hue (A red, B blue, C yellow-green, ...).
CLASS_COLOURS: dict[str, tuple[int, int, int]] = {
    "A": (215, 25, 30),  # red, hue ~0 deg
    "B": (25, 70, 215),  # blue, hue ~225 deg
    "C": (140, 200, 15),  # yellow-green, hue ~80 deg
    "D": (0, 190, 95),  # green, hue ~150 deg
    "E": (170, 20, 200),  # violet, hue ~290 deg
}

#: Face names in index order.
FACE_NAMES: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")

_N_FACES = 6


def _face_rng(class_name: str, face_index: int, texture_seed: int | None) -> np.random.Generator:
    """A Generator that depends only on (class, face, texture seed), stable across runs."""
    key = f"{class_name}|{face_index}|{'ref' if texture_seed is None else int(texture_seed)}"
    return np.random.default_rng(zlib.crc32(key.encode("utf-8")))


def _check_args(class_name: str, face_index: int, size_px: int) -> None:
    """Raise ValueError on an unknown class, a face index outside 0..5 or a tiny size."""
    if class_name not in CLASS_COLOURS:
        raise ValueError(f"unknown class {class_name!r}; known: {sorted(CLASS_COLOURS)}")
    if not isinstance(face_index, (int, np.integer)) or not 0 <= int(face_index) < _N_FACES:
        raise ValueError(f"face_index must be an int in 0..5, got {face_index!r}")
    if not isinstance(size_px, (int, np.integer)) or int(size_px) < 32:
        raise ValueError(f"size_px must be an int >= 32, got {size_px!r}")


_SHADE_FACTORS = ((0.30, 0.0), (0.50, 0.0), (0.75, 0.0), (1.0, 0.0), (0.75, 64.0), (0.50, 127.0))
"""Six shades of the class colour as (gain, white offset): same hue, different value/saturation."""

_OCTAVES = ((24.0, 1.0), (10.0, 0.6), (4.0, 0.35))
"""(Gaussian sigma on the 512 px canvas, weight) of the noise octaves: blobs from ~5 to ~50 px."""


def _noise_field(rng: np.random.Generator, n_px: int) -> np.ndarray:
    """Multi-octave smooth Gaussian noise, unit standard deviation.

    Coarse octaves are drawn on a smaller grid (sigma ~3 px there) and upsampled bicubically:
    the same look as blurring at full size, ~20x cheaper.
    """
    field = np.zeros((n_px, n_px), np.float32)
    for sigma, weight in _OCTAVES:
        factor = int(max(1, 2 ** np.floor(np.log2(sigma / 3.0))))
        small = n_px // factor
        layer = rng.standard_normal((small, small), dtype=np.float32)
        layer = cv2.GaussianBlur(layer, (0, 0), sigma / factor, borderType=cv2.BORDER_REFLECT)
        if factor > 1:
            layer = cv2.resize(layer, (n_px, n_px), interpolation=cv2.INTER_CUBIC)
        field += weight * layer / layer.std()
    return field / field.std()


def face_texture(
    class_name: str, face_index: int, size_px: int = 256, *, texture_seed: int | None = None,
    colour: tuple[int, int, int] | None = None,
) -> np.ndarray:
    """The texture of one face of a class's box, HxWx3 uint8 RGB, deterministic.

    ``texture_seed=None`` gives the class's reference texture (the paper catalog's images,
    ``write_catalog``); any integer gives a distractor texture: same dominant colour,
    unrelated pattern. ``colour`` (RGB) is the dominant colour of a class that has none in
    ``CLASS_COLOURS`` (a catalog from photos: :func:`class_colour`). Returns a fresh
    (writable) copy of a cached image.
    """
    if colour is None:
        _check_args(class_name, face_index, size_px)
    else:
        _check_args("A", face_index, size_px)
    seed = None if texture_seed is None else int(texture_seed)
    rgb = tuple(int(c) for c in (colour or CLASS_COLOURS[class_name]))
    return _face_texture_cached(class_name, int(face_index), int(size_px), seed, rgb).copy()


@lru_cache(maxsize=256)
def _face_texture_cached(
    class_name: str, face_index: int, size_px: int, texture_seed: int | None,
    colour: tuple[int, int, int],
) -> np.ndarray:
    rng = _face_rng(class_name, face_index, texture_seed)
    base = np.array(colour, dtype=float)
    # drawn on a fixed 512 px canvas so that every size_px shows the same picture
    canvas = 512
    field = _noise_field(rng, canvas)
    shades = np.array([base * gain + offset for gain, offset in _SHADE_FACTORS])
    level = np.clip(np.floor((field + 2.0) / 4.0 * len(shades)), 0, len(shades) - 1)
    img = shades[level.astype(int)]
    img[field > 2.0] = 250.0  # white and black specks: strong contrast, no hue
    img[field < -2.0] = 10.0
    img = np.clip(np.round(img), 0, 255).astype(np.uint8)
    size = size_px
    interp = cv2.INTER_AREA if size < canvas else cv2.INTER_CUBIC
    out = np.ascontiguousarray(cv2.resize(img, (size, size), interpolation=interp))
    out.flags.writeable = False
    return out


def face_textures(
    class_name: str, size_px: int = 256, *, texture_seed: int | None = None,
    colour: tuple[int, int, int] | None = None,
) -> list[np.ndarray]:
    """The six face textures of a class's box in face order ``+x, -x, +y, -y, +z, -z``."""
    return [face_texture(class_name, i, size_px, texture_seed=texture_seed, colour=colour)
            for i in range(_N_FACES)]


def class_colour(class_name: str, references: list[np.ndarray]) -> tuple[int, int, int]:
    """A class's dominant colour (what its distractors wear): ``CLASS_COLOURS`` for the
    paper's classes, else the median colour of the saturated pixels (S >= 60, V >= 40) of
    its reference images."""
    if class_name in CLASS_COLOURS:
        return CLASS_COLOURS[class_name]
    pixels = []
    for img in references:
        hsv = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2HSV)
        pixels.append(img[(hsv[..., 1] >= 60) & (hsv[..., 2] >= 40)])
    px = np.concatenate(pixels) if pixels else np.zeros((0, 3), np.uint8)
    if len(px) == 0:
        return (128, 128, 128)
    med = np.median(px, axis=0)
    return (int(med[0]), int(med[1]), int(med[2]))


#: The paper's catalog: reference images of classes A, B, C (``write_catalog``).
PAPER_CATALOG_CLASSES: tuple[str, ...] = ("A", "B", "C")
#: Face file names in face order (the mission's face names, ``services.mission.types``).
CATALOG_FACE_FILES: tuple[str, ...] = ("front", "back", "left", "right", "top", "bottom")


def write_catalog(directory: str | Path, classes: tuple[str, ...] = PAPER_CATALOG_CLASSES,
                  size_px: int = 256) -> list[Path]:
    """Write the reference textures as image files ``DIR/<class>/<face>.png`` (8-bit palette
    PNGs: each face has fewer than 256 colours, so the files are exact and ~15 KB). These
    are the paper catalog's photos: the missions name them, perception matches them and the
    simulator pastes them on the boxes."""
    from PIL import Image

    out = []
    for name in classes:
        for face, img in zip(CATALOG_FACE_FILES, face_textures(name, size_px), strict=True):
            colours, index = np.unique(img.reshape(-1, 3), axis=0, return_inverse=True)
            if len(colours) > 256:
                raise ValueError(f"{name}/{face}: {len(colours)} colours, no palette PNG")
            pal = Image.fromarray(index.reshape(img.shape[:2]).astype(np.uint8), mode="P")
            pal.putpalette(colours.astype(np.uint8).ravel().tolist())
            path = Path(directory) / name / f"{face}.png"
            path.parent.mkdir(parents=True, exist_ok=True)
            pal.save(path, format="PNG", optimize=True)
            out.append(path)
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m sim.textures DIR``: write the paper catalog's images into DIR."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m sim.textures DIR   (e.g. sim/scenarios/catalog/paper)",
              file=sys.stderr)
        return 2
    paths = write_catalog(args[0])
    print(f"wrote {len(paths)} images ({sum(p.stat().st_size for p in paths)} bytes) "
          f"to {args[0]}")
    return 0


def texture_atlas(faces: list[np.ndarray]) -> np.ndarray:
    """Six equally sized square faces packed as a 3x2 atlas (row 0: faces 0-2, row 1: 3-5)."""
    if len(faces) != _N_FACES:
        raise ValueError(f"need 6 faces, got {len(faces)}")
    size = faces[0].shape[0]
    if any(f.shape != (size, size, 3) for f in faces):
        raise ValueError("faces must all be square HxWx3 of the same size")
    top = np.concatenate(faces[0:3], axis=1)
    bottom = np.concatenate(faces[3:6], axis=1)
    return np.concatenate([top, bottom], axis=0)


def dominant_fraction(
    img_rgb: np.ndarray, rgb: tuple[int, int, int], tol_deg: float = 12.0
) -> float:
    """Fraction of pixels whose hue is within tol_deg of rgb's hue (S>=60, V>=40, OpenCV HSV)."""
    hsv = cv2.cvtColor(np.ascontiguousarray(img_rgb), cv2.COLOR_RGB2HSV)
    ref = cv2.cvtColor(np.uint8([[rgb]]), cv2.COLOR_RGB2HSV)[0, 0]
    dh = np.abs(hsv[..., 0].astype(int) - int(ref[0]))
    dh = np.minimum(dh, 180 - dh) * 2.0  # OpenCV hue is degrees / 2
    mask = (dh <= tol_deg) & (hsv[..., 1] >= 60) & (hsv[..., 2] >= 40)
    return float(mask.mean())


if __name__ == "__main__":
    raise SystemExit(main())
