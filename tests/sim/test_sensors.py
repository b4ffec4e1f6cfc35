"""LRF and head camera against ground truth: geometry, noise model, bearings, sharpness."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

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


@pytest.mark.parametrize("subsample", [1, 2])
def test_look_around_sees_all_classes_at_true_bearings(fig10_world, fig10, subsample):
    """Every class's blob at its true bearing, in full frames and in those drawn at half
    size and scaled up (robot_io's frames on the move)."""
    world, robot = fig10_world
    info = robot.camera_info()
    seen = {}
    for pan_deg in range(-90, 91, 30):
        pan = math.radians(pan_deg)
        frame = robot.render_frame(pan_rad=pan, subsample=subsample)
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


def test_a_subsampled_frame_is_the_full_frame_at_half_detail(fig10_world):
    """A frame drawn at 1/2 and scaled up keeps the camera's size, the objects' pixels and
    metric depth: same segmentation almost everywhere, depth within noise of the full
    frame's, each value a depth the half-size camera saw (2x2 blocks), noise model kept."""
    world, robot = fig10_world
    k = world.scenario.sensors.camera.depth_noise_k
    poses = [(2.0, 2.75, 0.0), (4.5, 3.0, 2.4)]
    for obj in world.object_poses():  # each object from 2 m, face-on
        poses += [viewpoint_for_face(obj, f, 2.0)[0] for f in range(4)
                  if robot.pose_problem(viewpoint_for_face(obj, f, 2.0)[0][:2]) is None][:1]
    objects_seen = 0
    for pose in poses:
        full = robot.camera.render(pose, 0.0, None, rng=None)
        half = robot.camera.render(pose, 0.0, None, rng=None, subsample=2)
        assert half.rgb.shape == full.rgb.shape and half.rgb.dtype == np.uint8
        assert half.depth_m.shape == full.depth_m.shape and half.depth_m.dtype == np.float32
        d = half.depth_m
        assert np.array_equal(d[0::2, 0::2], d[1::2, 1::2], equal_nan=True)
        assert np.mean(half.segmentation == full.segmentation) > 0.98
        for o in world.object_poses():
            a, b = full.segmentation == o.body_id, half.segmentation == o.body_id
            if a.sum() >= 200:
                objects_seen += 1
                assert (a & b).sum() / (a | b).sum() > 0.9, o.id
        assert np.mean(np.isfinite(full.depth_m) == np.isfinite(d)) > 0.98
        both = np.isfinite(full.depth_m) & np.isfinite(d)
        assert float(np.median(np.abs(full.depth_m[both] - d[both]))) < 0.02
        assert float(np.mean(np.abs(full.rgb.astype(int) - half.rgb.astype(int)))) < 3.0
        noisy = robot.camera.render(pose, 0.0, None, np.random.default_rng(3), subsample=2)
        fin = np.isfinite(d)
        ratio = (noisy.depth_m[fin] - d[fin]) / (k * d[fin].astype(float) ** 2)
        assert np.std(ratio[0::4]) == pytest.approx(1.0, rel=0.1)
    assert objects_seen >= 3
