"""SimRobot motion in sim time, path refusal, determinism, odometry."""

from __future__ import annotations

import math
import os

import numpy as np
import pybullet as p
import pytest

from sim.robot import PathRefused, SimClock, SimRobot, _c_stdout_silenced
from sim.scenario import load_scenario
from sim.world import World


def test_move_takes_distance_over_speed_and_ends_at_goal(fresh_robot):
    r = fresh_robot
    v = r.spec.v_robot_m_s
    t0 = r.clock.now_s
    states = list(r.step_along([(3.03, 2.75)]))  # straight ahead: no turning
    d = 3.03 - 0.5
    assert r.clock.now_s - t0 == pytest.approx(d / v, abs=1e-9)
    assert r.pose == pytest.approx((3.03, 2.75, 0.0))
    assert states[-1].pose == r.pose and not states[-1].moving
    dts = np.diff([t0] + [s.t_s for s in states[:-1]])
    assert np.all(dts <= r.dt_s + 1e-12) and np.allclose(dts[:-1], r.dt_s)
    assert states[-1].distance_m == pytest.approx(d)
    # the humanoid body follows the pose
    pos, _ = p.getBasePositionAndOrientation(r.body_id, physicsClientId=r.client)
    assert pos[:2] == pytest.approx((3.03, 2.75))


def test_turning_then_walking_time(fresh_robot):
    r = fresh_robot
    t0 = r.clock.now_s
    list(r.step_along([(0.5, 1.25)]))  # turn -90 deg, walk 1.5 m
    expected = (math.pi / 2) / r.spec.yaw_rate_rad_s + 1.5 / r.spec.v_robot_m_s
    assert r.clock.now_s - t0 == pytest.approx(expected, abs=1e-9)
    assert r.pose == pytest.approx((0.5, 1.25, -math.pi / 2))
    t1 = r.clock.now_s
    list(r.rotate_to(0.0))
    assert r.clock.now_s - t1 == pytest.approx((math.pi / 2) / r.spec.yaw_rate_rad_s)
    t2 = r.clock.now_s
    states = list(r.wait(2.55))
    assert r.clock.now_s - t2 == pytest.approx(2.55) and len(states) == 26
    assert r.pose == pytest.approx((0.5, 1.25, 0.0))


def test_multi_waypoint_path_around_the_closet(fresh_robot):
    r = fresh_robot
    path = [(3.5, 2.6), (6.45, 2.6), (6.45, 4.9), (5.0, 4.9)]  # into the closet
    assert r.plan_check(path) is None
    list(r.step_along(path))
    assert r.pose[:2] == pytest.approx((5.0, 4.9))


def test_stopping_mid_path_leaves_the_robot_there(fresh_robot):
    r = fresh_robot
    for s in r.step_along([(4.5, 2.75)]):
        if s.t_s >= 4.0 - 1e-9:
            break
    assert r.clock.now_s == pytest.approx(4.0)
    assert r.pose[0] == pytest.approx(0.5 + 4.0 * r.spec.v_robot_m_s)


@pytest.mark.parametrize(
    ("path", "reason"),
    [
        ([(5.0, 4.0)], "walls[0]"),  # through the closet wall
        ([(3.0, 2.75), (3.0, 4.3), (5.0, 4.3)], "walls[0]"),
        ([(3.9, 1.5), (3.9, 0.7)], "furniture[1]"),  # into A's table
        ([(float("nan"), 2.0)], "not finite"),
        ([(1.0, float("inf"))], "not finite"),
        ([(8.0, 2.0)], "outside the room"),
        ([(-1.0, 2.75)], "outside the room"),  # out of the door
        ([], "empty"),
        ([(1.0, 2.0, 3.0)], "shape"),
        ("nonsense", "points"),
        ([(6.95, 2.75)], "outline"),  # too close to the far wall
    ],
)
def test_bad_paths_are_refused_and_robot_does_not_move(fresh_robot, path, reason):
    r = fresh_robot
    before, t_before = r.pose, r.clock.now_s
    msg = r.plan_check(path)
    assert msg is not None and reason in msg, msg
    with pytest.raises(PathRefused) as info:
        list(r.step_along(path))
    assert reason in info.value.reason
    assert r.pose == before and r.clock.now_s == t_before


def test_bad_scalar_inputs(fresh_robot):
    r = fresh_robot
    with pytest.raises(PathRefused):
        list(r.rotate_to(float("nan")))
    with pytest.raises(ValueError):
        list(r.wait(-1.0))
    with pytest.raises(ValueError):
        r.set_pan(float("inf"))
    with pytest.raises(PathRefused):
        list(r.step_along([(1.0, 2.75)], dt_s=0.0))
    with pytest.raises(ValueError):
        SimClock().advance(float("nan"))
    with pytest.raises(TypeError):
        SimRobot(r.world, 7)  # type: ignore[arg-type]


def _run(seed: int, drift: float = 0.0):
    s = load_scenario("paper_fig10")
    if drift:
        from dataclasses import replace

        s = s.with_mission(sensors=replace(s.sensors, odometry=replace(s.sensors.odometry,
                                                                   drift_sigma_per_m=drift)))
    with World(s) as w:
        r = SimRobot(w, np.random.default_rng(seed))
        scans, odoms = [], []
        for st in r.step_along([(2.0, 2.75), (2.0, 2.0)]):
            odoms.append(st.odom_pose)
            if len(odoms) % 10 == 0:
                scans.append(r.scan())
        rgb, depth = r.render(pan_rad=-0.5)
        return np.array(scans), np.array(odoms), rgb, depth, r.pose


def test_same_seed_gives_identical_sensor_data():
    a, b, c = _run(3), _run(3), _run(4)
    for x, y in zip(a[:4], b[:4], strict=True):
        assert np.array_equal(x, y)
    assert a[4] == b[4]
    assert not np.array_equal(a[0], c[0])  # another seed: other noise
    assert np.array_equal(a[2], c[2])  # the rgb image itself is noise-free
    assert not np.array_equal(a[3], c[3])


def test_odometry_drift():
    scans, odoms, _, _, true = _run(5)
    assert odoms[-1] == pytest.approx(true)  # no drift configured: perfect odometry
    _, d1, _, _, true1 = _run(5, drift=0.05)
    _, d2, *_ = _run(5, drift=0.05)
    assert np.array_equal(d1, d2)
    err = np.hypot(d1[-1][0] - true1[0], d1[-1][1] - true1[1])
    assert 1e-4 < err < 0.5


def test_construction_writes_nothing_to_stdout(fig10, capfd):
    """The URDF loader's b3Warning lines (printed from C) are silenced; fd 1 works after."""
    with World(fig10, texture_px=32) as w:
        capfd.readouterr()
        SimRobot(w, np.random.default_rng(0))
        out, _ = capfd.readouterr()
        assert out == ""
        os.write(1, b"still here\n")  # the C-level stdout is restored
        print("and here")
        assert capfd.readouterr().out == "still here\nand here\n"


def test_stdout_restored_when_the_silenced_block_raises(capfd):
    capfd.readouterr()
    with pytest.raises(RuntimeError), _c_stdout_silenced():
        os.write(1, b"swallowed\n")
        raise RuntimeError("boom")
    os.write(1, b"visible\n")
    assert capfd.readouterr().out == "visible\n"
