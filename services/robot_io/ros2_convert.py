"""Decoded ROS 2 messages from a robot -> the backend's poses, scans, images (pure).

Each function validates what it reads and raises ``ValueError`` with the reason on anything it
cannot use (NaN poses, empty scans, a data size that does not match width x height x encoding,
an undecodable JPEG), so the caller drops that one message, counts it and carries on.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import cv2
import numpy as np

from services.bus import codec, stamps
from services.bus.tf_buffer import Pose2D, yaw_of
from services.robot_io.backend import CameraModel, ScanEvent

# encoding -> (channels, dtype) of the raw Image encodings we read
_ENCODINGS: dict[str, tuple[int, Any]] = {
    "rgb8": (3, np.uint8),
    "bgr8": (3, np.uint8),
    "rgba8": (4, np.uint8),
    "bgra8": (4, np.uint8),
    "mono8": (1, np.uint8),
    "8UC1": (1, np.uint8),
    "8UC3": (3, np.uint8),
    "32FC1": (1, np.float32),
    "16UC1": (1, np.uint16),
    "mono16": (1, np.uint16),
}


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def odom_sample(msg: Any) -> tuple[int, Pose2D, float, float]:
    """(stamp ns, pose of the child frame in the odom frame, forward speed, yaw rate)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    t = msg.twist.twist
    values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    if not _finite(*values):
        raise ValueError(f"odometry with non-finite pose {values}")
    if abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) > 0.1:
        raise ValueError("odometry orientation is not a unit quaternion")
    v, w = float(t.linear.x), float(t.angular.z)
    if not _finite(v, w):
        v, w = 0.0, 0.0  # the pose is what we use; a NaN twist is only cosmetic
    pose = Pose2D(float(p.x), float(p.y), yaw_of(q), float(p.z))
    return stamps.to_ns(msg.header.stamp), pose, v, w


def tf_edges(msg: Any) -> list[tuple[str, str, int, Pose2D]]:
    """(parent, child, stamp ns, pose) of every finite transform of a TFMessage."""
    out = []
    for tf in msg.transforms:
        t, r = tf.transform.translation, tf.transform.rotation
        if not _finite(t.x, t.y, t.z, r.x, r.y, r.z, r.w):
            continue
        pose = Pose2D(float(t.x), float(t.y), yaw_of(r), float(t.z))
        parent = tf.header.frame_id.lstrip("/")
        child = tf.child_frame_id.lstrip("/")
        out.append((parent, child, stamps.to_ns(tf.header.stamp), pose))
    return out


def scan_event(msg: Any) -> ScanEvent:
    """A :class:`ScanEvent` of a LaserScan (ranges kept as sent: NaN/inf per REP 117)."""
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    if ranges.ndim != 1 or ranges.size == 0:
        raise ValueError("scan without ranges")
    scalars = (msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max, msg.scan_time)
    if not _finite(*scalars):
        raise ValueError(f"scan with non-finite parameters {scalars}")
    if msg.angle_increment == 0 or not 0 <= msg.range_min < msg.range_max:
        raise ValueError(
            f"scan with increment {msg.angle_increment}, range {msg.range_min}..{msg.range_max}"
        )
    return ScanEvent(
        stamp_ns=stamps.to_ns(msg.header.stamp),
        ranges_m=ranges.copy(),
        angle_min_rad=float(msg.angle_min),
        angle_increment_rad=float(msg.angle_increment),
        range_min_m=float(msg.range_min),
        range_max_m=float(msg.range_max),
        scan_time_s=float(msg.scan_time),
    )


def _raw_pixels(msg: Any) -> np.ndarray:
    """The pixel array (H x W x C or H x W) of a raw Image, checked against its header."""
    enc = str(msg.encoding)
    if enc not in _ENCODINGS:
        raise ValueError(f"unsupported image encoding {enc!r}")
    channels, dtype = _ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dtype).itemsize
    if h <= 0 or w <= 0 or step < w * channels * item:
        raise ValueError(f"image {w}x{h} {enc} with step {step}")
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size < h * step:
        raise ValueError(f"image {w}x{h} {enc}: {data.size} bytes, expected {h * step}")
    rows = data[: h * step].reshape(h, step)[:, : w * channels * item]
    order = ">" if msg.is_bigendian else "<"
    px = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(order) if item > 1 else dtype)
    px = px.reshape(h, w, channels)
    return px[:, :, 0] if channels == 1 else px


def image_rgb(msg: Any) -> np.ndarray:
    """HxWx3 uint8 RGB of an Image (rgb8, bgr8, rgba8, bgra8, mono8) or CompressedImage."""
    if msg.__msgtype__ == "sensor_msgs/msg/CompressedImage":
        buf = np.asarray(msg.data, dtype=np.uint8)
        bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
        if bgr is None:
            raise ValueError(f"undecodable compressed image ({msg.format!r}, {buf.size} bytes)")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    px = _raw_pixels(msg)
    enc = str(msg.encoding)
    if px.dtype != np.uint8:
        raise ValueError(f"{enc} is not a colour encoding")
    if enc in ("rgb8", "8UC3"):
        return np.ascontiguousarray(px)
    if enc == "bgr8":
        return cv2.cvtColor(px, cv2.COLOR_BGR2RGB)
    if enc == "rgba8":
        return cv2.cvtColor(px, cv2.COLOR_RGBA2RGB)
    if enc == "bgra8":
        return cv2.cvtColor(px, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(np.ascontiguousarray(px), cv2.COLOR_GRAY2RGB)


def depth_m(msg: Any) -> np.ndarray:
    """HxW float32 metres of a depth Image (32FC1 m, 16UC1/mono16 mm); NaN where unknown."""
    px = _raw_pixels(msg)
    if px.ndim != 2:
        raise ValueError(f"depth image with encoding {msg.encoding!r}")
    if px.dtype.kind == "f":
        out = px.astype(np.float32)
    elif px.dtype.kind == "u" and px.dtype.itemsize == 2:
        out = px.astype(np.float32) / 1000.0
        out[px == 0] = np.nan
    else:
        raise ValueError(f"depth image with encoding {msg.encoding!r}")
    out[~np.isfinite(out) | (out <= 0)] = np.nan
    return out


def fit_depth(depth: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    """Depth resized (nearest) to an image's HxW; all NaN when there is none."""
    if depth is None:
        return np.full(shape, np.nan, dtype=np.float32)
    if depth.shape != shape:
        depth = cv2.resize(depth, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST)
    return depth.astype(np.float32)


def camera_model(
    info: Any, height_m: float, forward_m: float = 0.0, tilt_rad: float = 0.0
) -> CameraModel:
    """Pinhole intrinsics of a CameraInfo (``k``) with the camera's mounting on the body."""
    k = [float(v) for v in info.k]
    w, h = int(info.width), int(info.height)
    if w <= 0 or h <= 0 or not _finite(*k) or k[0] <= 0 or k[4] <= 0:
        raise ValueError(f"camera info {w}x{h} with K {k}")
    return CameraModel(w, h, k[0], k[4], k[2], k[5], height_m, forward_m, tilt_rad)


def default_camera(
    width_px: int,
    height_px: int,
    hfov_rad: float,
    height_m: float,
    forward_m: float = 0.0,
    tilt_rad: float = 0.0,
) -> CameraModel:
    """A centred pinhole model of the given horizontal field of view (no CameraInfo yet)."""
    f = width_px / 2 / math.tan(hfov_rad / 2)
    cx, cy = width_px / 2, height_px / 2
    return CameraModel(width_px, height_px, f, f, cx, cy, height_m, forward_m, tilt_rad)


def scale_camera(cam: CameraModel, width_px: int, height_px: int) -> CameraModel:
    """``cam`` rescaled to an image of another size (binned or resized stream)."""
    if (cam.width_px, cam.height_px) == (width_px, height_px):
        return cam
    sx, sy = width_px / cam.width_px, height_px / cam.height_px
    return dataclasses.replace(
        cam,
        width_px=width_px,
        height_px=height_px,
        fx_px=cam.fx_px * sx,
        fy_px=cam.fy_px * sy,
        cx_px=cam.cx_px * sx,
        cy_px=cam.cy_px * sy,
    )


def twist_message(type_name: str, v_m_s: float, w_rad_s: float, stamp_ns: int, frame: str) -> Any:
    """A Twist (or TwistStamped) commanding forward speed ``v`` and yaw rate ``w``."""
    twist = codec.make(
        "geometry_msgs/msg/Twist",
        linear=codec.make("geometry_msgs/msg/Vector3", x=float(v_m_s)),
        angular=codec.make("geometry_msgs/msg/Vector3", z=float(w_rad_s)),
    )
    if type_name == "geometry_msgs/msg/Twist":
        return twist
    return codec.make(type_name, header=stamps.header(stamp_ns, frame), twist=twist)


def message_stamp(msg: Any) -> int:
    """The header stamp of a message (ns)."""
    return stamps.to_ns(msg.header.stamp)
