"""The ros2 backend's pure parts: controller, stamp/odometry checks, config and keys, message
conversion, the intake's ordering and bad-input handling, the emulator's ray caster.

No Zenoh and no processes here (the end-to-end behaviour is in test_ros2_robot.py).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from services.bus import codec, schema, stamps
from services.bus.tf_buffer import Pose2D, quaternion
from services.bus.zenoh_bus import gid_for, pack_attachment
from services.robot_io import ros2_convert as conv
from services.robot_io.backend import Command, PoseEvent, ScanEvent
from services.robot_io.path_follower import (
    FollowerParams,
    MotionLimits,
    PurePursuit,
    Twist2D,
    TwistLimiter,
    turn_command,
    wrap_angle,
)
from services.robot_io.ros2_config import HUMBLE_HASH, Ros2Config
from services.robot_io.ros2_health import OdomJumpGuard, StampGuard
from services.robot_io.ros2_intake import RawSample, Ros2Intake
from services.robot_io.ros2_link import subscriber_hash
from tests.ros2_emulator import world
from tests.ros2_emulator.node import token_key

S = 1_000_000_000
LIMITS = MotionLimits(v_max_m_s=0.5, w_max_rad_s=1.5, a_max_m_s2=1.0, alpha_max_rad_s2=3.0)
PARAMS = FollowerParams()
ENV = {"EIS_ROS2_DOMAIN": "1", "EIS_ROS2_DEPTH": "/camera/depth"}


def config(**env: str) -> Ros2Config:
    return Ros2Config.from_env({**ENV, **env}, ("tcp/127.0.0.1:7447",), 0)


# --- controller ------------------------------------------------------------------------------
def simulate(path: list[tuple[float, float]], start: tuple[float, float, float],
             dt_s: float = 0.05, limit_s: float = 60.0):
    """Drive an exact unicycle with the follower + limiter; returns final pose and commands."""
    x, y, th = start
    follower = PurePursuit(np.array([[x, y], *path]), PARAMS, LIMITS)
    limiter = TwistLimiter(LIMITS)
    cmds = []
    t = 0.0
    while t < limit_s:
        target, done = follower.command(Pose2D(x, y, th))
        cmd = limiter.apply(target, dt_s)
        cmds.append(cmd)
        if done and cmd.is_zero:
            break
        x, y, th = world.unicycle_step((x, y, th), cmd.v_m_s, cmd.w_rad_s, dt_s)
        t += dt_s
    return (x, y, th), cmds, t


@pytest.mark.parametrize(
    ("path", "start"),
    [
        ([(2.0, 1.0), (2.0, 3.0)], (1.0, 1.0, 0.0)),  # an L
        ([(0.5, 0.2)], (0.0, 0.0, math.pi)),  # goal behind: turn in place first
        ([(3.0, 0.0)], (0.0, 0.0, 0.0)),  # straight
        ([(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.05)], (0.0, 0.0, 0.0)),  # a loop home
        ([(0.03, 0.0)], (0.0, 0.0, 0.0)),  # already within tolerance
    ],
)
def test_pure_pursuit_reaches_the_goal_within_limits(path, start) -> None:
    (x, y, _), cmds, t = simulate(path, start)
    assert math.hypot(x - path[-1][0], y - path[-1][1]) <= PARAMS.goal_tol_m
    vs = np.array([c.v_m_s for c in cmds])
    ws = np.array([c.w_rad_s for c in cmds])
    assert np.all(np.abs(vs) <= LIMITS.v_max_m_s + 1e-9)
    assert np.all(np.abs(ws) <= LIMITS.w_max_rad_s + 1e-9)
    assert np.all(np.abs(np.diff(vs, prepend=0.0)) <= LIMITS.a_max_m_s2 * 0.05 + 1e-9)
    assert np.all(np.abs(np.diff(ws, prepend=0.0)) <= LIMITS.alpha_max_rad_s2 * 0.05 + 1e-9)
    assert cmds[-1].is_zero


def test_pure_pursuit_time_is_close_to_the_ideal() -> None:
    """3 m straight at 0.5 m/s with 1 m/s^2: 6 s cruise + braking, not much more."""
    _, _, t = simulate([(3.0, 0.0)], (0.0, 0.0, 0.0))
    assert 6.0 < t < 8.0


@pytest.mark.parametrize(("yaw", "target"), [(0.0, 3.0), (3.0, -3.0), (-1.0, 1.0), (0.0, 0.01)])
def test_turn_command_takes_the_short_way_and_stops_on_target(yaw, target) -> None:
    limiter = TwistLimiter(LIMITS)
    first = turn_command(yaw, target, PARAMS, LIMITS)[0]
    err = wrap_angle(target - yaw)
    if abs(err) > PARAMS.yaw_tol_rad:
        assert math.copysign(1, first.w_rad_s) == math.copysign(1, err)
    for _ in range(400):
        target_cmd, done = turn_command(yaw, target, PARAMS, LIMITS)
        cmd = limiter.apply(target_cmd, 0.05)
        if done and cmd.is_zero:
            break
        assert cmd.v_m_s == 0.0
        yaw = wrap_angle(yaw + cmd.w_rad_s * 0.05)
    assert abs(wrap_angle(target - yaw)) <= PARAMS.yaw_tol_rad


def test_controller_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="non-finite"):
        PurePursuit(np.array([[0.0, 0.0], [np.nan, 1.0]]), PARAMS, LIMITS)
    with pytest.raises(ValueError, match="shape"):
        PurePursuit(np.zeros((0, 2)), PARAMS, LIMITS)
    follower = PurePursuit(np.array([[0.0, 0.0], [1.0, 0.0]]), PARAMS, LIMITS)
    with pytest.raises(ValueError, match="non-finite pose"):
        follower.command(Pose2D(math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="non-finite command"):
        TwistLimiter(LIMITS).apply(Twist2D(math.inf, 0.0), 0.05)
    with pytest.raises(ValueError, match="v_max_m_s"):
        MotionLimits(v_max_m_s=-1.0)
    with pytest.raises(ValueError, match="lookahead_m"):
        FollowerParams(lookahead_m=math.nan)


# --- stamps and odometry -----------------------------------------------------------------------
@pytest.mark.parametrize("offset_ns", [0, -1_000_000 * S, 3_000 * S])  # any robot clock offset
def test_stamp_guard(offset_ns: int) -> None:
    g = StampGuard(max_age_s=0.5, warmup_s=1.0)
    t0 = 1_700_000_000 * S + offset_ns
    assert g.check("/odom", t0, 10.0).accept
    assert g.check("/odom", t0 + S // 50, 10.02).accept
    assert g.now_ns == t0 + S // 50
    dup = g.check("/odom", t0 + S // 50, 10.03)
    assert not dup.accept and dup.duplicate
    back = g.check("/odom", t0, 10.04)
    assert not back.accept and "out-of-order" in back.fault
    assert g.check("/scan", t0 - S // 10, 10.05).accept  # a scan 0.12 s behind: fine
    stale = g.check("/camera", t0 - 2 * S, 10.06)
    assert not stale.accept and "stale" in stale.fault
    assert not g.check("/scan", 0, 10.07).accept  # unstamped
    # 5 s of stamps in 0.1 s of our time, after the warm-up: a clock jump
    jump = g.check("/odom", t0 + 5 * S, 11.2)
    assert not jump.accept and "ahead" in jump.fault
    assert g.check("/odom", t0 + S + S // 5, 11.2).accept  # time passing at our rate: fine


def test_stamp_guard_forgives_a_stale_first_sample() -> None:
    g = StampGuard(max_age_s=0.5, warmup_s=1.0)
    assert g.check("/map_latched", 100 * S, 0.0).accept  # an old latched message first
    assert g.check("/odom", 200 * S, 0.1).accept  # the robot's real time: within the warm-up


def test_odometry_jump_guard() -> None:
    g = OdomJumpGuard(max_jump_m=0.3)
    assert g.check(S, Pose2D(0.0, 0.0, 0.0)) is None
    assert g.check(S + S // 50, Pose2D(0.01, 0.0, 0.01)) is None
    fault = g.check(S + 2 * S // 50, Pose2D(1.01, 0.0, 0.01))
    assert fault is not None and "jumped 1.00 m" in fault
    assert g.check(S + 3 * S // 50, Pose2D(1.02, 0.0, 0.01)) is None  # continues from there
    assert "heading" in g.check(S + 4 * S // 50, Pose2D(1.02, 0.0, 2.0))
    assert g.check(10 * S, Pose2D(2.0, 0.0, 2.0)) is None  # 1 m in 9.9 s: plausible


# --- configuration and keys --------------------------------------------------------------------
def test_config_defaults_and_keys() -> None:
    c = config()
    assert c.domain == 1 and c.key_format == "rmw_zenoh"
    assert c.subscribe_key("scan") == "1/scan/**"
    jazzy = codec.type_hash("sensor_msgs/msg/LaserScan")
    assert c.parse_type("scan", f"1/scan/sensor_msgs::msg::dds_::LaserScan_/{jazzy}")
    assert c.parse_type("scan", "1/scan/sensor_msgs::msg::dds_::LaserScan_/TypeHashNotSupported")
    assert c.parse_type("scan", "1/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_00") is not None
    assert c.parse_type("scan", "1/scan/geometry_msgs::msg::dds_::Twist_/RIHS01_00") is None
    img = "1/camera/image_raw/sensor_msgs::msg::dds_::CompressedImage_/RIHS01_1"
    assert c.parse_type("image", img) == "sensor_msgs/msg/CompressedImage"
    assert c.parse_type("image", "1/camera/image_raw/compressed/x/RIHS01_1") is None
    twist_hash = codec.type_hash("geometry_msgs/msg/Twist")
    assert c.cmd_vel_key(c.resolve_hash()) == (
        f"1/cmd_vel/geometry_msgs::msg::dds_::Twist_/{twist_hash}"
    )
    assert c.resolve_hash("TypeHashNotSupported") == HUMBLE_HASH  # auto: the discovered one
    assert config(EIS_ROS2_TYPE_HASH="humble").resolve_hash("RIHS01_x") == HUMBLE_HASH
    assert config(EIS_ROS2_TYPE_HASH="jazzy").resolve_hash("RIHS01_x") == twist_hash


def test_config_bridge_and_namespace() -> None:
    c = config(EIS_ROS2_KEY_FORMAT="bridge", EIS_ROS2_NAMESPACE="/robot0",
               EIS_ROS2_IMAGE="/camera/image_raw/compressed", EIS_ROS2_DOMAIN="0")
    assert c.subscribe_key("scan") == "robot0/scan"
    assert c.parse_type("scan", "robot0/scan") == "sensor_msgs/msg/LaserScan"
    assert c.parse_type("scan", "robot0/scan/more") is None
    assert c.parse_type("image", "robot0/camera/image_raw/compressed") == (
        "sensor_msgs/msg/CompressedImage"
    )
    assert c.cmd_vel_key(c.resolve_hash()) == "robot0/cmd_vel"


def test_config_refuses_colliding_and_malformed_settings() -> None:
    with pytest.raises(ValueError, match="robot_io's own /scan.*EIS_ROS2_DOMAIN"):
        config(EIS_ROS2_DOMAIN="0")
    assert config(EIS_ROS2_DOMAIN="0", EIS_ROS2_NAMESPACE="/robot0").namespace == "/robot0"
    for env, match in [
        ({"EIS_ROS2_KEY_FORMAT": "dds"}, "EIS_ROS2_KEY_FORMAT"),
        ({"EIS_ROS2_V_MAX_M_S": "nan"}, "EIS_ROS2_V_MAX_M_S"),
        ({"EIS_ROS2_V_MAX_M_S": "fast"}, "EIS_ROS2_V_MAX_M_S"),
        ({"EIS_ROS2_DOMAIN": "x"}, "EIS_ROS2_DOMAIN"),
        ({"EIS_ROS2_MAP_TO_ODOM": "1,2"}, "EIS_ROS2_MAP_TO_ODOM"),
        ({"EIS_ROS2_TYPE_HASH": "md5"}, "EIS_ROS2_TYPE_HASH"),
        ({"EIS_ROS2_SCAN": "/sc*n"}, "EIS_ROS2_SCAN"),
        ({"EIS_ROS2_ODOM": "", "EIS_ROS2_TF": ""}, "EIS_ROS2_ODOM"),
    ]:
        with pytest.raises(ValueError, match=match):
            config(**env)


def test_liveliness_tokens_give_the_subscriber_hash() -> None:
    class Args:
        domain, namespace = 1, "/robot0"
        type_hash = "humble"

    token = token_key(Args, "abc", 7, "MS", "/cmd_vel", "geometry_msgs/msg/Twist")
    assert subscriber_hash(token, 1, "/robot0/cmd_vel", "geometry_msgs/msg/Twist") == HUMBLE_HASH
    assert subscriber_hash(token, 0, "/robot0/cmd_vel", "geometry_msgs/msg/Twist") is None
    assert subscriber_hash(token, 1, "/cmd_vel", "geometry_msgs/msg/Twist") is None
    publisher = token.replace("/MS/", "/MP/")
    assert subscriber_hash(publisher, 1, "/robot0/cmd_vel", "geometry_msgs/msg/Twist") is None
    assert subscriber_hash("@ros2_lv/1/x", 1, "/cmd_vel", "geometry_msgs/msg/Twist") is None


# --- conversions -------------------------------------------------------------------------------
def image_msg(px: np.ndarray, encoding: str, pad: int = 0) -> object:
    h, w = px.shape[:2]
    rows = px.reshape(h, -1).view(np.uint8)
    step = rows.shape[1] + pad
    data = np.zeros((h, step), np.uint8)
    data[:, : rows.shape[1]] = rows
    return codec.make("sensor_msgs/msg/Image", header=stamps.header(S, "camera"), height=h,
                      width=w, encoding=encoding, step=step, data=data.ravel())


def test_images_of_every_encoding_become_rgb() -> None:
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    assert np.array_equal(conv.image_rgb(image_msg(rgb, "rgb8", pad=5)), rgb)
    assert np.array_equal(conv.image_rgb(image_msg(rgb[..., ::-1].copy(), "bgr8")), rgb)
    rgba = np.dstack([rgb, np.full((12, 16), 255, np.uint8)])
    assert np.array_equal(conv.image_rgb(image_msg(rgba, "rgba8")), rgb)
    mono = rgb[..., 0].copy()
    assert np.array_equal(conv.image_rgb(image_msg(mono, "mono8"))[..., 1], mono)
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    compressed = codec.make("sensor_msgs/msg/CompressedImage", format="png", data=png.ravel())
    assert np.array_equal(conv.image_rgb(compressed), rgb)


def test_depth_images_in_metres() -> None:
    mm = np.array([[0, 1000], [2500, 65535]], dtype=np.uint16)
    d = conv.depth_m(image_msg(mm, "16UC1"))
    assert np.isnan(d[0, 0]) and d[0, 1] == 1.0 and d[1, 0] == 2.5
    f = np.array([[1.5, np.inf], [-1.0, 2.0]], dtype=np.float32)
    d = conv.depth_m(image_msg(f, "32FC1"))
    assert d[0, 0] == 1.5 and np.isnan(d[0, 1]) and np.isnan(d[1, 0]) and d[1, 1] == 2.0
    assert conv.fit_depth(d, (4, 4)).shape == (4, 4)
    assert np.all(np.isnan(conv.fit_depth(None, (3, 2))))


def test_bad_messages_raise_value_errors() -> None:
    short = codec.make("sensor_msgs/msg/Image", height=10, width=10, encoding="rgb8", step=30,
                       data=np.zeros(5, np.uint8))
    with pytest.raises(ValueError, match="bytes"):
        conv.image_rgb(short)
    with pytest.raises(ValueError, match="encoding"):
        conv.image_rgb(codec.make("sensor_msgs/msg/Image", height=1, width=1, encoding="yuv422",
                                  step=2, data=np.zeros(2, np.uint8)))
    with pytest.raises(ValueError, match="undecodable"):
        conv.image_rgb(codec.make("sensor_msgs/msg/CompressedImage", format="jpeg",
                                  data=np.arange(50, dtype=np.uint8)))
    with pytest.raises(ValueError, match="without ranges"):
        conv.scan_event(codec.make("sensor_msgs/msg/LaserScan", angle_increment=0.1,
                                   range_max=10.0))
    with pytest.raises(ValueError, match="non-finite"):
        conv.scan_event(codec.make("sensor_msgs/msg/LaserScan", angle_increment=math.nan,
                                   range_max=10.0, ranges=[1.0]))
    with pytest.raises(ValueError, match="non-finite"):
        conv.odom_sample(odom_msg(S, math.nan, 0.0))
    with pytest.raises(ValueError, match="K"):
        conv.camera_model(codec.make("sensor_msgs/msg/CameraInfo", width=10, height=10), 1.0)


# --- the intake --------------------------------------------------------------------------------
def odom_msg(stamp_ns: int, x: float, yaw: float) -> object:
    return codec.make(
        "nav_msgs/msg/Odometry",
        header=stamps.header(stamp_ns, "odom"),
        child_frame_id="base_link",
        pose=codec.make("geometry_msgs/msg/PoseWithCovariance", pose=codec.make(
            "geometry_msgs/msg/Pose", position=codec.make("geometry_msgs/msg/Point", x=x),
            orientation=quaternion(yaw))),
    )


def scan_msg(stamp_ns: int) -> object:
    return codec.make("sensor_msgs/msg/LaserScan", header=stamps.header(stamp_ns, "laser"),
                      angle_min=-1.0, angle_max=1.0, angle_increment=1.0, range_max=10.0,
                      ranges=[1.0, 2.0, 3.0])


def raw(c: Ros2Config, stream: str, msg: object, recv_s: float, *, hash_: str = "RIHS01_ab",
        attachment: bytes | None = b"", type_seg: str | None = None,
        payload: bytes | None = None) -> RawSample:
    type_seg = type_seg or codec.dds_type_name(msg.__msgtype__)  # type: ignore[attr-defined]
    key = c.subscribe_key(stream)[:-2] + f"{type_seg}/{hash_}"
    if attachment == b"":
        attachment = pack_attachment(1, 0, gid_for("robot", stream))
    return RawSample(stream, key, codec.encode(msg) if payload is None else payload, attachment,
                     recv_s)


def test_intake_orders_events_and_poses_every_scan() -> None:
    """Odometry at 50 Hz (x = t m), scans at 10 Hz arriving 60 ms late: events come out in
    stamp order and each scan follows a pose event at its own stamp, interpolated."""
    c = config()
    intake = Ros2Intake(c, set(), 0.0)
    t0 = 1_000 * S
    events = []
    for i in range(100):  # 2 s
        t = i / 50
        intake.push(raw(c, "odom", odom_msg(t0 + i * S // 50, t, 0.0), t))
        if i % 5 == 3:  # a scan stamped 60 ms ago arrives now
            intake.push(raw(c, "scan", scan_msg(t0 + i * S // 50 - 60_000_000), t))
        events += intake.release(t)
    events += intake.release(2.0, flush=True)
    assert intake.take_faults() == []
    stamps_ = [e.stamp_ns for e in events]
    assert stamps_ == sorted(stamps_)
    scans = [i for i, e in enumerate(events) if isinstance(e, ScanEvent)]
    assert len(scans) == 20 and intake.counts["scan_late"] == 0
    for i in scans:
        pose = events[i - 1]
        assert isinstance(pose, PoseEvent) and pose.stamp_ns == events[i].stamp_ns
        assert pose.odom_pose.x_m == pytest.approx((events[i].stamp_ns - t0) / S, abs=1e-6)
    assert intake.now_ns == t0 + 99 * S // 50


def test_intake_accepts_any_hash_and_no_attachment_and_drops_bad_samples() -> None:
    c = config()
    intake = Ros2Intake(c, {gid_for("robot_io", schema.ODOM.name)}, 0.0)
    intake.push(raw(c, "odom", odom_msg(S, 0.0, 0.0), 0.0, hash_=HUMBLE_HASH))
    intake.push(raw(c, "odom", odom_msg(2 * S, 0.0, 0.0), 0.1, attachment=None))
    assert intake.counts["odom_ok"] == 2 and intake.counts["no_attachment"] == 1
    # wrong type name, garbage payload, malformed attachment, NaN pose, our own echo
    intake.push(raw(c, "odom", odom_msg(3 * S, 0.0, 0.0), 0.2,
                    type_seg="geometry_msgs::msg::dds_::Twist_"))
    intake.push(raw(c, "odom", odom_msg(3 * S, 0.0, 0.0), 0.2, payload=b"\x00\x01\x00\x00xx"))
    intake.push(raw(c, "odom", odom_msg(3 * S, 0.0, 0.0), 0.2, attachment=b"short"))
    intake.push(raw(c, "odom", odom_msg(4 * S, math.nan, 0.0), 0.3))
    echo = pack_attachment(1, 0, gid_for("robot_io", schema.ODOM.name))
    intake.push(raw(c, "odom", odom_msg(5 * S, 0.0, 0.0), 0.4, attachment=echo))
    assert intake.counts["odom_wrong_type"] == 1
    assert intake.counts["odom_undecodable"] == 1
    assert intake.counts["bad_attachment"] == 1 and intake.counts["odom_ok"] == 3  # still used
    assert intake.counts["odom_invalid"] == 1
    assert intake.counts["own_echo"] == 1
    assert intake.now_ns == 3 * S


def test_intake_faults_on_stamps_and_jumps() -> None:
    c = config()
    intake = Ros2Intake(c, set(), 0.0)
    intake.push(raw(c, "odom", odom_msg(10 * S, 0.0, 0.0), 0.0))
    intake.push(raw(c, "odom", odom_msg(10 * S + S // 50, 1.0, 0.0), 0.02))  # teleport
    intake.push(raw(c, "odom", odom_msg(10 * S, 1.0, 0.0), 0.04))  # back in time
    intake.push(raw(c, "scan", scan_msg(8 * S), 0.05))  # 2 s old
    faults = intake.take_faults()
    assert len(faults) == 3
    assert "odometry jumped" in faults[0]
    assert "/odom: out-of-order" in faults[1]
    assert "/scan: stale" in faults[2]
    assert intake.take_faults() == []


def test_intake_pose_from_tf_and_map_to_odom() -> None:
    c = config(EIS_ROS2_ODOM="")
    intake = Ros2Intake(c, set(), 0.0)
    from services.bus.tf_buffer import transform_stamped

    tf = codec.make("tf2_msgs/msg/TFMessage", transforms=[
        transform_stamped("map", "odom", S, Pose2D(1.0, 2.0, math.pi / 2)),
        transform_stamped("odom", "base_link", S, Pose2D(1.0, 0.0, 0.0)),
    ])
    intake.push(raw(c, "tf", tf, 0.0))
    pose = intake.map_pose()
    assert pose is not None
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((1.0, 3.0, math.pi / 2))


# --- the backend's checks, with a fake link ----------------------------------------------
class FakeLink:
    """Records twists; 'matching' as the test sets it."""

    def __init__(self, config: Ros2Config, on_sample: object) -> None:
        self.matching = True
        self.key = "1/cmd_vel/x/y"
        self.twists: list[tuple[float, float]] = []

    def publish_twist(self, v: float, w: float, stamp_ns: int) -> None:
        self.twists.append((v, w))

    def refresh(self) -> None:
        pass

    def wait_matching(self, timeout_s: float) -> bool:
        return self.matching

    def close(self) -> None:
        pass


def test_backend_check_reasons_and_halt() -> None:
    from services.robot_io.ros2_backend import Ros2Backend

    now = [0.0]
    backend = Ros2Backend(config(EIS_ROS2_IMAGE=""), link_factory=FakeLink, clock=lambda: now[0])
    move = Command(1, "move", path_xy_m=np.array([[1.0, 0.0]]))
    assert "no odometry" in backend.check(move)
    c = backend.config
    for i in range(3):
        backend._queue.put(raw(c, "odom", odom_msg(S + i * S // 50, 0.0, 0.0), i / 50))
        backend._queue.put(raw(c, "scan", scan_msg(S + i * S // 50), i / 50))
    now[0] = 0.05
    assert backend.check(move) is None
    assert "non-finite" in backend.check(Command(2, "move", path_xy_m=np.array([[np.nan, 0.0]])))
    assert "path" in backend.check(Command(3, "move"))
    assert "EIS_ROS2_IMAGE" in backend.check(Command(4, "look_around", pan_rad=(0.0,)))
    assert "pan_rad" in backend.check(Command(5, "observe", pan_rad=(math.inf,)))
    assert "reaches" in backend.check(Command(6, "move", path_xy_m=np.array([[500.0, 0.0]])))
    backend.link.matching = False
    assert "nothing subscribes" in backend.check(move)
    backend.link.matching = True
    backend._queue.put(raw(c, "odom", odom_msg(S, 0.0, 0.0), 0.05))  # back in time
    assert "robot failure: /odom: out-of-order" in backend.check(move)
    assert backend.check(move) is None  # reported once
    now[0] = 2.0  # odometry silent for ~2 s
    reason = backend.check(move)
    assert "odometry silent" in reason and "scan silent" in reason
    list(backend.halt())
    assert backend.link.twists == [(0.0, 0.0)] * c.halt_repeats
    backend.close()


# --- the emulator's world ------------------------------------------------------------------------
def test_emulator_ray_casting_matches_ray_marching() -> None:
    room = world.Room()
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, y = rng.uniform(0.3, 5.7), rng.uniform(0.3, 3.7)
        if room.blocked(x, y, 0.05):
            continue
        angles = rng.uniform(-math.pi, math.pi, 30)
        t, _ = world.cast(room, x, y, angles)
        steps = np.arange(0.0, 8.0, 0.001)
        x0, x1, y0, y1 = room.box_bounds
        for a, d in zip(angles, t, strict=True):
            px, py = x + steps * math.cos(a), y + steps * math.sin(a)
            outside = (px <= 0) | (px >= room.width_m) | (py <= 0) | (py >= room.depth_m)
            in_box = (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
            assert d == pytest.approx(steps[np.argmax(outside | in_box)], abs=2e-3)


def test_twist_messages() -> None:
    t = conv.twist_message("geometry_msgs/msg/Twist", 0.2, -0.5, S, "base_link")
    assert (t.linear.x, t.angular.z) == (0.2, -0.5)
    ts = conv.twist_message("geometry_msgs/msg/TwistStamped", 0.2, -0.5, 3 * S, "base_link")
    back = codec.decode(codec.encode(ts), "geometry_msgs/msg/TwistStamped")
    assert back.twist.linear.x == 0.2 and stamps.to_ns(back.header.stamp) == 3 * S


def test_intake_grabs_compressed_frames_with_their_pose_and_depth() -> None:
    c = config()
    intake = Ros2Intake(c, set(), 0.0)
    rgb = np.zeros((6, 8, 3), np.uint8)
    rgb[:, 4:] = (250, 10, 10)
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    img = codec.make("sensor_msgs/msg/CompressedImage", header=stamps.header(2 * S, "camera"),
                     format="png", data=png.ravel())
    depth = image_msg(np.full((3, 4), 1500, np.uint16), "16UC1")
    depth.header.stamp = stamps.from_ns(S + 3 * S // 4)  # 0.25 s before the frame
    for i in range(60):
        intake.push(raw(c, "odom", odom_msg(S + i * S // 50, i / 50, 0.0), i / 50))
    intake.push(raw(c, "depth", depth, 0.5))
    intake.push(raw(c, "image", img, 1.0))
    assert intake.grab_frame(3 * S, 1.0) is None  # older than asked for
    assert intake.grab_frame(2 * S, 1.0) is None  # its depth image may still come
    assert intake.grab_frame(2 * S, 1.25) == 2 * S  # it did not: the frame goes without
    events = intake.release(1.45)
    cams = [i for i, e in enumerate(events) if type(e).__name__ == "CameraEvent"]
    assert len(cams) == 1
    cam, pose = events[cams[0]], events[cams[0] - 1]
    assert np.array_equal(cam.rgb, rgb)
    assert np.all(np.isnan(cam.depth_m))  # depth 0.25 s off the frame is not paired with it
    assert intake.take_faults() == []
    assert isinstance(pose, PoseEvent) and pose.stamp_ns == 2 * S
    assert pose.odom_pose.x_m == pytest.approx(1.0)
    assert intake.grab_frame(2 * S, 1.45) is None  # one event per frame


def test_a_frame_waits_for_its_depth_image_and_takes_the_nearest() -> None:
    """The robot publishes colour and depth as two topics: a depth image that arrives just
    after its frame is still paired with it, not the previous frame's, which is one 5 Hz
    period (0.2 s) older and would otherwise be taken or, a little older, none at all."""
    c = config()
    intake = Ros2Intake(c, set(), 0.0)
    for i in range(60):
        intake.push(raw(c, "odom", odom_msg(S + i * S // 50, i / 50, 0.0), i / 50))

    def frame(stamp_ns: int, value: int, recv_s: float) -> None:
        img = image_msg(np.full((3, 4, 3), value, np.uint8), "rgb8")
        img.header.stamp = stamps.from_ns(stamp_ns)
        intake.push(raw(c, "image", img, recv_s))

    def depth(stamp_ns: int, mm: int, recv_s: float) -> None:
        d = image_msg(np.full((3, 4), mm, np.uint16), "16UC1")
        d.header.stamp = stamps.from_ns(stamp_ns)
        intake.push(raw(c, "depth", d, recv_s))

    depth(S + 4 * S // 5, 1000, 0.90)  # the previous frame's depth, 0.2 s before
    frame(2 * S, 7, 1.00)
    assert intake.grab_frame(2 * S, 1.00) is None  # waits: its depth is on its way
    depth(2 * S, 2500, 1.01)
    assert intake.grab_frame(2 * S, 1.01) == 2 * S
    cams = [e for e in intake.release(1.3) if type(e).__name__ == "CameraEvent"]
    assert len(cams) == 1 and np.all(cams[0].depth_m == np.float32(2.5))
