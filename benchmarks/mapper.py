"""Mapper core figures: scan integration time, 50 x 50 travel-time matrix time, map IoU.

Reproduce:  python benchmarks/mapper.py          (add --no-sim to skip the PyBullet part)

Scan integration: 1081-beam scans (270 deg, 0.25 deg, sigma 1 cm) ray-cast analytically in the
paper's Fig. 10 room (7.0 x 5.5 m, 0.05 m cells, 160 x 130 grid), median over many scans from
varied poses. Travel times: 50 random free points x 50 random free points on that room's map,
robot radius 0.3 m, 16-connected graph (8-connected for comparison). IoU: free space vs ground
truth inside the room after the scripted sensing that covers every area (analytic world, and
the PyBullet simulator's paper_fig10 when available).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

# run as a script, this folder is sys.path[0] and its sim.py would shadow the sim package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

import numpy as np  # noqa: E402

from services import memory  # noqa: E402
from services.mapper.core import (  # noqa: E402
    LogOddsGrid,
    MapperConfig,
    MapperCore,
    TravelTimeField,
    free_space_iou,
    occupied_precision,
    polygon_mask,
)
from services.mapper.core.synthetic import (  # noqa: E402
    FIG10_INSIDE_POSES,
    FIG10_OUTSIDE_POSES,
    FIG10_ROOM_M,
    paper_fig10_world,
)

REPRODUCE = "python benchmarks/mapper.py"


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def bench_scan(n_scans: int) -> None:
    world = paper_fig10_world()
    rng = np.random.default_rng(0)
    geo = LogOddsGrid.from_polygon(FIG10_ROOM_M).geometry
    free, _ = world.ground_truth(geo)
    fy, fx = np.nonzero(free)
    poses, scans = [], []
    while len(poses) < n_scans:
        k = int(rng.integers(fx.size))
        x, y = geo.cell_centres(fx[k], fy[k])
        if world.cast(x, y, np.linspace(0, 2 * math.pi, 16, endpoint=False)).min() < 0.2:
            continue
        pose = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
        poses.append(pose)
        scans.append(world.scan(*pose, rng))
    grid = LogOddsGrid.from_polygon(FIG10_ROOM_M)
    times = []
    for pose, scan in zip(poses, scans, strict=True):
        t0 = time.perf_counter()
        grid.integrate_scan(*pose, **scan)
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    print(f"scan integration (1081 beams, {n_scans} scans): median {np.median(ms):.2f} ms, "
          f"p90 {np.percentile(ms, 90):.2f} ms, max {ms.max():.2f} ms   [floor 5 ms]")


def bench_travel(repeats: int) -> None:
    world = paper_fig10_world()
    geo = LogOddsGrid.from_polygon(FIG10_ROOM_M).geometry
    m = world.ground_truth_map(geo)
    rng = np.random.default_rng(1)
    build_ms = _median_ms(lambda: TravelTimeField(m, 0.3), 5)
    field = TravelTimeField(m, 0.3)
    ty, tx = np.nonzero(field.traversable)
    pick = rng.choice(tx.size, 100, replace=False)
    pts = geo.cell_centres(tx[pick], ty[pick])
    a, b = pts[:50], pts[50:]
    ms16 = _median_ms(lambda: field.travel_time_matrix(a, b, 0.25), repeats)
    field8 = TravelTimeField(m, 0.3, connectivity=8)
    ms8 = _median_ms(lambda: field8.travel_time_matrix(a, b, 0.25), repeats)
    sets = [pts[i:i + 5] for i in range(0, 100, 5)]
    ms_sets = _median_ms(lambda: field.set_distance_matrix_m(sets, sets), repeats)
    print(f"travel-time field build ({field.n_nodes} nodes, {field.graph.nnz} directed edges): "
          f"{build_ms:.1f} ms")
    print(f"travel-time matrix 50 x 50: {ms16:.1f} ms (16-connected), {ms8:.1f} ms "
          f"(8-connected)   [floor 100 ms]")
    print(f"group matrix 20 x 20 groups of 5 entry points (min_only): {ms_sets:.1f} ms")


def bench_iou() -> None:
    world = paper_fig10_world()
    grid = LogOddsGrid.from_polygon(FIG10_ROOM_M)
    rng = np.random.default_rng(0)
    for pose in FIG10_OUTSIDE_POSES + FIG10_INSIDE_POSES:
        grid.integrate_scan(*pose, **world.scan(*pose, rng))
    m = grid.to_map()
    free, occ = world.ground_truth(grid.geometry)
    room = polygon_mask(grid.geometry, FIG10_ROOM_M)
    n = len(FIG10_OUTSIDE_POSES + FIG10_INSIDE_POSES)
    print(f"analytic Fig. 10 room, {n} scans: free-space IoU {free_space_iou(m, free, room):.4f}"
          f" [>= 0.95], occupied precision {occupied_precision(m, occ):.4f} [>= 0.9]")


def bench_sim() -> None:
    try:
        from sim.robot import SimRobot
        from sim.scenario import load_scenario
        from sim.world import OCC_FREE, OCC_OCCUPIED, World
    except ImportError as exc:  # the simulator is optional here
        print(f"simulator not available ({exc}); skipped")
        return
    scenario = load_scenario("paper_fig10")
    lrf = scenario.sensors.lrf
    with World(scenario, texture_px=32) as world:
        robot = SimRobot(world, np.random.default_rng(7), gait=False)
        core = MapperCore(scenario.room.outline_m, MapperConfig())
        poses = FIG10_OUTSIDE_POSES + FIG10_INSIDE_POSES
        for pose in poses:
            core.integrate_scan(*pose, robot.scan(pose), robot.lrf.angle_min_rad,
                                robot.lrf.angle_increment_rad, lrf.range_min_m, lrf.range_max_m,
                                angle_max_rad=robot.lrf.angle_max_rad)
        gt = world.ground_truth_occupancy(core.geometry.resolution_m)
    vals = gt.values_at(*core.geometry.centre_grids())
    m = core.occupancy_map()
    iou = free_space_iou(m, vals == OCC_FREE, core.room_mask)
    prec = occupied_precision(m, vals == OCC_OCCUPIED, core.room_mask)
    print(f"PyBullet paper_fig10, {len(poses)} scans: free-space IoU {iou:.4f} [>= 0.95], "
          f"occupied precision (in the room) {prec:.4f} [>= 0.9]")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--no-sim", action="store_true")
    args = ap.parse_args()
    memory.tune()  # the heap as the mapper service has it (services.memory)
    print(f"reproduce: {REPRODUCE}")
    bench_scan(args.scans)
    bench_travel(args.repeats)
    bench_iou()
    if not args.no_sim:
        bench_sim()


if __name__ == "__main__":
    main()
