"""Simulator speed: LRF scan (cast, or kept from the same pose), 640x480 render, real-time
factor of a walk with sensors on.

Run:  python benchmarks/sim.py [--scenario paper_fig10] [--repeats 20] [--walk-s 60]

Prints the median scan time (1081 beams), the median render time (raw getCameraImage and the
full SimRobot.render with depth conversion and noise), the render time with the floor as one
box against the tiles the world draws it in, the mean draw in levels of detail (the
robot's camera: ``sim.sensors.HeadCamera``) against a whole full-size draw over views of
the room and of each box, with an empty view's draw (a draw's fixed cost), and the real-time
factor (sim seconds
per wall second) of a scripted walk with the LRF at its rate (10 Hz) and the camera at its
walking rate (1 Hz). Wall-clock timing lives only here, never in sim/.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

# this file is itself named sim.py: drop its folder from the path so `import sim` finds the
# package, not this script
_HERE = Path(__file__).resolve().parent
sys.path[:] = [e for e in sys.path if Path(e or ".").resolve() != _HERE]

import numpy as np  # noqa: E402
import pybullet as p  # noqa: E402

from sim.robot import SimRobot  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.sensors import LRF_RAY_THREADS  # noqa: E402
from sim.world import FLOOR_RGBA, FLOOR_TILE_M, World  # noqa: E402

WALK = [(3.5, 2.6), (6.45, 2.6), (6.45, 4.9), (5.0, 4.9), (6.45, 4.9), (6.45, 2.6), (3.5, 2.6),
        (0.6, 2.75)]


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def _cast_lists_vs_arrays_ms(robot: SimRobot, client: int, repeats: int
                             ) -> tuple[float, float, float, float]:
    """Median ms of one scan's rayTestBatch given lists (``.tolist()``) or (N, 3) arrays
    (one thread), and wall and CPU ms of the arrays on ``LRF_RAY_THREADS`` threads."""
    from sim.sensors import LRF_RAY_THREADS, SENSOR_RAY_MASK

    lrf = robot.lrf
    x, y, yaw = robot.pose
    a = lrf.angles_rad + yaw
    origin = np.array([x, y, lrf.spec.height_m])
    starts = np.repeat(origin[None], len(a), axis=0)
    ends = origin + np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1) * lrf.spec.range_max_m

    def cast(s, e, threads=1):
        return p.rayTestBatch(s, e, collisionFilterMask=SENSOR_RAY_MASK, numThreads=threads,
                              physicsClientId=client)

    threaded_cpu: list[float] = []

    def threaded() -> None:
        c0 = time.process_time()
        cast(starts, ends, LRF_RAY_THREADS)
        threaded_cpu.append((time.process_time() - c0) * 1e3)

    return (_median_ms(lambda: cast(starts.tolist(), ends.tolist()), repeats),
            _median_ms(lambda: cast(starts, ends), repeats),
            _median_ms(threaded, repeats), statistics.median(threaded_cpu))


class _BoxFloorWorld(World):
    """The world as it was built before :data:`sim.world.FLOOR_TILE_M`: the floor drawn as
    one box, built first (the body order is the drawing order)."""

    def _build(self) -> None:
        self._first = True
        super()._build()

    def _box_body(self, *args, **kwargs) -> int:  # the first box made is the old floor
        if self._first:
            self._first = False
            outline = np.asarray(self.scenario.room.outline_m, dtype=float)
            self._old_floor = self._old_floor_body(outline.min(axis=0) - 3.0,
                                                   outline.max(axis=0) + 3.0)
        return super()._box_body(*args, **kwargs)

    def _floor_body(self, lo_m: np.ndarray, hi_m: np.ndarray) -> int:
        return self._old_floor

    def _old_floor_body(self, lo_m: np.ndarray, hi_m: np.ndarray) -> int:
        half = [float(hi_m[0] - lo_m[0]) / 2.0, float(hi_m[1] - lo_m[1]) / 2.0, 0.05]
        cid = self.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=FLOOR_RGBA,
                                  physicsClientId=cid)
        centre = [float(lo_m[0] + hi_m[0]) / 2.0, float(lo_m[1] + hi_m[1]) / 2.0, -half[2]]
        body = p.createMultiBody(0.0, col, vis, centre, physicsClientId=cid)
        self.static_body_ids.append(body)
        return body


def _floor_box_vs_tiles_ms(scenario, repeats: int) -> tuple[float, float, int]:
    """Median ms of a full render over a few poses in the world with its tiled floor and in
    the same world with the floor as one box, interleaved, and how many pixels differ."""
    with World(scenario) as tiled, _BoxFloorWorld(scenario) as boxed:
        robots = {w: SimRobot(w, np.random.default_rng(0)) for w in (tiled, boxed)}
        start = robots[tiled].pose
        poses = [start, (3.0, 3.0, 2.5), (6.0, 2.5, -2.0), (2.0, 1.5, 0.6)]
        times: dict[World, list[float]] = {tiled: [], boxed: []}
        frames: dict[World, list[np.ndarray]] = {}
        for _ in range(max(2, repeats // 4)):
            for w in (boxed, tiled):
                t0 = time.perf_counter()
                frames[w] = [robots[w].camera.render(q).rgb for q in poses]
                times[w].append((time.perf_counter() - t0) * 1e3 / len(poses))
        differ = sum(int(np.any(a != b, axis=2).sum())
                     for a, b in zip(frames[boxed], frames[tiled], strict=True))
    return statistics.median(times[boxed]), statistics.median(times[tiled]), differ


def _detail_vs_full_ms(world: World, robot: SimRobot, cam_spec) -> tuple[float, float, int]:
    """Mean ms of the robot's camera (levels of detail) and of a full-size camera over views
    of the room and of each box from 1 and 2.5 m, three head pans each, and the views."""
    from sim.sensors import HeadCamera
    from sim.viewpoints import viewpoint_for_face

    full = HeadCamera(cam_spec, world.client)
    poses = [robot.pose, (3.0, 3.0, 2.5), (6.0, 2.5, -2.0), (4.0, 4.0, 0.0)]
    for obj in world.object_poses():
        for dist_m in (1.0, 2.5):
            free = [viewpoint_for_face(obj, f, dist_m)[0] for f in range(4)]
            poses += [q for q in free if robot.pose_problem(q[:2]) is None][:1]
    views = [(q, pan) for q in poses for pan in (0.0, 0.5, -0.5)]
    times: dict[str, list[float]] = {"detail": [], "full": []}
    for q, pan in views:
        for name, camera in (("detail", robot.camera), ("full", full)):
            t0 = time.perf_counter()
            camera.render(q, pan, segmentation=False)
            times[name].append((time.perf_counter() - t0) * 1e3)
    return statistics.mean(times["detail"]), statistics.mean(times["full"]), len(views)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_fig10")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--walk-s", type=float, default=60.0)
    args = ap.parse_args()

    scenario = load_scenario(args.scenario)
    t0 = time.perf_counter()
    with World(scenario) as world:
        build_ms = (time.perf_counter() - t0) * 1e3
        robot = SimRobot(world, np.random.default_rng(scenario.seed))
        lrf, cam = scenario.sensors.lrf, scenario.sensors.camera
        scan_ms = _median_ms(robot.scan, args.repeats)
        # robot_io's LRF (static world): a scan from the previous scan's pose, as while the
        # robot dwells to verify, keeps its true ranges and only draws noise
        robot.lrf.static_world = True
        robot.scan()
        kept_ms = _median_ms(robot.scan, args.repeats)
        robot.lrf.static_world = False
        lists_ms, arrays_ms, threads_ms, threads_cpu_ms = _cast_lists_vs_arrays_ms(
            robot, world.client, args.repeats)
        cp = robot.camera_pose()
        view = p.computeViewMatrix(cp.eye_m.tolist(), (cp.eye_m + cp.rotation[:, 2]).tolist(),
                                   (-cp.rotation[:, 1]).tolist(), physicsClientId=world.client)
        raw_ms = _median_ms(
            lambda: p.getCameraImage(cam.width_px, cam.height_px, view, robot.camera._proj,
                                     shadow=0, lightDirection=[0.4, 0.3, 1.0],
                                     renderer=p.ER_TINY_RENDERER,
                                     physicsClientId=world.client),
            max(5, args.repeats // 2),
        )
        render_ms = _median_ms(robot.render, max(5, args.repeats // 2))
        box_ms, tiles_ms, floor_differ = _floor_box_vs_tiles_ms(scenario, args.repeats)
        detail_ms, full_ms, n_views = _detail_vs_full_ms(world, robot, cam)
        sky = p.computeViewMatrix([0, 0, 50], [0, 0, 51], [1, 0, 0], physicsClientId=world.client)
        empty_ms = _median_ms(
            lambda: p.getCameraImage(cam.width_px, cam.height_px, sky, robot.camera._proj,
                                     shadow=0, lightDirection=[0.4, 0.3, 1.0],
                                     renderer=p.ER_TINY_RENDERER,
                                     flags=p.ER_NO_SEGMENTATION_MASK,
                                     physicsClientId=world.client),
            max(5, args.repeats // 2),
        )

        # scripted walk, sensors at their rates, until walk_s of sim time
        n_scans = n_frames = 0
        next_scan = next_frame = 0.0
        t_wall = time.perf_counter()
        t_start = robot.clock.now_s
        path = list(WALK)
        while robot.clock.now_s - t_start < args.walk_s:
            for state in robot.step_along(path):
                if state.t_s >= next_scan - 1e-9:
                    robot.scan()
                    n_scans += 1
                    next_scan += 1.0 / lrf.rate_hz
                if state.t_s >= next_frame - 1e-9:
                    robot.render()
                    n_frames += 1
                    next_frame += 1.0 / cam.rate_walking_hz
                if state.t_s - t_start >= args.walk_s:
                    break
            path = path[::-1][1:] + [path[-1]] if robot.clock.now_s - t_start < args.walk_s \
                else path
        wall_s = time.perf_counter() - t_wall
        sim_s = robot.clock.now_s - t_start

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"scenario {args.scenario}: world build {build_ms:.0f} ms (load avg {load:.1f})")
    print(f"LRF scan, {lrf.fov_deg:.0f} deg / {lrf.step_deg} deg = {robot.lrf.angles_rad.size} "
          f"beams: {scan_ms:.2f} ms median of {args.repeats}; from the previous scan's pose "
          f"in a static world {kept_ms:.3f} ms ({scan_ms / kept_ms:.0f}x)")
    print(f"rayTestBatch of those beams from Python lists {lists_ms:.2f} ms, from the arrays "
          f"Lrf passes {arrays_ms:.2f} ms ({lists_ms / arrays_ms:.2f}x) on one thread; on "
          f"LRF_RAY_THREADS = {LRF_RAY_THREADS} {threads_ms:.2f} ms wall "
          f"({arrays_ms / threads_ms:.2f}x), {threads_cpu_ms:.2f} ms CPU")
    print(f"render {cam.width_px}x{cam.height_px} TinyRenderer: getCameraImage {raw_ms:.1f} ms, "
          f"SimRobot.render (rgb + noisy depth) {render_ms:.1f} ms")
    print(f"floor drawn first as one box {box_ms:.1f} ms per frame, last in tiles of "
          f"{FLOOR_TILE_M:g} m {tiles_ms:.1f} ms ({box_ms / tiles_ms:.2f}x); "
          f"{floor_differ} rgb pixels differ")
    print(f"levels of detail (background at 1/{cam.background_subsample}, boxes at full size): "
          f"{detail_ms:.1f} ms per frame against {full_ms:.1f} ms drawn whole "
          f"({full_ms / detail_ms:.2f}x), mean of {n_views} views; an empty view "
          f"{empty_ms:.1f} ms")
    print(f"walk: {sim_s:.1f} sim s with {n_scans} scans ({lrf.rate_hz:g} Hz) and {n_frames} "
          f"frames ({cam.rate_walking_hz:g} Hz) in {wall_s:.2f} wall s -> "
          f"real-time factor {sim_s / wall_s:.1f}x")
    print("reproduce: python benchmarks/sim.py " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()))


if __name__ == "__main__":
    main()
