"""One populated example message for every topic of the contract (tests and benchmarks)."""

from __future__ import annotations

from typing import Any

import numpy as np

from services.bus import codec, schema, stamps

STAMP_NS = 12_345_678_900


def _header(frame: str = "map") -> Any:
    return stamps.header(STAMP_NS, frame)


def _point(x: float, y: float, z: float = 0.0) -> Any:
    return codec.make("geometry_msgs/msg/Point", x=x, y=y, z=z)


def _transform(parent: str, child: str) -> Any:
    return codec.make(
        "geometry_msgs/msg/TransformStamped",
        header=_header(parent),
        child_frame_id=child,
        transform=codec.make(
            "geometry_msgs/msg/Transform",
            translation=codec.make("geometry_msgs/msg/Vector3", x=1.0, y=2.0, z=0.3),
            rotation=codec.make("geometry_msgs/msg/Quaternion", z=0.3826834, w=0.9238795),
        ),
    )


def _marker() -> Any:
    return codec.make(
        "visualization_msgs/msg/Marker",
        header=_header(),
        ns="candidates",
        id=3,
        type=3,
        pose=codec.make("geometry_msgs/msg/Pose", position=_point(1, 2, 0.8)),
        scale=codec.make("geometry_msgs/msg/Vector3", x=0.3, y=0.3, z=0.3),
        color=codec.make("std_msgs/msg/ColorRGBA", r=0.0, g=1.0, b=0.0, a=1.0),
        text="A1",
    )


def sample(topic: schema.Topic) -> Any:
    """A message of ``topic``'s type with every interesting field set."""
    t = topic.type
    rng = np.random.default_rng(7)
    if t == "sensor_msgs/msg/LaserScan":
        return codec.make(
            t,
            header=_header("laser"),
            angle_min=-2.356,
            angle_max=2.356,
            angle_increment=0.004363,
            range_min=0.1,
            range_max=10.0,
            scan_time=0.1,
            ranges=rng.uniform(0.1, 10, 1081).astype(np.float32),
        )
    if t == "sensor_msgs/msg/Image":
        depth = topic is schema.DEPTH
        data = (
            rng.uniform(0.5, 5, (48, 64)).astype(np.float32).view(np.uint8).ravel()
            if depth
            else rng.integers(0, 255, 48 * 64 * 3, dtype=np.uint8)
        )
        return codec.make(
            t,
            header=_header("camera"),
            height=48,
            width=64,
            encoding="32FC1" if depth else "rgb8",
            step=64 * (4 if depth else 3),
            data=data,
        )
    if t == "sensor_msgs/msg/CameraInfo":
        return codec.make(
            t,
            header=_header("camera"),
            height=480,
            width=640,
            distortion_model="plumb_bob",
            d=[0.0] * 5,
            k=[554.3, 0, 320, 0, 554.3, 240, 0, 0, 1],
            r=[1, 0, 0, 0, 1, 0, 0, 0, 1],
            p=[554.3, 0, 320, 0, 0, 554.3, 240, 0, 0, 0, 1, 0],
        )
    if t == "nav_msgs/msg/Odometry":
        return codec.make(t, header=_header("odom"), child_frame_id="base_link")
    if t == "tf2_msgs/msg/TFMessage":
        return codec.make(t, transforms=[_transform("map", "odom"), _transform("odom", "base")])
    if t == "rosgraph_msgs/msg/Clock":
        return codec.make(t, clock=stamps.from_ns(STAMP_NS))
    if t == "std_msgs/msg/Bool":
        return codec.make(t, data=True)
    if t == "nav_msgs/msg/OccupancyGrid":
        info = codec.make("nav_msgs/msg/MapMetaData", resolution=0.05, width=4, height=3)
        return codec.make(
            t, header=_header(), info=info, data=np.array([-1, 0, 100, 0] * 3, dtype=np.int8)
        )
    if t == "visualization_msgs/msg/MarkerArray":
        return codec.make(t, markers=[_marker()])
    if t == "eis_msgs/msg/RobotStatus":
        return codec.make(
            t,
            header=_header(),
            command_id=4,
            action="move",
            state=3,
            reason="path crosses a wall",
            last_sensor_stamp=stamps.from_ns(99),
            duration_s=1.5,
            pose_x_m=0.5,
            pose_y_m=2.75,
            pose_yaw_rad=0.1,
        )
    if t == "eis_msgs/msg/RobotCommand":
        return codec.make(
            t,
            header=_header(),
            command_id=4,
            action="move",
            path_x_m=[0.5, 1.0, 2.0],
            path_y_m=[2.75, 2.75, 3.0],
            yaw_rad=float("nan"),
            pan_rad=[-0.5, 0.0, 0.5],
            target_id="A1",
            planning_charge_s=0.5,
        )
    if t == "eis_msgs/msg/RegionArray":
        region = codec.make(
            "eis_msgs/msg/Region",
            id=1,
            area_m2=4.0,
            centroid=_point(6, 4.5),
            entry_points=[_point(5, 4), _point(5, 4.5)],
        )
        return codec.make(
            t,
            header=_header(),
            last_scan_stamp=stamps.from_ns(STAMP_NS),
            unknown_area_m2=4.0,
            regions=[region],
        )
    if t == "eis_msgs/msg/CandidateArray":
        cand = codec.make(
            "eis_msgs/msg/Candidate",
            id="A1",
            class_name="A",
            position=_point(6, 1, 0.9),
            covariance_xy=[0.01, 0, 0, 0.01],
            state=1,
            orientation_belief=[0.65] + [0.05] * 7,
            inliers_history=[3, 40],
            detections=5,
        )
        return codec.make(
            t, header=_header(), last_image_stamp=stamps.from_ns(STAMP_NS), candidates=[cand]
        )
    if t == "eis_msgs/msg/Plan":
        group = codec.make(
            "eis_msgs/msg/PlanGroup",
            kind="object",
            id="G1",
            members=["A1", "C1"],
            value=110.0,
            t_mov_s=20.0,
            t_obs_s=8.0,
            t_cum_s=28.0,
            target=_point(5, 1),
        )
        return codec.make(
            t,
            header=_header(),
            cycle=2,
            loss="soft",
            elapsed_s=12.0,
            value=110.0,
            time_s=56.0,
            loss_value=0.0,
            utility=110.0,
            groups=[group],
            next_action="move",
        )
    if t == "eis_msgs/msg/Summary":
        return codec.make(
            t,
            header=_header(),
            stop_reason="nothing worth observing",
            verified_count=3,
            candidate_count=0,
            unknown_area_m2=0.0,
            total_time_s=150.0,
            json='{"verified": []}',
        )
    raise AssertionError(f"no sample for {t}")
