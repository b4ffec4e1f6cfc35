"""``eis calibrate``: build the appearance model from the simulator (paper Sec. III-A).

Every class of a mission's catalog is rendered as a box wearing its reference images (the
photos of its faces) by the head camera (``sim.sensors.HeadCamera``, 640x480, TinyRenderer,
the mission's camera and fixed tilt) over a grid of robot-to-object distances,
azimuths around the object and table heights; every render goes through the operational
pipeline (colour detection -> ROI -> SIFT against the class's six references), and each
surface's score is recorded with its ground-truth distance, relative angle
(acos(cos yaw cos elevation)) and visible fraction. Surfaces facing away give the noise pmf;
visible ones are fitted per class (``appearance.fit_class_model``). One PyBullet client holds
one "station" (a table and a box) per class and height, 30 m apart (beyond the far plane);
the box's yaw is drawn per view (stratified grid).

Usage: ``eis calibrate [--mission FILE | --scenario NAME] [--out FILE] [--quick] [--data
FILE.npz] [--from-data FILE.npz] [--seed N]``. With ``--mission`` the model is written beside
the mission file (``appearance_model.json``, or ``--out``) and the mission's
``appearance_model`` key is set to it; ``--scenario`` (default ``paper_fig10``) rebuilds the
shipped model from that scenario's mission. The full grid (2016 views for three classes)
takes ~4-5 min on 2 cores; ``--from-data`` refits saved measurements (~30 s). Grid and fit:
``models/README.md``.
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from services.perception.core.appearance import (
    DEFAULT_MODEL_PATH,
    FORMAT_VERSION,
    AppearanceModel,
    fit_class_model,
    fit_noise_pmf,
)
from services.perception.core.boxgeom import face_view_geometry, face_visible_fraction
from services.perception.core.camera import CameraPose, Intrinsics
from services.perception.core.colour import ColourModels
from services.perception.core.detection import DetectionConfig, detect, verification_candidate
from services.perception.core.images import to_depth_m
from services.perception.core.verification import VerificationConfig, Verifier

log = logging.getLogger(__name__)

#: Default grid (robot -> object centre horizontal distance, azimuth step, table heights).
RANGES_M = (0.8, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 3.5, 4.0, 4.75, 5.5, 6.5, 7.5)
AZIMUTH_STEP_DEG = 22.5
RANGE_JITTER = 0.08  # each view's range is the grid range times U(1 - j, 1 + j)
TABLE_HEIGHTS_M = (0.45, 0.7, 0.95)
DIST_KNOTS_M = (0.6, 0.9, 1.25, 1.75, 2.5, 3.5, 5.0, 6.5, 8.0)
ANGLE_KNOTS_DEG = (0.0, 15.0, 30.0, 40.0, 47.5, 55.0, 62.5, 75.0)
STATION_SPACING_M = 30.0


@dataclass(frozen=True)
class Station:
    """One table with one box on it in the calibration world."""

    class_name: str
    table_height_m: float
    centre_m: np.ndarray  # box centre
    size_m: np.ndarray
    body_id: int


@dataclass(frozen=True)
class View:
    """One calibration render: which station, where the robot stands, the box's yaw."""

    station: int
    range_m: float
    azimuth_rad: float
    object_yaw_rad: float


def calibration_scenario(sizes_m: dict[str, Sequence[float]], heights_m: Sequence[float],
                         camera: dict | None = None):
    """A long empty room with one table + box per (class, height), 30 m apart (the boxes'
    images are the Renderer's references)."""
    from services.mission.types import CameraSpec, CatalogClass, Mission, RobotSpec, Sensors
    from sim.scenario import parse_scenario

    furniture, objects = [], []
    k = 0
    for name in sorted(sizes_m):
        for h in heights_m:
            x = STATION_SPACING_M * k
            furniture.append({"kind": "table", "center_m": [x, 0.0], "size_m": [0.6, 0.6, h]})
            objects.append({"id": f"{name}@{h:.2f}", "class": name, "position_m": [x, 0.0],
                            "z_m": h, "yaw_rad": 0.0})
            k += 1
    x_max = STATION_SPACING_M * (k - 1) + 10.0
    mission = Mission(
        "calibration",
        {n: CatalogClass(1.0, 1.0, tuple(float(v) for v in s))  # type: ignore[misc]
         for n, s in sizes_m.items()},
        robot=RobotSpec((-6.0, 6.0), 0.0, (-6.0, 6.0)),
        sensors=Sensors(camera=CameraSpec(**dict(camera or {}))))
    return parse_scenario({
        "name": "calibration",
        "seed": 0,
        "room": {"outline_m": [[-10, -10], [x_max, -10], [x_max, 10], [-10, 10]]},
        "furniture": furniture,
        "objects": objects,
    }, mission=mission)


def make_views(n_stations: int, ranges_m: Sequence[float], az_step_deg: float,
               rng: np.random.Generator) -> list[View]:
    """The stratified calibration grid: every station x range x azimuth, each view's range
    jittered by +-RANGE_JITTER and the object's yaw drawn uniformly, so relative angles
    (and the texture's alignment with the pixel grid) cover their whole range, as in use."""
    views = []
    n_az = int(round(360.0 / az_step_deg))
    for s in range(n_stations):
        for r in ranges_m:
            for j in range(n_az):
                rr = float(r) * float(rng.uniform(1 - RANGE_JITTER, 1 + RANGE_JITTER))
                views.append(View(s, rr, math.radians(j * az_step_deg),
                                  float(rng.uniform(-math.pi, math.pi))))
    return views


def random_views(n_stations: int, n: int, rng: np.random.Generator, r_min_m: float = 0.8,
                 r_max_m: float = 7.5) -> list[View]:
    """Held-out views: uniform station, range, azimuth and object yaw."""
    return [View(int(rng.integers(n_stations)), float(rng.uniform(r_min_m, r_max_m)),
                 float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(-math.pi, math.pi)))
            for _ in range(n)]


class Renderer:
    """The calibration world, its head camera and the operational detection + SIFT."""

    def __init__(self, sizes_m: dict[str, Sequence[float]], heights_m: Sequence[float],
                 references: dict[str, list[np.ndarray]], camera: dict | None = None,
                 det_cfg: DetectionConfig | None = None,
                 ver_cfg: VerificationConfig | None = None) -> None:
        from sim.sensors import HeadCamera
        from sim.world import World

        self.scenario = calibration_scenario(sizes_m, heights_m, camera)
        self.world = World(self.scenario, textures=references)
        self.camera = HeadCamera(self.scenario.sensors.camera, self.world.client)
        info = self.camera.info
        self.intr = Intrinsics(info.fx, info.fy, info.cx, info.cy, info.width_px, info.height_px)
        self.stations = [
            Station(o.class_name, o.center_m[2] - o.size_m[2] / 2, np.asarray(o.center_m, float),
                    np.asarray(o.size_m, float), o.body_id)
            for o in self.world.object_poses()
        ]
        self.det_cfg = det_cfg or DetectionConfig()
        self.colours = ColourModels.from_textures(references, self.det_cfg.colour)
        self.verifier = Verifier(references, ver_cfg)
        self.sizes_m = {k: np.asarray(v, float) for k, v in sizes_m.items()}

    def close(self) -> None:
        self.world.close()

    def measure(self, v: View, rng: np.random.Generator) -> dict:
        """Render one view and score it like the perception core does."""
        st = self.stations[v.station]
        q = p.getQuaternionFromEuler([0.0, 0.0, v.object_yaw_rad])
        p.resetBasePositionAndOrientation(st.body_id, st.centre_m.tolist(), q,
                                          physicsClientId=self.world.client)
        robot_xy = st.centre_m[:2] + v.range_m * np.array([math.cos(v.azimuth_rad),
                                                           math.sin(v.azimuth_rad)])
        heading = math.atan2(st.centre_m[1] - robot_xy[1], st.centre_m[0] - robot_xy[0])
        frame = self.camera.render((float(robot_xy[0]), float(robot_xy[1]), heading), rng=rng)
        pose = CameraPose(frame.camera_pose.rotation, frame.camera_pose.eye_m)
        depth = to_depth_m(frame.depth_m, frame.rgb.shape[:2])
        name = st.class_name
        size = self.sizes_m[name]
        push = {name: 0.25 * float(size[0] + size[1])}
        dets, _ = detect(frame.rgb, depth, self.intr, pose, self.colours, push, self.det_cfg,
                         {name: float(np.max(size))})
        dets = [d for d in dets if d.class_name == name
                and np.linalg.norm(d.position_m - st.centre_m) < 0.6]
        scores = np.zeros(6, int)
        if dets:
            best = min(dets, key=lambda d: float(np.linalg.norm(d.position_m - st.centre_m)))
            cand = verification_candidate(best, depth, self.intr, size)
            scores = self.verifier.verify(frame.rgb, name, cand).inliers
        yaw = np.array(v.object_yaw_rad)
        dist, ang = face_view_geometry(pose.t_map_m[None], st.centre_m, yaw, size)
        vis = face_visible_fraction(pose.t_map_m[None], pose.R_map_cam[None], self.intr.fx_px,
                                    self.intr.fy_px, self.intr.cx_px, self.intr.cy_px,
                                    self.intr.width_px, self.intr.height_px, st.centre_m, yaw,
                                    size)
        return {"class": name, "scores": scores, "dist_m": dist[0], "angle_rad": ang[0],
                "vis": vis[0], "detected": bool(dets), "eye_m": pose.t_map_m.copy(),
                "centre_m": st.centre_m.copy(), "yaw_rad": v.object_yaw_rad,
                "range_m": v.range_m}


def records_to_arrays(recs: list[dict]) -> dict[str, np.ndarray]:
    """Stack measurement dicts into compact arrays (one row per view; (n, 6) per surface)."""
    f32 = np.float32
    return {
        "class": np.array([r["class"] for r in recs]),
        "scores": np.array([r["scores"] for r in recs], np.int16),
        "dist_m": np.array([r["dist_m"] for r in recs], f32),
        "angle_rad": np.array([r["angle_rad"] for r in recs], f32),
        "vis": np.array([r["vis"] for r in recs], f32),
        "detected": np.array([r["detected"] for r in recs]),
        "eye_m": np.array([r["eye_m"] for r in recs], f32),
        "centre_m": np.array([r["centre_m"] for r in recs], f32),
        "yaw_rad": np.array([r["yaw_rad"] for r in recs], f32),
        "range_m": np.array([r["range_m"] for r in recs], f32),
    }


def fit_model(data: dict[str, np.ndarray], sizes_m: dict[str, Sequence[float]], threshold: int,
              meta: dict) -> AppearanceModel:
    """Noise pmf from surfaces facing away (angle >= 90 deg or out of the image), then one
    class model per class from the visible surfaces."""
    away = (data["angle_rad"] >= math.pi / 2) | (data["vis"] <= 0.0)
    noise = fit_noise_pmf(data["scores"][away])
    classes = {}
    for name in sorted(sizes_m):
        rows = data["class"] == name
        vis_mask = ~away & rows[:, None]
        view_idx, surf = np.nonzero(vis_mask)
        classes[name] = fit_class_model(
            data["scores"][vis_mask], surf, data["dist_m"][vis_mask],
            data["angle_rad"][vis_mask], data["vis"][vis_mask], tuple(sizes_m[name]), noise,
            np.array(DIST_KNOTS_M), np.array(ANGLE_KNOTS_DEG))
    return AppearanceModel(classes, noise, threshold, meta=meta)


def measure_grid(sizes: dict[str, Sequence[float]], heights: Sequence[float],
                 refs: dict[str, list[np.ndarray]], cam_d: dict, ranges: Sequence[float],
                 az_step_deg: float, seed: int) -> dict[str, np.ndarray]:
    """Render and score the whole calibration grid (one PyBullet client)."""
    t0 = time.perf_counter()
    rend = Renderer(sizes, heights, refs, cam_d)
    try:
        rng = np.random.default_rng(seed)
        views = make_views(len(rend.stations), ranges, az_step_deg, rng)
        recs = []
        for i, v in enumerate(views):
            recs.append(rend.measure(v, rng))
            if (i + 1) % 200 == 0:
                log.info("calibrate: %d/%d views, %.0f s", i + 1, len(views),
                         time.perf_counter() - t0)
    finally:
        rend.close()
    return records_to_arrays(recs)


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="eis calibrate", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="model file to write (default: beside --mission, else the shipped "
                         "model)")
    ap.add_argument("--mission", default=None,
                    help="mission file whose catalog (classes, sizes, photos), camera and "
                         "inlier threshold are calibrated; its appearance_model is set")
    ap.add_argument("--scenario", default="paper_fig10",
                    help="without --mission: the scenario whose mission is calibrated")
    ap.add_argument("--quick", action="store_true", help="coarse grid (smoke test)")
    ap.add_argument("--data", type=Path, default=None, help="also save raw measurements (.npz)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the depth noise")
    ap.add_argument("--from-data", type=Path, default=None,
                    help="refit from measurements saved with --data (no rendering)")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Render the grid, fit, write the model file; returns a process exit code."""
    from services.mission.load import (
        load_mission,
        read_image,
        reference_images,
        scenario_mission,
    )

    args = _parse(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        scen = load_mission(args.mission) if args.mission is not None else \
            scenario_mission(args.scenario)
        for entry in scen.catalog.values():
            for path in entry.faces.values():
                read_image(path)
        refs = reference_images(scen)
        if args.from_data is not None and not args.from_data.is_file():
            raise ValueError(f"--from-data: no such file {args.from_data}")
    except ValueError as exc:  # MissionError is a ValueError
        log.error("eis calibrate: %s", exc)
        return 2
    out = args.out
    if out is None:
        out = DEFAULT_MODEL_PATH if args.mission is None else \
            Path(scen.source).parent / "appearance_model.json"
    sizes = {k: tuple(c.size_m) for k, c in scen.catalog.items()}
    cam = scen.sensors.camera
    cam_d = {"height_m": cam.height_m, "width_px": cam.width_px, "height_px": cam.height_px,
             "hfov_deg": cam.hfov_deg, "depth_noise_k": cam.depth_noise_k,
             "tilt_deg": cam.tilt_deg, "supersample": cam.supersample}
    ranges = RANGES_M[::2] if args.quick else RANGES_M
    az_step = 45.0 if args.quick else AZIMUTH_STEP_DEG
    heights = (0.7,) if args.quick else TABLE_HEIGHTS_M
    t0 = time.perf_counter()
    if args.from_data is not None:
        with np.load(args.from_data) as f:
            data = {k: (f[k].astype(float) if f[k].dtype.kind == "f" else f[k])
                    for k in f.files}
            data["scores"] = data["scores"].astype(int)
        n_views = len(data["scores"])
    else:
        data = measure_grid(sizes, heights, refs, cam_d, ranges, az_step, args.seed)
        n_views = len(data["scores"])
    if args.data is not None:
        np.savez_compressed(args.data, **data)
    t_render = time.perf_counter() - t0
    from sim.sensors import CAMERA_FORWARD_M

    meta = {
        "format_version": FORMAT_VERSION,
        "scenario": scen.name,  # the mission's name (the scenario's, for shipped ones)
        "grid": {"ranges_m": list(ranges), "azimuth_step_deg": az_step,
                 "table_heights_m": list(heights), "n_views": n_views},
        "camera": {**cam_d, "forward_m": CAMERA_FORWARD_M},
        "knots": {"dist_m": list(DIST_KNOTS_M), "angle_deg": list(ANGLE_KNOTS_DEG)},
        "render_s": None if args.from_data is not None else round(t_render, 1),
        "data": str(args.from_data or args.data or ""),
    }
    model = fit_model(data, sizes, scen.planner.inlier_threshold, meta)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    log.info("calibrate: %d views in %.0f s, fit %.0f s -> %s (%d bytes)", n_views, t_render,
             time.perf_counter() - t0 - t_render, out, out.stat().st_size)
    if args.mission is not None:
        from services.mission.catalog import set_appearance_model

        set_appearance_model(Path(scen.source), out)
        log.info("calibrate: %s now names it (appearance_model)", scen.source)
    return 0
