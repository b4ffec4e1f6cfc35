"""Deterministic procedural textures for the target objects and distractors.

Each (class, face) gets its own rich, high-contrast pattern on the class's dominant colour:
blobs, polygons, rings and rows of made-up glyphs (random strokes, no shared font), so that

* a colour histogram of the face is dominated by the class hue (candidate detection), and
* SIFT finds hundreds of distinctive keypoints that match only the same face (verification).

The images are also the robot's reference images: perception builds its SIFT references and
colour models from :func:`face_texture`, the simulator pastes the same images on the boxes.

Face order (index 0..5): ``+x, -x, +y, -y, +z, -z`` of the object's own frame. A side face
(0..3) is drawn as seen from outside the box, looking at the face, with image up = +z. The top
face (+z) is seen from above with image up = +y; the bottom (-z) from below with image up = +y.

Pure numpy/OpenCV, no global RNG: every pattern comes from a Generator seeded by a stable
CRC32 of ``(class_name, face_index, texture_seed)``.
"""

from __future__ import annotations

import zlib

import cv2
import numpy as np

#: Dominant RGB colour per class, well separated in hue (A red, B blue, C yellow-green, ...).
CLASS_COLOURS: dict[str, tuple[int, int, int]] = {
    "A": (215, 25, 30),  # red, hue ~0 deg
    "B": (25, 70, 215),  # blue, hue ~225 deg
    "C": (140, 200, 15),  # yellow-green, hue ~80 deg
    "D": (0, 180, 180),  # cyan, hue ~180 deg
    "E": (190, 20, 190),  # magenta, hue ~300 deg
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


def _palette(rgb: tuple[int, int, int]) -> dict[str, tuple[int, int, int]]:
    """Shades of the class colour (same hue) plus black and white, as BGR for OpenCV."""
    base = np.array(rgb, dtype=float)
    dark = base * 0.42
    deep = base * 0.68
    light = base * 0.55 + 255.0 * 0.45

    def bgr(c: np.ndarray) -> tuple[int, int, int]:
        c = np.clip(np.round(c), 0, 255).astype(int)
        return int(c[2]), int(c[1]), int(c[0])

    return {
        "base": bgr(base),
        "dark": bgr(dark),
        "deep": bgr(deep),
        "light": bgr(light),
        "black": (10, 10, 10),
        "white": (250, 250, 250),
    }


def _glyph_alphabet(rng: np.random.Generator, n_glyphs: int) -> list[list[np.ndarray]]:
    """Made-up glyphs: each 2-4 strokes between points of a 4x5 grid (unit box coords)."""
    grid = np.array([(x / 3.0, y / 4.0) for x in range(4) for y in range(5)])
    glyphs = []
    for _ in range(n_glyphs):
        strokes = []
        for _ in range(int(rng.integers(2, 5))):
            n_pts = int(rng.integers(2, 4))
            strokes.append(grid[rng.choice(len(grid), size=n_pts, replace=False)])
        glyphs.append(strokes)
    return glyphs


def _draw_glyph_rows(img: np.ndarray, rng: np.random.Generator, pal: dict, scale: float) -> None:
    """Rows of glyph 'words' in black or white on a shaded band: text-like, no font."""
    size = img.shape[0]
    alphabet = _glyph_alphabet(rng, 12)
    n_rows = int(rng.integers(2, 4))
    for _ in range(n_rows):
        h = int(rng.uniform(0.07, 0.11) * size)
        w = int(h * 0.65)
        y0 = int(rng.uniform(0.05, 0.9) * size - h)
        x = int(rng.uniform(0.02, 0.25) * size)
        x_end = int(rng.uniform(0.6, 0.98) * size)
        band = pal["dark"] if rng.random() < 0.5 else pal["light"]
        ink = pal["white"] if band == pal["dark"] else pal["black"]
        cv2.rectangle(img, (x - 3, y0 - 3), (x_end + 3, y0 + h + 3), band, -1)
        thick = max(1, int(round(2 * scale)))
        while x + w < x_end:
            for stroke in alphabet[int(rng.integers(len(alphabet)))]:
                pts = np.round(stroke * [w, h] + [x, y0]).astype(np.int32)
                cv2.polylines(img, [pts], False, ink, thick, cv2.LINE_AA)
            x += w + max(2, int(0.25 * w))
            if rng.random() < 0.18:
                x += w  # a word gap


def _draw_shapes(img: np.ndarray, rng: np.random.Generator, pal: dict, scale: float) -> None:
    """Blobs, polygons, rings and bars in shades of the class colour with black/white accents."""
    size = img.shape[0]
    shade_keys = ["dark", "deep", "light", "dark", "deep", "light", "black", "white"]
    n_shapes = int(rng.integers(45, 65))
    for _ in range(n_shapes):
        colour = pal[shade_keys[int(rng.integers(len(shade_keys)))]]
        kind = int(rng.integers(5))
        cx, cy = (int(v) for v in rng.uniform(0, size, 2))
        r = int(rng.uniform(0.02, 0.09) * size)
        if kind == 0:
            cv2.circle(img, (cx, cy), max(2, r), colour, -1, cv2.LINE_AA)
        elif kind == 1:
            axes = (max(2, r), max(2, int(r * rng.uniform(0.3, 0.9))))
            cv2.ellipse(img, (cx, cy), axes, float(rng.uniform(0, 180)), 0, 360, colour, -1,
                        cv2.LINE_AA)
        elif kind == 2:
            n = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, n))
            rad = r * rng.uniform(0.5, 1.4, n)
            pts = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], axis=1)
            cv2.fillPoly(img, [np.round(pts).astype(np.int32)], colour, cv2.LINE_AA)
        elif kind == 3:
            thick = max(2, int(r * 0.3))
            cv2.circle(img, (cx, cy), max(3, r), colour, thick, cv2.LINE_AA)
        else:
            w, h = int(r * rng.uniform(0.8, 2.5)), int(r * rng.uniform(0.2, 0.6))
            box = cv2.boxPoints(((cx, cy), (max(2, w), max(2, h)), float(rng.uniform(0, 180))))
            cv2.fillPoly(img, [np.round(box).astype(np.int32)], colour, cv2.LINE_AA)
    # small high-contrast dots (corner-like SIFT features) scattered over the face
    for _ in range(int(rng.integers(30, 50))):
        cx, cy = (int(v) for v in rng.uniform(0, size, 2))
        colour = pal["black"] if rng.random() < 0.5 else pal["white"]
        cv2.circle(img, (cx, cy), max(1, int(round(2.5 * scale))), colour, -1, cv2.LINE_AA)


def face_texture(
    class_name: str, face_index: int, size_px: int = 256, *, texture_seed: int | None = None
) -> np.ndarray:
    """The texture of one face of a class's box, HxWx3 uint8 RGB, deterministic.

    ``texture_seed=None`` gives the class's reference texture (the real target object); any
    integer gives a distractor texture: same dominant colour, unrelated pattern.
    """
    _check_args(class_name, face_index, size_px)
    size = int(size_px)
    rng = _face_rng(class_name, int(face_index), texture_seed)
    pal = _palette(CLASS_COLOURS[class_name])
    # draw at a fixed 512 px canvas so every size_px shows the same picture, then resample
    canvas = 512
    scale = canvas / 256.0
    img = np.empty((canvas, canvas, 3), np.uint8)
    img[:] = pal["base"]
    _draw_shapes(img, rng, pal, scale)
    _draw_glyph_rows(img, rng, pal, scale)
    interp = cv2.INTER_AREA if size < canvas else cv2.INTER_CUBIC
    img = cv2.resize(img, (size, size), interpolation=interp)
    return np.ascontiguousarray(img[:, :, ::-1])  # BGR -> RGB


def face_textures(
    class_name: str, size_px: int = 256, *, texture_seed: int | None = None
) -> list[np.ndarray]:
    """The six face textures of a class's box in face order ``+x, -x, +y, -y, +z, -z``."""
    return [
        face_texture(class_name, i, size_px, texture_seed=texture_seed) for i in range(_N_FACES)
    ]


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


def dominant_fraction(img_rgb: np.ndarray, rgb: tuple[int, int, int], tol_deg: float = 12.0) -> float:
    """Fraction of pixels whose hue is within tol_deg of rgb's hue (S>=60, V>=40, OpenCV HSV)."""
    hsv = cv2.cvtColor(np.ascontiguousarray(img_rgb), cv2.COLOR_RGB2HSV)
    ref = cv2.cvtColor(np.uint8([[rgb]]), cv2.COLOR_RGB2HSV)[0, 0]
    dh = np.abs(hsv[..., 0].astype(int) - int(ref[0]))
    dh = np.minimum(dh, 180 - dh) * 2.0  # OpenCV hue is degrees / 2
    mask = (dh <= tol_deg) & (hsv[..., 1] >= 60) & (hsv[..., 2] >= 40)
    return float(mask.mean())
