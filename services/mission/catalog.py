"""``eis catalog add CLASS --face front=IMG ... --mission FILE``: photos into a catalog.

Each photo is checked before anything is written: it must decode, have at least
``--min-features`` SIFT keypoints (verification matches those; a plain or blurred face cannot
be recognised), and its size must fit the others: each face's aspect ratio within
``ASPECT_TOLERANCE`` of the box face's (``size_m``; front/back are y x z, left/right x x z,
top/bottom x x y, as the perception core's faces) and the class's photos of a similar
resolution (pixels per metre within a factor ``SCALE_TOLERANCE``). The photos are copied to
``<mission folder>/catalog/<CLASS>/<face>.<ext>`` and the mission file's ``[catalog.CLASS]``
is created or updated (comments kept: tomlkit), then the whole file is validated. A new mission
file is created if ``--mission`` does not exist. Errors are one line, exit code 2.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from pathlib import Path
from typing import Any, NoReturn

import tomlkit

from services.mission.load import (
    IMAGE_SUFFIXES,
    MissionError,
    load_mission,
    parse_mission,
    read_image,
    relative_path,
)
from services.mission.types import FACE_NAMES

MIN_FEATURES = 100  # SIFT keypoints per photo (the paper catalog's faces have ~400-700)
ASPECT_TOLERANCE = 0.25  # |photo w/h / face w/h - 1|
SCALE_TOLERANCE = 2.0  # max / min pixels per metre among a class's photos
# the two box axes (x, y, z = 0, 1, 2) a face's image spans, width then height
FACE_AXES = {"front": (1, 2), "back": (1, 2), "left": (0, 2), "right": (0, 2),
             "top": (0, 1), "bottom": (0, 1)}
NEW_MISSION_HEADER = ("The mission: what the robot is told (format: services/mission/README.md)."
                      "\nWritten by `eis catalog add`; add [room], [robot], [planner] as needed.")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def sift_features(image_rgb: Any) -> int:
    """Number of SIFT keypoints of an image (as the verifier computes them)."""
    import cv2

    gray = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY)
    return len(cv2.SIFT_create().detect(gray, None))


def photo_problems(faces: dict[str, Path], size_m: tuple[float, float, float],
                   min_features: int) -> list[str]:
    """What is wrong with a class's photos (empty: fine)."""
    problems, scales = [], {}
    for face, path in faces.items():
        img = read_image(path)
        h, w = img.shape[:2]
        n = sift_features(img)
        if n < min_features:
            problems.append(f"{face}={path}: {n} SIFT features, at least {min_features} needed "
                            "(a photo of a plain or blurred face cannot be verified)")
        a, b = FACE_AXES[face]
        want = size_m[a] / size_m[b]
        if abs((w / h) / want - 1.0) > ASPECT_TOLERANCE:
            problems.append(f"{face}={path}: {w}x{h} px (aspect {w / h:.2f}) does not fit the "
                            f"{face} face, {size_m[a]:g} x {size_m[b]:g} m (aspect {want:.2f})")
        scales[face] = math.sqrt(w * h / (size_m[a] * size_m[b]))
    if scales and max(scales.values()) > SCALE_TOLERANCE * min(scales.values()):
        lo, hi = min(scales, key=scales.get), max(scales, key=scales.get)  # type: ignore[arg-type]
        problems.append(f"sizes inconsistent: {hi} has {scales[hi]:.0f} px/m, {lo} "
                        f"{scales[lo]:.0f} px/m (more than x{SCALE_TOLERANCE:g} apart)")
    return problems


def _face_arg(text: str) -> tuple[str, Path]:
    face, sep, path = text.partition("=")
    if not sep or face not in FACE_NAMES or not path:
        raise argparse.ArgumentTypeError(
            f"expected FACE=IMAGE with FACE one of {', '.join(FACE_NAMES)}, got {text!r}")
    return face, Path(path)


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The flags of ``eis catalog add``."""
    p = _Parser(prog="eis catalog", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    add = sub.add_parser("add", help="add (or replace) a class's reference photos")
    add.add_argument("class_name", metavar="CLASS", help="the object class (e.g. mug)")
    add.add_argument("--mission", type=Path, required=True, help="mission file to update")
    add.add_argument("--face", type=_face_arg, action="append", default=[], required=True,
                     metavar="FACE=IMAGE", help=f"a photo of one face ({', '.join(FACE_NAMES)})")
    add.add_argument("--size-m", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                     help="box size in metres (x = front-back depth, y = width, z = height)")
    add.add_argument("--value", type=float, default=None, help="value of one object")
    add.add_argument("--expected", type=float, default=None,
                     help="expected number of such objects in the room")
    add.add_argument("--min-features", type=int, default=MIN_FEATURES,
                     help=f"SIFT keypoints each photo needs (default {MIN_FEATURES})")
    return p.parse_args(argv)


def add_class(args: argparse.Namespace) -> str:
    """Check the photos, copy them, update the mission file; returns a summary line."""
    mission_path: Path = args.mission
    doc = tomlkit.parse(mission_path.read_text(encoding="utf-8")) if mission_path.exists() \
        else tomlkit.document()
    if not mission_path.exists():
        for line in NEW_MISSION_HEADER.splitlines():
            doc.add(tomlkit.comment(line))
    catalog = doc.setdefault("catalog", tomlkit.table(is_super_table=True))
    name = args.class_name
    entry = catalog.get(name)
    new = entry is None
    if new:
        missing = [flag for flag, v in (("--size-m", args.size_m), ("--value", args.value),
                                        ("--expected", args.expected)) if v is None]
        if missing:
            raise MissionError(f"catalog.{name}: a new class needs {', '.join(missing)}")
        entry = tomlkit.table()
    for key, value in (("value", args.value), ("expected_number", args.expected)):
        if value is not None:
            entry[key] = float(value)
    if args.size_m is not None:
        entry["size_m"] = [float(v) for v in args.size_m]
    folder = mission_path.parent / "catalog" / name
    current = _current_faces(entry, mission_path.parent)
    photos = dict(current)
    for face, path in args.face:
        if path.suffix.lower() not in IMAGE_SUFFIXES:
            raise MissionError(f"--face {face}: {path}: not a .png or .jpg file")
        read_image(path)  # decodes, or one line naming the file
        photos[face] = path
    size = tuple(float(v) for v in entry.get("size_m", ()))
    if len(size) != 3 or min(size) <= 0:
        raise MissionError(f"catalog.{name}.size_m: expected three positive sizes")
    problems = photo_problems(photos, size, args.min_features)  # type: ignore[arg-type]
    if problems:
        raise MissionError(f"catalog.{name}: {problems[0]}")
    folder.mkdir(parents=True, exist_ok=True)
    for face, path in args.face:
        for old in folder.glob(f"{face}.*"):
            if old.resolve() != path.resolve():
                old.unlink()
        target = folder / f"{face}{path.suffix.lower()}"
        if path.resolve() != target.resolve():
            shutil.copyfile(path, target)
    if isinstance(entry.get("faces"), dict) and not new:
        for face, _ in args.face:
            entry["faces"][face] = relative_path(folder / f"{face}{_suffix(args, face)}",
                                                 mission_path.parent)
    else:
        entry["faces"] = relative_path(folder, mission_path.parent)
    if new:
        catalog[name] = entry
    text = tomlkit.dumps(doc)
    parse_mission(tomlkit.parse(text).unwrap(), source=str(mission_path),
                  base_dir=mission_path.parent)  # the whole file, before it is written
    mission_path.parent.mkdir(parents=True, exist_ok=True)
    mission_path.write_text(text, encoding="utf-8")
    faces = sorted(load_mission(mission_path).catalog[name].faces, key=FACE_NAMES.index)
    return (f"catalog: {'added' if new else 'updated'} class {name} in {mission_path}: faces "
            f"{', '.join(faces)} (in {folder}); size {' x '.join(f'{v:g}' for v in size)} m")


def _suffix(args: argparse.Namespace, face: str) -> str:
    return next(p.suffix.lower() for f, p in args.face if f == face)


def _current_faces(entry: Any, base: Path) -> dict[str, Path]:
    """The faces an existing entry already has (folder or table form)."""
    faces = entry.get("faces")
    if isinstance(faces, str):
        d = base / faces
        return {f: q for f in FACE_NAMES for q in sorted(d.glob(f"{f}.*"))
                if q.suffix.lower() in IMAGE_SUFFIXES}
    if isinstance(faces, dict):
        return {f: base / str(v) for f, v in faces.items() if f in FACE_NAMES}
    return {}


def set_appearance_model(mission_path: Path, model_path: Path) -> None:
    """Point the mission file's ``appearance_model`` at ``model_path`` (comments kept)."""
    doc = tomlkit.parse(mission_path.read_text(encoding="utf-8"))
    doc["appearance_model"] = relative_path(model_path.resolve(), mission_path.parent.resolve())
    mission_path.write_text(tomlkit.dumps(doc), encoding="utf-8")


def main(argv: list[str]) -> int:
    """Entry point of ``eis catalog``; bad input is one line and exit code 2."""
    args = parse_args(argv)
    try:
        print(add_class(args))
    except MissionError as exc:
        print(f"eis catalog: {exc}", file=sys.stderr)
        return 2
    return 0
