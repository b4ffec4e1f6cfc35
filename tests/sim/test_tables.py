"""Tables as a top on four legs: bodies, obstacles, ground truth, the LRF between the legs."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pybullet as p
import pytest

from sim import geometry as geo
from sim.robot import ROBOT_HEIGHT_M
from sim.scenario import Furniture
from sim.world import (
    OCC_FREE,
    OCC_OCCUPIED,
    SENSOR_RAY_MASK,
    TABLE_LEG_INSET_M,
    TABLE_LEG_SIDE_M,
    TABLE_TOP_THICKNESS_M,
    World,
    cells_overlapping_convex,
    table_parts,
)


def _ray(world, a, b):
    """(body id, hit point) of one ray, (-1, None) if it hits nothing."""
    h = p.rayTest(a, b, collisionFilterMask=SENSOR_RAY_MASK, physicsClientId=world.client)[0]
    return h[0], (np.asarray(h[3]) if h[0] >= 0 else None)


def test_table_parts_geometry():
    parts = table_parts((0.6, 0.8, 0.7))
    assert parts is not None and len(parts) == 5
    top, legs = parts[0], parts[1:]
    assert top.suffix == "" and top.size_m == pytest.approx((0.6, 0.8, TABLE_TOP_THICKNESS_M))
    assert top.center_m[2] + top.size_m[2] / 2 == pytest.approx(0.7)  # top surface at size_m[2]
    for leg in legs:
        x, y, z = leg.center_m
        assert leg.size_m == pytest.approx((TABLE_LEG_SIDE_M, TABLE_LEG_SIDE_M,
                                            0.7 - TABLE_TOP_THICKNESS_M))
        assert z - leg.size_m[2] / 2 == pytest.approx(0.0)  # on the floor, up to the top
        # outer faces inset from the table's edges
        assert 0.3 - (abs(x) + TABLE_LEG_SIDE_M / 2) == pytest.approx(TABLE_LEG_INSET_M)
        assert 0.4 - (abs(y) + TABLE_LEG_SIDE_M / 2) == pytest.approx(TABLE_LEG_INSET_M)
    assert {(np.sign(q.center_m[0]), np.sign(q.center_m[1])) for q in legs} == {
        (-1, -1), (1, -1), (1, 1), (-1, 1)}
    # too narrow for two legs and insets, or not taller than the top: no legs
    assert table_parts((0.16, 0.6, 0.7)) is None
    assert table_parts((0.6, 0.6, TABLE_TOP_THICKNESS_M)) is None
    assert table_parts((0.6, float("nan"), 0.7)) is None


def test_table_obstacles_and_body(fig10_world, fig10):
    world, robot = fig10_world
    names = [o.name for o in world.obstacles]
    for k, f in enumerate(fig10.furniture):
        assert f.kind == "table"
        top = next(o for o in world.obstacles if o.name == f"furniture[{k}]")
        legs = [o for o in world.obstacles if o.name.startswith(f"furniture[{k}].leg")]
        assert len(legs) == 4 and names.count(f"furniture[{k}]") == 1
        # the top keeps the whole footprint; it is below the robot's height (a body obstacle)
        assert abs(geo.polygon_area_m2([tuple(c) for c in top.corners_m])) == pytest.approx(
            f.size_m[0] * f.size_m[1])
        assert (top.z_min_m, top.z_max_m) == pytest.approx(
            (f.size_m[2] - TABLE_TOP_THICKNESS_M, f.size_m[2]))
        assert top.z_min_m < ROBOT_HEIGHT_M
        at_lrf = {o.name for o in world.obstacles_at(fig10.sensors.lrf.height_m)}
        assert f"furniture[{k}]" not in at_lrf and {o.name for o in legs} <= at_lrf
        for leg in legs:
            assert leg.z_min_m == 0.0 and leg.z_max_m == pytest.approx(top.z_min_m)
            assert geo.point_in_polygon(tuple(leg.corners_m.mean(axis=0)),
                                        [tuple(c) for c in top.corners_m])
        # the robot may not stand between the legs, under the top
        why = robot.pose_problem(f.center_m)
        assert why is not None and f"furniture[{k}]" in why
    # the objects still stand on the table tops
    for o in world.object_poses():
        assert o.center_m[2] - o.size_m[2] / 2 == pytest.approx(0.7)


def test_table_body_rays(fig10_world):
    """PyBullet agrees: a ray at 0.3 m crosses under A's table, one at 0.68 m hits the top."""
    world, _ = fig10_world  # A's table is furniture[1]: x 3.6..4.2, y 0.4..1.0
    body, _ = _ray(world, [3.9, 1.3, 0.3], [3.9, 0.1, 0.3])  # between the legs, across
    assert body == -1
    body, hit = _ray(world, [3.9, 1.3, 0.68], [3.9, 0.1, 0.68])
    assert body >= 0 and hit[1] == pytest.approx(1.0, abs=1e-3)  # the top's +y edge
    body, hit = _ray(world, [3.4, 0.455, 0.3], [4.4, 0.455, 0.3])  # along the -y leg row
    assert body >= 0 and hit[0] == pytest.approx(3.63, abs=1e-3)  # the first leg's face
    body, hit = _ray(world, [3.61, 0.7, 1.5], [3.61, 0.7, 0.0])  # down onto the top's rim
    assert body >= 0 and hit[2] == pytest.approx(0.7, abs=1e-3)


def test_lrf_sees_the_wall_behind_each_table_between_its_legs(fig10_world, fig10, ray_cast):
    """A real scan from paper_fig10's start: beams through each table's footprint that clear
    every leg by 2 cm reach the wall behind (no table shadow); with solid tables none did."""
    world, robot = fig10_world
    x0, y0, yaw = (*fig10.robot.start_m, fig10.robot.start_yaw_rad)
    ranges = robot.scan((x0, y0, yaw))
    ang = robot.lrf.angles_rad + yaw
    walls = [o.corners_m for o in world.obstacles if o.name.startswith(("outline", "walls"))]
    legs = [o.corners_m for o in world.obstacles if ".leg" in o.name]
    wall_m = ray_cast(walls, np.array([x0, y0]), ang, fig10.sensors.lrf.range_max_m)
    sigma = fig10.sensors.lrf.noise_sigma_m
    for k, label in ((0, "B"), (1, "A"), (2, "C")):
        top = next(o.corners_m for o in world.obstacles if o.name == f"furniture[{k}]")
        crossing, between_legs = [], []
        for i, a in enumerate(ang):
            end = (x0 + wall_m[i] * np.cos(a), y0 + wall_m[i] * np.sin(a))
            if geo.segment_rect_distance_m((x0, y0), end, top) > 0.0:
                continue
            crossing.append(i)
            if min(geo.segment_rect_distance_m((x0, y0), end, c) for c in legs) > 0.02:
                between_legs.append(i)
        assert len(between_legs) >= 10, label
        err = ranges[between_legs] - wall_m[between_legs]
        assert np.all(np.abs(err) < 5 * sigma), (label, np.degrees(ang[between_legs]), err)
        reach = np.abs(ranges[crossing] - wall_m[crossing]) < 5 * sigma
        assert reach.mean() > 0.4, (label, reach.mean())  # the legs shadow the rest


def test_other_kinds_and_tiny_tables_stay_solid(fig10, caplog):
    furniture = (
        Furniture("shelf", (1.5, 0.5), (0.8, 0.4, 1.8)),
        Furniture("table", (3.0, 0.5), (0.15, 0.6, 0.7)),  # too narrow for legs
        Furniture("table", (5.0, 0.8), (0.8, 0.6, 0.7), 0.5),  # yawed, with legs
    )
    s = replace(fig10, furniture=furniture, objects=(), distractors=())
    with caplog.at_level(logging.WARNING, logger="sim.world"), World(s, texture_px=32) as w:
        assert w.solid_tables == ["furniture[1]"]
        assert any("furniture[1]" in r.getMessage() for r in caplog.records)
        at_lrf = {o.name for o in w.obstacles_at(0.3)}
        assert {"furniture[0]", "furniture[1]"} <= at_lrf  # solid boxes cut the LRF plane
        assert "furniture[2]" not in at_lrf
        assert {f"furniture[2].leg{i}" for i in range(4)} <= at_lrf
        assert _ray(w, [1.5, 1.5, 0.3], [1.5, 0.0, 0.3])[0] >= 0  # the shelf is solid
        assert _ray(w, [3.0, 1.5, 0.3], [3.0, 0.0, 0.3])[0] >= 0  # so is the tiny table
        # the yawed table: legs rotate with it; a ray through its centre along its own axes
        # passes between them, and its top covers the whole rotated footprint
        c, sn = np.cos(0.5), np.sin(0.5)
        a = [5.0 - 0.6 * c, 0.8 - 0.6 * sn, 0.3]
        b = [5.0 + 0.6 * c, 0.8 + 0.6 * sn, 0.3]
        assert _ray(w, a, b)[0] == -1
        assert _ray(w, a[:2] + [0.68], b[:2] + [0.68])[0] >= 0
        legs = [o for o in w.obstacles if o.name.startswith("furniture[2].leg")]
        local = [np.array([[c, sn], [-sn, c]]) @ (o.corners_m.mean(axis=0) - (5.0, 0.8))
                 for o in legs]
        off = (0.4 - TABLE_LEG_INSET_M - TABLE_LEG_SIDE_M / 2,
               0.3 - TABLE_LEG_INSET_M - TABLE_LEG_SIDE_M / 2)
        assert np.allclose(np.abs(local), off)
        g = w.ground_truth_occupancy(0.05)
        i, j = g.cell_of((5.0, 0.8))
        assert g.data[i, j] == OCC_FREE
        for o in legs:
            i, j = g.cell_of(tuple(o.corners_m.mean(axis=0)))
            assert g.data[i, j] == OCC_OCCUPIED


def test_cells_overlapping_convex_against_brute_force():
    rng = np.random.default_rng(3)
    res = 0.1
    xs, ys = np.meshgrid(np.arange(20) * res + res / 2, np.arange(20) * res + res / 2)
    centres = np.stack([xs.ravel(), ys.ravel()], axis=1)
    sub = (np.arange(40) + 0.5) / 40 * res - res / 2  # 40 x 40 samples inside each cell
    su, sv = np.meshgrid(sub, sub)
    offsets = np.stack([su.ravel(), sv.ravel()], axis=1)
    for _ in range(20):
        corners = geo.rect_corners(tuple(rng.uniform(0.5, 1.5, 2)),
                                   tuple(rng.uniform(0.03, 0.6, 2)), float(rng.uniform(-3, 3)))
        fast = cells_overlapping_convex(centres, res / 2, corners)
        poly = [tuple(c) for c in corners]
        brute = np.array([geo.points_in_polygon(c + offsets, poly).any() for c in centres])
        assert np.all(fast[brute])  # never misses a cell the obstacle covers
        assert np.count_nonzero(fast & ~brute) <= max(2, 0.1 * np.count_nonzero(brute))
    # a 5 cm leg at 10 cm resolution is never lost, and a face on a cell edge stays out
    leg = geo.rect_corners((1.025, 1.025), (0.05, 0.05), 0.0)  # inside the cell 1.0..1.1
    assert np.count_nonzero(cells_overlapping_convex(centres, res / 2, leg)) == 1
    wall = geo.rect_corners((1.05, 1.0), (0.1, 2.0), 0.0)  # x 1.0..1.1: one cell column
    hit = cells_overlapping_convex(centres, res / 2, wall).reshape(xs.shape)
    assert np.array_equal(np.nonzero(hit.any(axis=0))[0], [10])
