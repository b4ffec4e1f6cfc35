"""LRF and head camera against ground truth: geometry, noise model, bearings, sharpness."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from sim.sensors import DETAIL_MARGIN_PX, HeadCamera, merge_rects
from sim.textures import CLASS_COLOURS, face_texture
from sim.viewpoints import viewpoint_for_face


def _expected_ranges(world, lrf, pose, ray_cast):
    obstacles = [o.corners_m for o in world.obstacles_at(lrf.spec.height_m)]
    ang = lrf.angles_rad + pose[2]
    return ray_cast(obstacles, np.asarray(pose[:2]), ang, lrf.spec.range_max_m)


@pytest.mark.parametrize("pose", [(0.5, 2.75, 0.0), (2.0, 2.0, 0.7), (6.45, 4.5, -2.0)])
def test_lrf_matches_room_geometry(fig10_world, pose, ray_cast):
    world, robot = fig10_world
    lrf = robot.lrf
    assert lrf.angles_rad.size == 1081
    assert lrf.angle_min_rad == pytest.approx(-math.radians(135))
    assert lrf.angle_max_rad == pytest.approx(math.radians(135))
    expected = _expected_ranges(world, lrf, pose, ray_cast)
    true = lrf.true_ranges(pose)
    noisy = robot.scan(pose)
    assert np.mean(np.isinf(true) == np.isinf(expected)) > 0.995
    fin = np.isfinite(expected) & np.isfinite(true)
    # beams grazing a corner exactly (a wall end, a 5 cm table leg) may hit either edge or
    # miss: allow a handful, and measure the noise on the beams that agree
    agree = np.abs(true[fin] - expected[fin]) < 2e-3
    assert np.mean(agree) > 0.995
    sigma = world.scenario.sensors.lrf.noise_sigma_m
    err = noisy[fin] - expected[fin]
    assert np.mean(np.abs(err) < 4 * sigma + 2e-3) > 0.995
    assert np.std(err[agree]) == pytest.approx(sigma, rel=0.15)
    assert noisy.dtype == np.float32


def test_lrf_conventions_and_no_self_hits(fig10_world):
    world, robot = fig10_world
    lrf = robot.lrf
    # robot (with its legs at the LRF height) standing at the start: nothing closer than walls
    ranges = robot.scan()
    assert np.all(np.isfinite(ranges))
    assert np.min(ranges) > 0.5
    # facing out of the door: the middle beams see nothing within range_max -> +inf
    out = lrf.true_ranges((0.5, 2.75, math.pi))
    mid = np.abs(lrf.angles_rad) < math.radians(10)
    assert np.all(np.isposinf(out[mid]))
    # 5 cm from a wall: the beam towards it is below range_min -> -inf
    close = lrf.true_ranges((3.0, 0.05, 0.0))
    assert np.isneginf(close[np.argmin(np.abs(lrf.angles_rad + math.pi / 2))])
    finite = close[np.isfinite(close)]
    assert finite.min() >= lrf.spec.range_min_m and finite.max() <= lrf.spec.range_max_m
    for bad in [(np.nan, 0, 0), (1, 2), "xy", (1, 2, np.inf)]:
        with pytest.raises(ValueError):
            lrf.true_ranges(bad)


def test_a_static_world_lrf_casts_a_repeated_pose_once(fig10, monkeypatch):
    """robot_io's world is static but for the robot: a scan from the previous scan's pose
    reuses its true ranges (noise still drawn per scan), a new pose casts again, and the
    scans equal those of an LRF that casts every time."""
    import pybullet as pb

    from sim.robot import SimRobot
    from sim.world import World

    with World(fig10) as world:
        cached = SimRobot(world, np.random.default_rng(5))
        plain = SimRobot(world, np.random.default_rng(5))
        cached.lrf.static_world = True
        casts = []
        real = pb.rayTestBatch
        monkeypatch.setattr(pb, "rayTestBatch", lambda *a, **k: casts.append(1) or real(*a, **k))
        poses = [(2.0, 2.0, 0.3), (2.0, 2.0, 0.3), (2.0, 2.0, 0.3), (2.0, 2.1, 0.3)]
        a = [cached.lrf.scan(q, cached._rng_lrf) for q in poses]
        assert len(casts) == 2  # the repeated pose was cast once
        b = [plain.lrf.scan(q, plain._rng_lrf) for q in poses]
        assert len(casts) == 2 + len(poses)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)
        assert not np.array_equal(a[0], a[1])  # fresh noise on the repeated pose
        kept = cached.lrf.true_ranges(poses[-1])
        kept[:] = 0.0  # a caller's copy: the kept ranges are not changed through it
        assert np.array_equal(cached.lrf.true_ranges(poses[-1]),
                              plain.lrf.true_ranges(poses[-1]))


def test_camera_info(fig10_world):
    _, robot = fig10_world
    info = robot.camera_info()
    assert (info.width_px, info.height_px) == (640, 480)
    assert info.fx == pytest.approx(320 / math.tan(math.radians(30)))
    assert info.fy == info.fx and (info.cx, info.cy) == (319.5, 239.5)
    assert math.degrees(info.vfov_rad) == pytest.approx(46.83, abs=0.01)
    assert len(info.k) == 9 and len(info.p) == 12


def _class_mask(rgb, cls):
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    ref = cv2.cvtColor(np.uint8([[CLASS_COLOURS[cls]]]), cv2.COLOR_RGB2HSV)[0, 0]
    dh = np.abs(hsv[..., 0].astype(int) - int(ref[0]))
    dh = np.minimum(dh, 180 - dh)
    return (dh <= 6) & (hsv[..., 1] >= 60) & (hsv[..., 2] >= 40)


@pytest.mark.parametrize("detail", [True, False])
def test_look_around_sees_all_classes_at_true_bearings(fig10_world, fig10, detail):
    """Every class's blob at its true bearing, in frames drawn in levels of detail (the
    robot's camera) and in frames drawn whole at full size."""
    world, robot = fig10_world
    info = robot.camera_info()
    camera = robot.camera if detail else HeadCamera(robot.camera.spec, world.client)
    seen = {}
    for pan_deg in range(-90, 91, 30):
        pan = math.radians(pan_deg)
        frame = camera.render(robot.pose, pan, None, np.random.default_rng(pan_deg + 90))
        assert frame.rgb.shape == (info.height_px, info.width_px, 3)
        for o in world.object_poses():
            mask = _class_mask(frame.rgb, o.class_name)
            n, labels, stats, cents = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
            if n < 2:
                continue
            big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            if stats[big, cv2.CC_STAT_AREA] < 200:
                continue
            x0, w = stats[big, cv2.CC_STAT_LEFT], stats[big, cv2.CC_STAT_WIDTH]
            if x0 <= 0 or x0 + w >= info.width_px:  # cut by the image border
                continue
            uv, z = frame.camera_pose.project(info, np.array([o.center_m]))
            assert z[0] > 0
            blob_bearing = pan - math.atan((cents[big][0] - info.cx) / info.fx)
            true_bearing = pan - math.atan((uv[0, 0] - info.cx) / info.fx)
            # the blob is the object's own pixels (segmentation agrees)
            assert np.mean(frame.segmentation[labels == big] == o.body_id) > 0.95
            seen[o.id] = (blob_bearing, true_bearing, pan_deg)
    assert set(seen) == {"A", "B", "C"}
    for oid, (blob, true, _) in seen.items():
        assert abs(math.degrees(blob - true)) < 2.0, (oid, seen[oid])
        o = next(x for x in fig10.objects if x.id == oid)
        geo_bearing = math.atan2(o.position_m[1] - 2.75, o.position_m[0] - 0.5)
        assert abs(math.degrees(true - geo_bearing)) < 2.0


def _sift_inliers(img, ref):
    sift = cv2.SIFT_create()
    kq, dq = sift.detectAndCompute(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), None)
    kr, dr = sift.detectAndCompute(cv2.cvtColor(ref, cv2.COLOR_RGB2GRAY), None)
    good = [m for m, n in cv2.BFMatcher().knnMatch(dq, dr, k=2) if m.distance < 0.75 * n.distance]
    if len(good) < 4:
        return 0, None
    src = np.float32([kq[m.queryIdx].pt for m in good])
    dst = np.float32([kr[m.trainIdx].pt for m in good])
    h, mask = cv2.findHomography(src, dst, cv2.RANSAC, 5.0)
    return int(mask.sum()), h


@pytest.mark.parametrize("oid", ["A", "B", "C"])
def test_face_texture_sharp_at_one_metre(fig10_world, oid):
    world, robot = fig10_world
    obj = next(o for o in world.object_poses() if o.id == oid)
    free = [f for f in range(4) if robot.pose_problem(viewpoint_for_face(obj, f, 1.0)[0][:2])
            is None]
    assert free, "no free viewpoint 1 m in front of any side face"
    face = free[0]
    pose, tilt = viewpoint_for_face(obj, face, 1.0)
    frame = robot.render_frame(pose=pose, pan_rad=0.0, tilt_rad=tilt)
    cv2.imwrite(f"/tmp/sim_face_{oid}{face}_1m.png", frame.rgb[:, :, ::-1])
    ref = face_texture(obj.class_name, face)
    n, h = _sift_inliers(frame.rgb, ref)
    assert n >= 50
    assert np.linalg.det(h[:2, :2]) > 0  # not mirrored
    # the face is upright: the image point above the face centre maps above it in the texture
    info = robot.camera_info()
    centre = np.array([[info.cx, info.cy, 1.0], [info.cx, info.cy - 40, 1.0]]) @ h.T
    centre = centre[:, :2] / centre[:, 2:]
    assert centre[1, 1] < centre[0, 1]
    # a wrong class's texture does not match
    other = "B" if obj.class_name != "B" else "A"
    assert max(_sift_inliers(frame.rgb, face_texture(other, f))[0] for f in range(6)) < 12
    # depth at the image centre: the face, ~1 m away along the optical axis
    z = float(np.median(frame.depth_m[230:250, 310:330]))
    assert z == pytest.approx(1.0 / math.cos(tilt), abs=0.08)


def test_depth_noise_model(fig10_world):
    """The robot's frames (levels of detail) carry the stereo noise model on every pixel."""
    world, robot = fig10_world
    pose = (2.0, 2.75, 0.0)
    clean = robot.camera.render(pose, 0.0, None, rng=None).depth_m
    noisy = robot.render(pose=pose, pan_rad=0.0)[1]
    fin = np.isfinite(clean)
    assert np.array_equal(fin, np.isfinite(noisy))
    k = world.scenario.sensors.camera.depth_noise_k
    z = clean[fin].astype(float)
    ratio = (noisy[fin] - z) / (k * z**2)
    assert np.std(ratio) == pytest.approx(1.0, rel=0.05)
    assert abs(np.mean(ratio)) < 0.02
    # the depth is metric: the floor pixel row under the camera matches the geometry
    info = robot.camera_info()
    tilt = math.radians(world.scenario.sensors.camera.tilt_deg)
    v = info.height_px - 1
    ray_down = math.atan((v - info.cy) / info.fy) - tilt  # angle below horizontal
    floor_range = world.scenario.sensors.camera.height_m / math.sin(ray_down)
    z_expected = floor_range * math.cos(math.atan((v - info.cy) / info.fy))
    assert float(np.median(clean[v, 300:340])) == pytest.approx(z_expected, rel=0.01)


def test_a_frame_without_segmentation_has_the_same_pixels(fig10_world):
    """robot_io's frames skip the segmentation mask: RGB and (noisy) depth are unchanged."""
    _, robot = fig10_world
    for pose in ((2.0, 2.75, 0.0), (4.5, 3.0, 2.4), (6.0, 5.0, -2.0)):
        with_seg = robot.camera.render(pose, 0.3, None, np.random.default_rng(5))
        without = robot.camera.render(pose, 0.3, None, np.random.default_rng(5),
                                      segmentation=False)
        assert np.array_equal(with_seg.rgb, without.rgb)
        assert np.array_equal(with_seg.depth_m, without.depth_m)
        assert (with_seg.segmentation >= 0).any() and (without.segmentation == -1).all()


def test_a_scan_cast_on_several_threads_has_the_same_ranges(fig10_world, monkeypatch):
    """Bullet casts each ray alone: LRF_RAY_THREADS changes the speed, not one range."""
    import sim.sensors as sensors

    _, robot = fig10_world
    poses = [(1.0 + 0.37 * k, 1.2 + 0.29 * k, -3.0 + 0.6 * k) for k in range(10)]
    threaded = [robot.lrf.true_ranges(q) for q in poses]
    monkeypatch.setattr(sensors, "LRF_RAY_THREADS", 1)
    single = [robot.lrf.true_ranges(q) for q in poses]
    assert sensors.LRF_RAY_THREADS == 1 and all(
        np.array_equal(a, b) for a, b in zip(threaded, single, strict=True))



def _views(world, robot):
    """Poses that see the room, and each box from 1 m and 2.5 m."""
    poses = [robot.pose, (3.0, 3.0, 2.5), (6.0, 2.5, -2.0), (4.0, 4.0, 0.0)]
    for obj in world.object_poses():
        for dist_m in (1.0, 2.5):
            free = [viewpoint_for_face(obj, f, dist_m)[0] for f in range(4)]
            poses += [q for q in free if robot.pose_problem(q[:2]) is None][:1]
    return [(q, pan) for q in poses for pan in (0.0, 0.5, -0.5)]


def test_levels_of_detail_keep_the_boxes_pixels(fig10_world):
    """A frame drawn in levels of detail has the full-size frame's pixels on every box (up
    to a texel's rounding at a few pixels) and its depth there; only the flat-coloured
    surfaces around them were drawn at half size (2x2 blocks of depth), which changes the
    picture by less than a grey level on average."""
    world, robot = fig10_world
    boxes = [o.body_id for o in world.object_poses()]
    assert robot.camera.detail_bodies == tuple(boxes)
    assert robot.camera.spec.background_subsample == 2
    full_camera = HeadCamera(robot.camera.spec, world.client)
    in_detail = 0
    for pose, pan in _views(world, robot):
        lod, full = robot.camera.render(pose, pan), full_camera.render(pose, pan)
        rects = robot.camera.detail_rects(robot.camera.pose(pose, pan))
        on_box = np.isin(full.segmentation, boxes)
        assert np.array_equal(lod.segmentation[on_box], full.segmentation[on_box])
        differ = np.any(lod.rgb != full.rgb, axis=2)
        assert differ[on_box].sum() <= max(30, 0.001 * on_box.sum())
        # the depth buffer to a float32 ulp (1e-5 m per ulp at 4 m; stereo steps are cm)
        assert np.allclose(lod.depth_m[on_box], full.depth_m[on_box], rtol=1e-4, atol=1e-4)
        assert float(np.mean(np.abs(lod.rgb.astype(int) - full.rgb.astype(int)))) < 1.0
        assert np.mean(lod.segmentation == full.segmentation) > 0.98
        if rects is None:  # drawn whole: a box reaching behind the camera or filling it
            assert np.array_equal(lod.rgb, full.rgb)
            continue
        in_detail += 1
        outside = np.ones(on_box.shape, dtype=bool)
        for u0, v0, u1, v1 in rects:
            outside[v0:v1, u0:u1] = False
            assert (u1 - u0) * (v1 - v0) > 0
        assert not (on_box & outside).any()  # every box pixel was drawn at full size
        d = lod.depth_m
        block = (outside[0::2, 0::2] & outside[1::2, 1::2] & outside[0::2, 1::2]
                 & outside[1::2, 0::2])  # 2x2 blocks wholly drawn at half size
        assert block.mean() > 0.3
        assert np.array_equal(d[0::2, 0::2][block], d[1::2, 1::2][block])
        assert np.array_equal(d[0::2, 0::2][block], d[1::2, 0::2][block])
    assert in_detail >= 10


def test_detail_rectangles_merge_until_none_overlaps():
    assert merge_rects([]) == []
    assert merge_rects([(0, 0, 10, 10), (20, 20, 30, 30)]) == [(0, 0, 10, 10), (20, 20, 30, 30)]
    assert merge_rects([(0, 0, 10, 10), (5, 5, 15, 15)]) == [(0, 0, 15, 15)]
    assert merge_rects([(10, 0, 20, 10), (0, 0, 10, 10)]) == [(10, 0, 20, 10), (0, 0, 10, 10)]
    # a merge can make the result overlap a third one
    assert merge_rects([(0, 0, 10, 10), (8, 0, 20, 10), (18, 0, 30, 10)]) == [(0, 0, 30, 10)]
    assert DETAIL_MARGIN_PX > 0


def test_a_box_is_drawn_in_detail_where_it_can_appear(fig10_world):
    """box_rect: None for a box behind the camera, or beside it (half behind the camera
    plane, outside the field of view: once a reason to draw the whole frame); a rectangle
    holding the projection of a box in view, and of the part in front of the near plane of
    a box that reaches behind it."""
    world, robot = fig10_world
    cam = robot.camera
    pose = cam.pose((2.0, 2.75, 0.0), 0.0, 0.0)  # eye at x 2.12, looking along +x, level
    eye = pose.eye_m

    def box(dx, dy, dz, half=0.2):
        c = eye + np.array([dx, dy, dz])
        return cam.box_rect(pose, c - half, c + half)

    assert box(-2.0, 0.0, 0.0) is None  # behind
    assert box(0.0, 2.0, 0.0) is None  # beside, straddling the camera plane
    assert box(0.1, -3.0, 0.0) is None  # ahead of the camera plane, out of view on the right
    u0, v0, u1, v1 = box(2.0, 0.0, 0.0)  # straight ahead, 2 m: about 0.4 * 554 / 2 px wide
    info = cam.info
    assert u0 < info.cx < u1 and v0 < info.cy < v1
    assert 100 + 2 * DETAIL_MARGIN_PX <= u1 - u0 <= 130 + 2 * DETAIL_MARGIN_PX
    near = box(0.0, 0.0, 0.0, half=0.3)  # around the eye: the whole frame
    assert near == (0, 0, info.width_px, info.height_px)


@pytest.mark.parametrize("seed", [7003, 1234])
def test_levels_of_detail_on_generated_rooms(seed):
    """Random views of generated rooms: the boxes' pixels are the full-size frame's, and a
    frame is rarely drawn whole (only when boxes fill half of it)."""
    from sim.random_room import generate_room
    from sim.robot import SimRobot
    from sim.world import World

    scenario = generate_room(seed)
    rng = np.random.default_rng(seed)
    with World(scenario) as world:
        robot = SimRobot(world, np.random.default_rng(0))
        full_camera = HeadCamera(robot.camera.spec, world.client)
        boxes = [o.body_id for o in world.object_poses()]
        outline = np.asarray(scenario.room.outline_m)
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        views = whole = 0
        while views < 12:
            q = (*rng.uniform(lo, hi), float(rng.uniform(-np.pi, np.pi)))
            if robot.pose_problem(q[:2]) is not None:
                continue
            views += 1
            lod, full = robot.camera.render(q), full_camera.render(q)
            whole += robot.camera.detail_rects(robot.camera.pose(q)) is None
            on_box = np.isin(full.segmentation, boxes)
            assert np.array_equal(lod.segmentation[on_box], full.segmentation[on_box])
            differ = np.any(lod.rgb != full.rgb, axis=2)
            assert differ[on_box].sum() <= max(30, 0.001 * on_box.sum())
        assert whole <= 2
