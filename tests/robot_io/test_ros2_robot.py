"""robot_io's ros2 backend end to end: the emulated ROS 2 robot, robot_io and the mapper as
separate processes on a private Zenoh hub; the robot on domain 1, our contract on domain 0.

Checked against the emulator's ground truth: a move ends within 0.1 m of its goal, a look
around takes one frame per heading (pixels equal to the emulator's rendering at the /tf
pose), republished scans keep the robot's stamps and equal the analytic scan at their /tf
pose, the mapper's map matches the room. Stops: e-stop, the node's watchdog when the commander
is killed (zero twist at the robot within 0.5 s), and every robot fault (odometry jump, stale,
out-of-order and jumping stamps, silent odometry or scan, the cmd_vel subscriber gone) stops
the robot with zero twists and a FAILED status naming the reason.
"""

from __future__ import annotations

import json
import math
import signal
import time

import numpy as np
import pytest

from services.bus import schema, stamps
from services.bus.tf_buffer import TfBuffer
from services.mapper.core.grid_map import from_ros_occupancy
from services.robot_io.path_follower import wrap_angle
from tests.ros2_emulator import world
from tests.ros2_emulator.client import DONE, FAILED, Watch, wait_until
from tests.ros2_emulator.rig import Rig

ROOM = world.Room()
V_MAX, W_MAX, A_MAX = 0.5, 1.5, 1.0


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory):
    r = Rig(tmp_path_factory.mktemp("ros2_robot"), mapper=True)
    try:
        yield r
    finally:
        r.close()


def tf_buffer(w: Watch) -> TfBuffer:
    buf = TfBuffer(max_history=100_000)
    for r in w.messages(schema.TF):
        buf.add_message(r.msg)
    return buf


def final(rig: Rig, cid: int, timeout_s: float = 30.0):
    try:
        return rig.watch.wait_final(cid, timeout_s)
    except TimeoutError:
        raise AssertionError(rig.output("robot_io")[-3000:]) from None


def test_move_reaches_the_goal_within_limits(rig: Rig) -> None:
    w = rig.watch
    t0 = time.time_ns()
    cid = w.move([(2.0, 1.0), (2.5, 2.0)], yaw_rad=math.pi / 2)
    st = final(rig, cid)
    assert st.state == DONE, st.reason
    assert [s.state for s in w.statuses(cid)] == [0, 1, 2]
    time.sleep(0.3)
    x, y, yaw = w.pose()
    error_m = math.hypot(x - 2.5, y - 2.0)
    print(f"move goal error {error_m:.3f} m, heading error {wrap_angle(yaw - math.pi / 2):.3f}")
    assert error_m < 0.1
    assert abs(wrap_angle(yaw - math.pi / 2)) < 0.1
    assert math.hypot(st.pose_x_m - x, st.pose_y_m - y) < 0.05  # status pose = robot's pose
    cmds = w.cmds_since(t0)
    vs = np.array([c["v"] for c in cmds])
    ws = np.array([c["w"] for c in cmds])
    ts = np.array([c["wall_ns"] for c in cmds]) / 1e9
    assert len(cmds) > 20 and np.all(np.abs(vs) <= V_MAX + 1e-9)
    assert np.all(np.abs(ws) <= W_MAX + 1e-9)
    # acceleration: changes bounded by a * dt (with 30 ms of transport jitter)
    assert np.all(np.abs(np.diff(vs)) <= A_MAX * (np.diff(ts) + 0.03) + 1e-6)
    assert cmds[-1]["v"] == 0.0 and cmds[-1]["w"] == 0.0
    assert w.truth_now()["cmd_rejected"] == 0  # every twist had a valid attachment


def test_republished_scans_keep_robot_stamps_and_poses(rig: Rig) -> None:
    w = rig.watch
    scans = [r.msg for r in w.messages(schema.SCAN)]
    assert len(scans) > 20
    stamps_ns = [stamps.to_ns(s.header.stamp) for s in scans]
    assert stamps_ns == sorted(stamps_ns) and len(set(stamps_ns)) == len(stamps_ns)
    assert abs(stamps_ns[-1] / 1e9 - time.time()) < 5  # the robot's wall-clock stamps
    buf = tf_buffer(w)
    for scan in scans[-40::4]:
        t = stamps.to_ns(scan.header.stamp)
        pose = buf.lookup("map", "laser", t)  # exact: a pose event at every scan stamp
        n = len(scan.ranges)
        expected = world.scan(ROOM, (pose.x_m, pose.y_m, pose.yaw_rad), scan.angle_min,
                              scan.angle_increment, n, scan.range_max)
        assert np.median(np.abs(np.asarray(scan.ranges) - expected)) < 0.01


def test_look_around_takes_one_frame_per_heading(rig: Rig) -> None:
    w = rig.watch
    start_ns = w.messages(schema.CLOCK)[-1].meta.source_ts_ns
    _, _, ref = w.pose()
    pans = [-1.0, 0.0, 1.0]
    cid = w.command("look_around", pan_rad=pans)
    st = final(rig, cid)
    assert st.state == DONE, st.reason
    time.sleep(0.3)
    images = [r.msg for r in w.messages(schema.IMAGE)
              if stamps.to_ns(r.msg.header.stamp) > start_ns]
    depths = {stamps.to_ns(r.msg.header.stamp): r.msg for r in w.messages(schema.DEPTH)}
    assert len(images) == len(pans)
    buf = tf_buffer(w)
    for img, pan in zip(images, pans, strict=True):
        t = stamps.to_ns(img.header.stamp)
        pose = buf.lookup("map", "camera", t)
        assert abs(wrap_angle(pose.yaw_rad - (ref + pan))) < 0.1
        truth_rgb, truth_depth = world.render(ROOM, (pose.x_m, pose.y_m, pose.yaw_rad),
                                              img.width, img.height)
        rgb = np.asarray(img.data).reshape(img.height, img.width, 3)
        same = np.mean(np.all(rgb == truth_rgb, axis=2))
        assert same > 0.9, f"only {same:.2f} of the pixels match the rendering at the /tf pose"
        depth = np.asarray(depths[t].data).view(np.float32).reshape(img.height, img.width)
        both = np.isfinite(depth) & np.isfinite(truth_depth)
        assert np.mean(both) > 0.5 and np.median(np.abs(depth - truth_depth)[both]) < 0.02
    assert stamps.to_ns(st.last_sensor_stamp) >= t  # consumers wait for the last frame


def test_mapper_maps_the_room_from_the_robot_scans(rig: Rig) -> None:
    """The mapper service, unchanged, on /scan + /tf republished from the emulator."""
    w = rig.watch
    wait_until(lambda: bool(w.messages(schema.MAP)), 10.0, "a /map")
    msg = w.messages(schema.MAP)[-1].msg
    info = msg.info
    occ = from_ros_occupancy(msg.data, info.width, info.height, info.resolution,
                             info.origin.position.x, info.origin.position.y)
    gx, gy = occ.geometry.centre_grids()
    x0, x1, y0, y1 = ROOM.box_bounds
    inside = (gx > 0) & (gx < ROOM.width_m) & (gy > 0) & (gy < ROOM.depth_m)
    in_box = (gx > x0) & (gx < x1) & (gy > y0) & (gy < y1)
    truth_free = inside & ~in_box
    # distance of each cell centre to the nearest wall or box face
    d_wall = np.minimum.reduce([np.abs(gx), np.abs(gx - ROOM.width_m), np.abs(gy),
                                np.abs(gy - ROOM.depth_m)])
    dx = np.maximum.reduce([x0 - gx, np.zeros_like(gx), gx - x1])
    dy = np.maximum.reduce([y0 - gy, np.zeros_like(gy), gy - y1])
    d_box = np.where(in_box, np.minimum.reduce([gx - x0, x1 - gx, gy - y0, y1 - gy]),
                     np.hypot(dx, dy))
    near_surface = np.minimum(np.where(inside, d_wall, 0.0), d_box) < 1.5 * info.resolution
    free, occupied = occ.free_mask(), occ.occupied_mask()
    free_precision = np.mean(truth_free[free])
    occupied_precision = np.mean(near_surface[occupied])
    coverage = np.mean(free[truth_free])
    box_seen = np.count_nonzero(occupied & (d_box < 1.5 * info.resolution))
    print(f"map: free precision {free_precision:.3f}, occupied precision "
          f"{occupied_precision:.3f}, free coverage {coverage:.2f}, box cells {box_seen}")
    assert free_precision > 0.99
    assert occupied_precision > 0.95
    assert coverage > 0.6
    assert box_seen > 10


def shuttle(rig: Rig) -> tuple[int, int]:
    """Start a move along y = 1 (towards the farther end) and wait until the robot drives;
    retries while the move is refused (recovering from the previous fault)."""
    w = rig.watch
    deadline = time.monotonic() + 10.0
    while True:
        x, _, _ = w.pose()
        goal = (1.2, 1.0) if x > 2.3 else (3.4, 1.0)
        t0 = time.time_ns()
        cid = w.move([goal])
        try:
            wait_until(lambda c=cid: abs(w.truth_now()["v"]) > 0.1 or any(
                s.state == FAILED for s in w.statuses(c)), 5.0, "the robot to drive")
        except TimeoutError:
            raise AssertionError(rig.output("robot_io")[-3000:]) from None
        failed = [s for s in w.statuses(cid) if s.state == FAILED]
        if not failed:
            return cid, t0
        refused = not any(s.state == 0 for s in w.statuses(cid))  # by check: never accepted
        assert refused, failed[0].reason
        assert time.monotonic() < deadline, failed[0].reason
        time.sleep(0.3)


def assert_stopped_after(rig: Rig, since_ns: int) -> None:
    """A zero twist reached the robot after ``since_ns`` and the robot stands still."""
    w = rig.watch
    wait_until(lambda: any(c["v"] == 0.0 and c["w"] == 0.0 for c in w.cmds_since(since_ns)),
               2.0, "a zero twist")
    wait_until(lambda: w.truth_now()["v"] == 0.0, 1.0, "the robot to stop")
    cmds = w.cmds_since(since_ns)
    assert cmds[-1]["v"] == 0.0 and cmds[-1]["w"] == 0.0


def test_estop_halts_the_robot(rig: Rig) -> None:
    w = rig.watch
    cid, _ = shuttle(rig)
    t = time.time_ns()
    w.estop(True)
    st = final(rig, cid)
    assert st.state == FAILED and "e-stop" in st.reason
    assert_stopped_after(rig, t)
    latency_s = (w.cmds_since(t)[0]["wall_ns"] - t) / 1e9
    print(f"e-stop -> zero twist at the robot: {latency_s:.3f} s")
    refused = final(rig, w.move([(2.0, 1.0)]))
    assert refused.state == FAILED and "e-stop" in refused.reason
    w.estop(False)
    time.sleep(0.2)


def test_watchdog_stops_the_robot_when_the_commander_dies(rig: Rig) -> None:
    """A planner-like process sends a move and heartbeats; SIGKILLed mid-move, the robot gets
    a zero twist within 0.5 s (robot_io --watchdog-s 0.3)."""
    w = rig.watch
    rig.heartbeats(False)  # only the commander keeps robot_io's watchdog fed
    try:
        x, _, _ = w.pose()
        goal = "1.2,1.0" if x > 2.3 else "3.4,1.0"
        commander = rig.start("commander", "tests.ros2_emulator.commander", "--path", goal)
        wait_until(lambda: abs(w.truth_now()["v"]) > 0.2, 20.0, "the commanded move")
        time.sleep(0.3)
        assert commander.poll() is None, rig.output("commander")
        kill_ns = time.time_ns()
        commander.send_signal(signal.SIGKILL)
        commander.wait(5)
        wait_until(lambda: any(c["v"] == 0.0 for c in w.cmds_since(kill_ns)), 3.0,
                   "a zero twist after the kill")
        first_zero = next(c for c in w.cmds_since(kill_ns) if c["v"] == 0.0 and c["w"] == 0.0)
        latency_s = (first_zero["wall_ns"] - kill_ns) / 1e9
        print(f"watchdog: commander killed -> zero twist at the robot after {latency_s:.3f} s")
        assert latency_s < 0.5
        assert_stopped_after(rig, kill_ns)
        st = final(rig, 1)
        assert st.state == FAILED and "watchdog" in st.reason
        sent = json.loads(rig.output("commander").splitlines()[-1])
        assert sent["sent"] == 1
    finally:
        rig.heartbeats(True)


FAULTS = {
    # undoing the jump is a jump too: reported once while idle (command 0)
    "odom_jump": ([{"op": "jump", "dx_m": 1.0}], "odometry jumped", [{"op": "jump", "dx_m": -1.0}]),
    "out_of_order": ([{"op": "backstep", "stream": "odom", "s": 0.2}], "out-of-order", []),
    "stale": (
        [{"op": "silence", "stream": "scan", "s": 0.8},
         {"op": "stale", "stream": "scan", "s": 0.7}],
        "stale stamp",
        [],
    ),
    "clock_jump": ([{"op": "stale", "stream": "odom", "s": -2.0}], "ahead of the robot's", []),
    "odom_silent": ([{"op": "silence", "stream": "odom", "s": 1.5}], "odometry silent", []),
    "scan_silent": ([{"op": "silence", "stream": "scan", "s": 2.0}], "scan silent", []),
    "cmd_vel_gone": ([{"op": "drop_cmd_sub"}], "nothing subscribes", [{"op": "restore_cmd_sub"}]),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_robot_faults_stop_the_robot_and_fail_the_command(rig: Rig, fault: str) -> None:
    ops, reason, undo = FAULTS[fault]
    w = rig.watch
    cid, _ = shuttle(rig)
    t = time.time_ns()
    for op in ops:
        w.control(**op)
    st = final(rig, cid, 10.0)
    assert st.state == FAILED and reason in st.reason, st.reason
    assert "robot failure" in st.reason
    if fault != "cmd_vel_gone":  # nothing to receive a zero twist then
        assert_stopped_after(rig, t)
    else:
        wait_until(lambda: w.truth_now()["v"] == 0.0, 1.5, "the robot to stop")
    idle_reports = len(w.statuses(0))
    for op in undo:
        w.control(**op)
    if fault == "odom_jump":
        wait_until(lambda: any("odometry jumped" in s.reason
                               for s in w.statuses(0)[idle_reports:]), 3.0, "the idle report")
    assert rig.procs["robot_io"].poll() is None


def test_bad_robot_samples_are_dropped_and_the_robot_still_works(rig: Rig) -> None:
    w = rig.watch
    session = w.bus.session
    session.put("1/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_00", b"garbage")
    session.put("1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_00", b"\x00\x01\x00\x00\x01")
    session.put("1/odom/geometry_msgs::msg::dds_::Twist_/RIHS01_00", b"\x00\x01\x00\x00" * 13)
    time.sleep(0.5)
    x, y, _ = w.pose()
    goal = (1.5, 1.0) if x > 2.3 else (3.0, 1.0)
    st = final(rig, w.move([goal]))
    assert st.state == DONE, st.reason
    x, y, _ = w.pose()
    assert math.hypot(x - goal[0], y - goal[1]) < 0.1
    log = rig.output("robot_io")
    assert "dropped robot sample (scan_undecodable)" in log
    assert "dropped robot sample (odom_undecodable)" in log
    assert "dropped robot sample (odom_wrong_type)" in log
    assert rig.procs["robot_io"].poll() is None
