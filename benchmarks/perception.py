"""Perception timing per 640x480 image: colour detection and SIFT verification.

Renders the paper_fig10 room from the start pose (look-around pans) and from viewpoints
1-3 m from each target, then times, per image, (a) colour candidate detection (+ depth
localisation) and (b) SIFT verification of every detected candidate on its ROI, against (c)
whole-image SIFT as the naive baseline. Floor: (a) + (b) <= 150 ms per image. Also times
P_recog for 24 viewpoints x 8 orientation bins (what the planner asks per candidate).

Run: ``python benchmarks/perception.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

# run as a script, this folder is sys.path[0] and its sim.py would shadow the sim package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]


def main() -> None:
    from services.perception.core import AppearanceModel, Intrinsics, p_recog_by_bin
    from services.perception.core.camera import CameraPose
    from services.perception.core.detection import verification_candidate
    from services.perception.core.images import to_depth_m
    from services.perception.core.pipeline import PerceptionCore
    from sim.scenario import load_scenario
    from sim.sensors import HeadCamera
    from sim.textures import face_textures
    from sim.world import World

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scen = load_scenario("paper_fig10")
    rng = np.random.default_rng(0)
    frames = []
    with World(scen) as world:
        cam = HeadCamera(scen.sensors.camera, world.client)
        s = scen.robot
        for pan in np.radians([-60, -30, 0, 30, 60]):
            frames.append(cam.render((s.start_m[0], s.start_m[1], s.start_yaw_rad), pan,
                                     rng=rng))
        for obj in world.object_poses():
            c = np.asarray(obj.center_m[:2])
            for r, a in ((1.0, 1.4), (2.0, 1.9), (3.0, 2.5)):
                xy = c + r * np.array([math.cos(a), math.sin(a)])
                heading = math.atan2(c[1] - xy[1], c[0] - xy[0])
                frames.append(cam.render((xy[0], xy[1], heading), rng=rng))
        i = cam.info
        intr = Intrinsics(i.fx, i.fy, i.cx, i.cy, i.width_px, i.height_px)
    sizes = {k: c.size_m for k, c in scen.classes.items()}
    t0 = time.perf_counter()
    core = PerceptionCore({k: face_textures(k) for k in sizes}, sizes)
    t_build = time.perf_counter() - t0
    t_det, t_ver, t_full, n_cand = [], [], [], 0
    for _ in range(args.repeat):
        for f in frames:
            pose = CameraPose(f.camera_pose.rotation, f.camera_pose.eye_m)
            t0 = time.perf_counter()
            depth = to_depth_m(f.depth_m, f.rgb.shape[:2])
            dets = core.detect(f.rgb, depth, intr, pose)
            t1 = time.perf_counter()
            for d in dets:
                core.verifier.verify(f.rgb, d.class_name, verification_candidate(
                    d, depth, intr, core.sizes_m[d.class_name]))
            t2 = time.perf_counter()
            feats = core.verifier.query_features(f.rgb, None)
            for name in {d.class_name for d in dets}:
                core.verifier.match_class(feats, name, 640 * 480.0)
            t3 = time.perf_counter()
            t_det.append(t1 - t0)
            t_ver.append(t2 - t1)
            t_full.append(t3 - t2)
            n_cand += len(dets)
    n = len(t_det)
    ms = lambda v: 1000.0 * float(np.median(v))  # noqa: E731
    print(f"perception benchmark: {len(frames)} images x {args.repeat}, "
          f"{n_cand / n:.1f} candidates per image (640x480)")
    print(f"  reference SIFT + colour models (once): {1000 * t_build:.0f} ms")
    print(f"  detection            median {ms(t_det):6.1f} ms/image  (max {1000 * max(t_det):.1f})")
    print(f"  verification (ROI)   median {ms(t_ver):6.1f} ms/image  (max {1000 * max(t_ver):.1f})")
    tot = np.asarray(t_det) + np.asarray(t_ver)
    print(f"  detection + ROI SIFT median {1000 * np.median(tot):6.1f} ms/image  "
          f"(p90 {1000 * np.percentile(tot, 90):.1f}; floor 150)")
    print(f"  whole-image SIFT     median {ms(t_full):6.1f} ms/image  (baseline)")
    t_frame = []
    for _ in range(args.repeat):
        core.reset()
        for k, f in enumerate(frames):
            pose = CameraPose(f.camera_pose.rotation, f.camera_pose.eye_m)
            t0 = time.perf_counter()
            core.process_frame(float(k), f.rgb, "rgb8", f.depth_m, intr, pose)
            t_frame.append(time.perf_counter() - t0)
    print(f"  process_frame (all: + tracking, belief, P(real)) median {ms(t_frame):6.1f} "
          f"ms/image (p90 {1000 * np.percentile(t_frame, 90):.1f})")
    model = AppearanceModel.load()
    ring = [np.c_[r * np.cos(a), r * np.sin(a)] + [3.9, 0.7]
            for r in (1.0, 2.0, 3.0) for a in [np.linspace(0, 2 * np.pi, 8, endpoint=False)]]
    vps = np.concatenate(ring)
    t0 = time.perf_counter()
    n_calls = 200
    for _ in range(n_calls):
        p_recog_by_bin(vps, [3.9, 0.7], "A", 1.4, 0.9, model)
    t_pr = (time.perf_counter() - t0) / n_calls
    print(f"  P_recog 24 viewpoints x 8 bins: {1000 * t_pr:.2f} ms per candidate")
    print("reproduce: python benchmarks/perception.py --repeat 3")


if __name__ == "__main__":
    main()
