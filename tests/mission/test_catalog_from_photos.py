"""A catalog from photos, end to end: ``eis catalog add`` with image files (the committed
photo-like JPEGs of ``tests/data/catalog_photos``, made once by
``tests/data/make_catalog_photos.py``), ``eis calibrate --mission`` (the simulator renders the
photos on boxes), then a simulated mission in a room with that object: it is verified."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from services.mission.load import load_mission

PHOTOS = Path(__file__).resolve().parents[1] / "data" / "catalog_photos"
FACES = ("front", "back", "left", "right", "top")  # it stands on a table: no bottom photo

MISSION_TAIL = """
[room]
outline_m = [[0.0, 0.0], [5.0, 0.0], [5.0, 4.0], [0.0, 4.0]]

[robot]
start_m = [0.5, 2.0]
v_robot_m_s = 0.4
yaw_rate_rad_s = 0.8
capture_s = 0.5

[sensors.camera]
rate_walking_hz = 0.5

[planner]
t_verify_s = 1.0
t_map_s = 2.0
k_area = 5.0
max_recognisable_range_m = 2.0
"""

ROOM = """
name = "photo_room"
description = "5 x 4 m, a mug (a catalog from photos) on a table in the far corner"
seed = 3
mission = "mission.toml"

[room]
outline_m = [[0.0, 0.0], [5.0, 0.0], [5.0, 4.0], [0.0, 4.0]]
door = { center_m = [0.0, 2.0], width_m = 1.0 }

[[furniture]]
kind = "table"
center_m = [3.6, 3.1]
size_m = [0.6, 0.6, 0.7]

[[objects]]
id = "mug"
class = "mug"
position_m = [3.6, 3.1]
z_m = 0.7
yaw_rad = 3.0
"""


def eis(*args: str, timeout_s: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "services.cli", *args], capture_output=True,
                          text=True, timeout=timeout_s)


def add(mission: Path, name: str, *extra: str, faces: dict[str, Path] | None = None):
    faces = faces or {f: PHOTOS / name / f"{f}.jpg" for f in FACES}
    return eis("catalog", "add", name, "--mission", str(mission),
               *[a for f, p in faces.items() for a in ("--face", f"{f}={p}")], *extra)


def test_catalog_add_checks_the_photos(tmp_path: Path) -> None:
    mission = tmp_path / "mission.toml"
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((192, 154, 3), 90, np.uint8))
    tin = ("--size-m", "0.36", "0.24", "0.3", "--value", "20", "--expected", "1")
    bad = add(mission, "tin", *tin, faces={"front": blank})
    assert bad.returncode == 2 and "SIFT features" in bad.stderr and str(blank) in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not mission.exists()
    wrong = add(mission, "tin", *tin, faces={"left": PHOTOS / "tin" / "front.jpg"})  # 154x192
    assert wrong.returncode == 2 and "does not fit the left face" in wrong.stderr
    missing = add(mission, "tin", "--value", "20", "--expected", "1")
    assert missing.returncode == 2 and "--size-m" in missing.stderr
    ok = add(mission, "tin", *tin)
    assert ok.returncode == 0, ok.stderr
    m = load_mission(mission)
    assert sorted(m.catalog["tin"].faces) == sorted(FACES)
    assert all(p.parent == tmp_path / "catalog" / "tin" for p in m.catalog["tin"].faces.values())
    assert m.catalog["tin"].size_m == (0.36, 0.24, 0.3)
    # a second class keeps the first, and the comments of the file
    mission.write_text(mission.read_text() + "# my note\n")
    assert add(mission, "mug", "--size-m", "0.3", "0.3", "0.4", "--value", "80",
               "--expected", "1").returncode == 0
    assert set(load_mission(mission).catalog) == {"tin", "mug"}
    assert "# my note" in mission.read_text()


@pytest.mark.slow  # CI's 20-minute budget: run with -m slow
def test_photos_calibrated_and_verified_in_the_simulator(tmp_path: Path) -> None:
    mission = tmp_path / "mission.toml"
    out = add(mission, "mug", "--size-m", "0.3", "0.3", "0.4", "--value", "80",
              "--expected", "1")
    assert out.returncode == 0, out.stderr
    mission.write_text(mission.read_text() + MISSION_TAIL)
    # the shipped model knows only the paper's classes: a mission needs its own
    check = eis("mission", "check", str(mission))
    assert check.returncode == 2 and "no model for class 'mug'" in check.stderr
    cal = eis("calibrate", "--mission", str(mission), "--quick")
    assert cal.returncode == 0, cal.stderr[-2000:]
    m = load_mission(mission)
    assert m.appearance_model == (tmp_path / "appearance_model.json").resolve()
    assert eis("mission", "check", str(mission)).returncode == 0
    (tmp_path / "room.toml").write_text(ROOM)
    run = tmp_path / "run"
    up = eis("up", "--scenario", str(tmp_path / "room.toml"), "--port", "0", "--quiet",
             "--out", str(run), timeout_s=900)
    assert up.returncode == 0, up.stdout[-2000:] + up.stderr[-2000:]
    summary = json.loads((run / "summary.json").read_text())
    verified = summary["verified"]
    assert [v["class"] for v in verified] == ["mug"], summary
    assert np.hypot(verified[0]["position_m"][0] - 3.6, verified[0]["position_m"][1] - 3.1) < 0.3
