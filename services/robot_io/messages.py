"""Backend sensor events -> the contract's ROS 2 messages (identical for every backend).

Frames: ``map`` -> ``odom`` -> ``base_link`` -> ``laser`` and ``camera``. The camera frame is
x forward, y left, z up (the body convention), rotated by the head's pan about z.
"""

from __future__ import annotations

import math

import numpy as np

from services.bus import codec, schema, stamps
from services.bus.node_runner import Output
from services.bus.tf_buffer import Pose2D, quaternion, transform_stamped
from services.robot_io.backend import (
    CameraEvent,
    CameraModel,
    LaserMount,
    PoseEvent,
    ScanEvent,
    SensorEvent,
)

MAP, ODOM, BASE, LASER, CAMERA = (
    schema.FRAME_MAP,
    schema.FRAME_ODOM,
    schema.FRAME_BASE,
    schema.FRAME_LASER,
    schema.FRAME_CAMERA,
)


def camera_mount(camera: CameraModel, pan_rad: float) -> Pose2D:
    """base_link -> camera: the eye ahead of the pan axis, yawed by the pan, tilted."""
    return Pose2D(
        camera.forward_m * math.cos(pan_rad),
        camera.forward_m * math.sin(pan_rad),
        pan_rad,
        camera.height_m,
        -camera.tilt_rad,
    )


def pose_outputs(ev: PoseEvent, laser: LaserMount, camera: CameraModel) -> list[Output]:
    """/clock, /tf (the whole tree) and /odom for one pose sample."""
    tfs = [
        transform_stamped(MAP, ODOM, ev.stamp_ns, ev.map_to_odom),
        transform_stamped(ODOM, BASE, ev.stamp_ns, ev.odom_pose),
        transform_stamped(BASE, LASER, ev.stamp_ns, Pose2D(laser.x_m, 0.0, 0.0, laser.height_m)),
        transform_stamped(BASE, CAMERA, ev.stamp_ns, camera_mount(camera, ev.pan_rad)),
    ]
    p = ev.odom_pose
    odom = codec.make(
        "nav_msgs/msg/Odometry",
        header=stamps.header(ev.stamp_ns, ODOM),
        child_frame_id=BASE,
        pose=codec.make(
            "geometry_msgs/msg/PoseWithCovariance",
            pose=codec.make(
                "geometry_msgs/msg/Pose",
                position=codec.make("geometry_msgs/msg/Point", x=p.x_m, y=p.y_m),
                orientation=quaternion(p.yaw_rad),
            ),
        ),
        twist=codec.make(
            "geometry_msgs/msg/TwistWithCovariance",
            twist=codec.make(
                "geometry_msgs/msg/Twist",
                linear=codec.make("geometry_msgs/msg/Vector3", x=ev.velocity_m_s),
                angular=codec.make("geometry_msgs/msg/Vector3", z=ev.yaw_rate_rad_s),
            ),
        ),
    )
    return [
        Output(
            schema.CLOCK, codec.make("rosgraph_msgs/msg/Clock", clock=stamps.from_ns(ev.stamp_ns))
        ),
        Output(schema.TF, codec.make("tf2_msgs/msg/TFMessage", transforms=tfs)),
        Output(schema.ODOM, odom),
    ]


def scan_output(ev: ScanEvent) -> Output:
    """/scan for one LRF scan (max-range and missing returns as +inf, REP 117)."""
    n = len(ev.ranges_m)
    msg = codec.make(
        schema.SCAN.type,
        header=stamps.header(ev.stamp_ns, LASER),
        angle_min=ev.angle_min_rad,
        angle_max=ev.angle_min_rad + (n - 1) * ev.angle_increment_rad,
        angle_increment=ev.angle_increment_rad,
        scan_time=ev.scan_time_s,
        range_min=ev.range_min_m,
        range_max=ev.range_max_m,
        ranges=np.asarray(ev.ranges_m, dtype=np.float32),
    )
    return Output(schema.SCAN, msg)


def camera_info(stamp_ns: int, cam: CameraModel) -> object:
    """CameraInfo of the head camera (pinhole, no distortion)."""
    return codec.make(
        schema.CAMERA_INFO.type,
        header=stamps.header(stamp_ns, CAMERA),
        height=cam.height_px,
        width=cam.width_px,
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=[cam.fx_px, 0, cam.cx_px, 0, cam.fy_px, cam.cy_px, 0, 0, 1],
        r=[1, 0, 0, 0, 1, 0, 0, 0, 1],
        p=[cam.fx_px, 0, cam.cx_px, 0, 0, cam.fy_px, cam.cy_px, 0, 0, 0, 1, 0],
    )


def camera_outputs(ev: CameraEvent, cam: CameraModel) -> list[Output]:
    """/camera/camera_info, image_raw (rgb8) and depth (32FC1, metres) of one frame.

    The camera's pose at ``ev.stamp_ns`` is on /tf: backends precede every frame with a
    pose event of the same stamp and pan.
    """
    h, w = ev.rgb.shape[:2]
    rgb = codec.make(
        schema.IMAGE.type,
        header=stamps.header(ev.stamp_ns, CAMERA),
        height=h,
        width=w,
        encoding="rgb8",
        step=w * 3,
        data=np.ascontiguousarray(ev.rgb, np.uint8).ravel(),
    )
    depth32 = np.ascontiguousarray(ev.depth_m, np.float32)
    depth = codec.make(
        schema.DEPTH.type,
        header=stamps.header(ev.stamp_ns, CAMERA),
        height=h,
        width=w,
        encoding="32FC1",
        step=w * 4,
        data=depth32.view(np.uint8).ravel(),
    )
    return [
        Output(schema.CAMERA_INFO, camera_info(ev.stamp_ns, cam)),
        Output(schema.IMAGE, rgb),
        Output(schema.DEPTH, depth),
    ]


def status(
    stamp_ns: int,
    command_id: int,
    action: str,
    state: int,
    reason: str = "",
    last_sensor_ns: int = 0,
    duration_s: float = 0.0,
    pose: Pose2D | None = None,
    last_scan_ns: int = 0,
    last_image_ns: int = 0,
) -> Output:
    """/robot/status for one command (with the last scan and image produced so far)."""
    p = pose or Pose2D(math.nan, math.nan, math.nan)
    return Output(
        schema.ROBOT_STATUS,
        codec.make(
            schema.ROBOT_STATUS.type,
            header=stamps.header(stamp_ns, MAP),
            command_id=command_id,
            action=action,
            state=state,
            reason=reason,
            last_sensor_stamp=stamps.from_ns(last_sensor_ns),
            last_scan_stamp=stamps.from_ns(last_scan_ns),
            last_image_stamp=stamps.from_ns(last_image_ns),
            duration_s=duration_s,
            pose_x_m=p.x_m,
            pose_y_m=p.y_m,
            pose_yaw_rad=p.yaw_rad,
        ),
    )


def event_outputs(ev: SensorEvent, laser: LaserMount, cam: CameraModel) -> list[Output]:
    """All messages of one sensor event."""
    if isinstance(ev, PoseEvent):
        return pose_outputs(ev, laser, cam)
    if isinstance(ev, ScanEvent):
        return [scan_output(ev)]
    if isinstance(ev, CameraEvent):
        return camera_outputs(ev, cam)
    raise TypeError(f"unknown sensor event {type(ev).__name__}")
