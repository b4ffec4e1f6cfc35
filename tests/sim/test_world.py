"""World construction and ground truth: occupancy grid, poses, mesh, hidden closet."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from sim import geometry as geo
from sim.sensors import HeadCamera
from sim.world import (
    FLOOR_RGBA,
    OCC_FREE,
    OCC_OCCUPIED,
    OCC_OUTSIDE,
    SENSOR_RAY_MASK,
    World,
    box_mesh,
    floor_tiles,
)

CLOSET = [(4.15, 3.15), (5.85, 3.15), (5.85, 5.5), (4.15, 5.5)]  # paper_fig10's unknown region


def test_ground_truth_occupancy(fig10_world):
    world, _ = fig10_world
    g = world.ground_truth_occupancy(0.05)
    assert g.height_m == world.scenario.sensors.lrf.height_m
    res2 = g.resolution_m**2

    def at(x, y):
        i, j = g.cell_of((x, y))
        return g.data[i, j]

    assert at(0.5, 2.75) == OCC_FREE  # start
    assert at(4.1, 4.0) == OCC_OCCUPIED  # partition W1
    assert at(3.9, 0.7) == OCC_FREE  # under A's table, between its legs (the LRF sees there)
    assert at(3.655, 0.455) == OCC_OCCUPIED  # ...its (-x, -y) leg, x 3.63..3.68, y 0.43..0.48
    assert at(3.9, 0.455) == OCC_FREE  # between it and the (+x, -y) leg
    assert at(5.0, 4.0) == OCC_FREE  # inside the closet
    assert at(-0.04, 1.0) == OCC_OUTSIDE and at(7.04, 5.0) == OCC_OUTSIDE
    known = np.count_nonzero(g.data != OCC_OUTSIDE) * res2
    assert known == pytest.approx(7.0 * 5.5, abs=0.05)
    occupied = np.count_nonzero(g.data == OCC_OCCUPIED) * res2
    legs = 12 * 4 * res2  # a 5 cm leg off the 5 cm grid touches 2 x 2 cells
    partitions = 0.1 * (2.4 + 1.9 + 1.2) - 2 * 0.1 * 0.05  # W2 overlaps W1 and W3
    assert occupied == pytest.approx(legs + partitions, abs=1e-6)
    # just under the table tops the whole footprint is occupied
    g68 = world.ground_truth_occupancy(0.05, height_m=0.68)
    assert np.count_nonzero(g68.data == OCC_OCCUPIED) * res2 == pytest.approx(
        3 * 0.36 + partitions, abs=1e-6)
    # at 0.9 m the boxes on the tables cut the plane as well
    g9 = world.ground_truth_occupancy(0.05, height_m=0.9)
    i, j = g9.cell_of((3.9, 0.7))
    assert g9.data[i, j] == OCC_OCCUPIED
    for bad in (0.0, float("nan"), -1.0):
        with pytest.raises(ValueError):
            world.ground_truth_occupancy(bad)


def test_object_poses(fig10_world, fig10):
    world, _ = fig10_world
    poses = {o.id: o for o in world.object_poses()}
    assert set(poses) == {"A", "B", "C"}
    for o in fig10.objects:
        gt = poses[o.id]
        size = fig10.classes[o.class_name].size_m
        assert gt.center_m == pytest.approx((*o.position_m, o.z_m + size[2] / 2))
        pos, quat = p.getBasePositionAndOrientation(gt.body_id, physicsClientId=world.client)
        assert pos == pytest.approx(gt.center_m)
        assert p.getEulerFromQuaternion(quat)[2] == pytest.approx(o.yaw_rad)
    assert world.room_polygon_m == fig10.room.outline_m


def test_box_mesh_uvs_and_winding():
    m = box_mesh((0.4, 0.3, 0.2), (768, 512), 256)
    v = np.asarray(m["vertices"])
    assert v.shape == (24, 3) and len(m["indices"]) == 36
    uv = np.asarray(m["uvs"])
    assert uv.min() > 0 and uv.max() < 1
    assert np.allclose(np.abs(v).max(axis=0), [0.2, 0.15, 0.1])
    n = np.asarray(m["normals"])
    for t in range(12):  # every triangle is counter-clockwise seen from outside
        a, b, c = (v[i] for i in m["indices"][3 * t: 3 * t + 3])
        assert np.dot(np.cross(b - a, c - a), n[m["indices"][3 * t]]) > 0


def test_floor_tiles_cover_the_rectangle_facing_up():
    m = floor_tiles((13.0, 11.5), 1.0)
    v, idx = np.asarray(m["vertices"]), np.asarray(m["indices"]).reshape(-1, 3)
    assert len(idx) == 2 * 13 * 12  # ceil(11.5) = 12 rows of tiles
    assert np.allclose(v.min(axis=0), [-6.5, -5.75, 0]) and np.allclose(v.max(axis=0),
                                                                        [6.5, 5.75, 0])
    a, b, c = v[idx[:, 0]], v[idx[:, 1]], v[idx[:, 2]]
    cross_z = np.cross(b - a, c - a)[:, 2]
    assert np.all(cross_z > 0)  # counter-clockwise from above: the renderer keeps them
    assert np.isclose(cross_z.sum() / 2.0, 13.0 * 11.5)  # the tiles cover it exactly once
    side = np.abs(np.diff(v[:, 0].reshape(13, 14), axis=1))
    assert side.max() <= 1.0 + 1e-9


def test_tiled_floor_renders_where_the_plane_is(fig10_world):
    """Pixels below the walls' foot are floor: its colour, and the depth of the z = 0 plane
    along each pixel's ray (the tiles leave no gap and no seam)."""
    world, robot = fig10_world
    # drawn whole at full size (the robot's camera draws the floor at half size: a pixel's
    # depth is then its block's) and without an rng: depth straight from the depth buffer
    cam = HeadCamera(robot.camera.spec, world.client)
    pose = (1.5, 1.5, 0.6)  # looking across the room from near a corner
    f = cam.render(pose)
    h, w = f.depth_m.shape
    info = cam.info
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(u - info.cx) / info.fx, (v - info.cy) / info.fy, np.ones_like(u, float)])
    rays_map = np.einsum("ij,jhw->ihw", f.camera_pose.rotation, rays)
    eye_z = f.camera_pose.eye_m[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        plane_depth = np.where(rays_map[2] < 0, eye_z / -rays_map[2], np.inf)
    floor = f.segmentation == world.floor_id
    assert floor.mean() > 0.2
    assert np.allclose(f.depth_m[floor], plane_depth[floor], rtol=0.01)
    grey = np.round(np.asarray(FLOOR_RGBA[:3]) * 255)
    assert np.all(np.abs(f.rgb[floor].astype(float) - grey).max(axis=1) < 60)
    # every pixel whose ray meets the plane within the room, before anything else, is floor
    nearest_other = np.where(floor, np.inf, f.depth_m)
    seen_floor = (plane_depth < nearest_other - 0.05) & (plane_depth < 4.0)
    assert seen_floor.mean() > 0.1
    assert not np.any(seen_floor & ~floor)


def test_close_is_idempotent(fig10):
    w = World(fig10)
    cid = w.client
    w.close()
    w.close()
    assert not p.isConnected(physicsClientId=cid)


def _visible_closet_points(world, viewpoints, height_m=1.4, n_rays=720):
    """Count ray samples that enter the closet from the viewpoints (walls block at 1.4 m)."""
    ang = np.linspace(-np.pi, np.pi, n_rays, endpoint=False)
    inner = [(x + (0.03 if x < 5 else -0.03), y + (0.03 if y < 5 else -0.03)) for x, y in CLOSET]
    count = 0
    for vx, vy in viewpoints:
        starts = [[vx, vy, height_m]] * n_rays
        ends = [[vx + 10 * np.cos(a), vy + 10 * np.sin(a), height_m] for a in ang]
        hits = p.rayTestBatch(starts, ends, collisionFilterMask=SENSOR_RAY_MASK,
                              physicsClientId=world.client)
        frac = np.array([h[2] for h in hits])
        steps = np.linspace(0, 1, 200)[None, :] * frac[:, None] * 10.0
        xs = vx + np.cos(ang)[:, None] * steps
        ys = vy + np.sin(ang)[:, None] * steps
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
        count += int(geo.points_in_polygon(pts, inner).sum())
    return count


def test_closet_hidden_from_start_and_object_viewpoints(fig10_world, fig10):
    world, robot = fig10_world
    assert _visible_closet_points(world, [fig10.robot.start_m]) == 0
    assert _visible_closet_points(world, [fig10.robot.start_m], height_m=0.3) == 0  # the LRF
    # every free position within the 3 m recognisable range of an object (0.25 m grid),
    # outside the closet and its corridor (x > 5.95 is where the robot must go to see in)
    free_views = []
    for x in np.arange(0.3, 5.9, 0.25):
        for y in np.arange(0.3, 5.3, 0.25):
            if geo.point_in_polygon((x, y), CLOSET) or (x > 4.0 and y > 3.0):
                continue
            near = any(np.hypot(x - o.position_m[0], y - o.position_m[1]) <= 3.0
                       for o in fig10.objects)
            if near and min(geo.point_rect_distance_m((x, y), o.corners_m)
                            for o in world.obstacles) > 0.3:
                free_views.append((x, y))
    assert len(free_views) > 100
    assert _visible_closet_points(world, free_views) == 0
    # ...but it is visible once the robot stands in the corridor in front of the doorway
    assert _visible_closet_points(world, [(6.45, 4.9)]) > 1000
    area = abs(geo.polygon_area_m2(CLOSET))
    assert area == pytest.approx(4.0, abs=0.01)


def test_texture_files_are_gone_once_built_and_objects_stay_textured(fig10):
    """PyBullet keeps loaded textures in memory, so a World leaves no files behind even if
    its process is killed before close(); the objects still render with their photos."""
    with World(fig10) as w:
        assert not w._tmpdir.exists()
        obj = w.objects[0]
        cx, cy, cz = obj.center_m
        view = p.computeViewMatrix([cx + 0.8, cy + 0.3, cz + 0.5], [cx, cy, cz], [0, 0, 1],
                                   physicsClientId=w.client)
        proj = p.computeProjectionMatrixFOV(60, 1.0, 0.05, 10.0, physicsClientId=w.client)
        _, _, rgba, _, seg = p.getCameraImage(128, 128, view, proj,
                                             renderer=p.ER_TINY_RENDERER,
                                             physicsClientId=w.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(128, 128, 4)[:, :, :3]
        on_obj = np.asarray(seg).reshape(128, 128) == obj.body_id
        assert on_obj.sum() > 500
        assert rgb[on_obj].astype(float).std(axis=0).max() > 20.0  # a photo, not a flat box
