"""Planar transforms from ``/tf``: store them by stamp and look poses up at a sensor's stamp.

The testbed's robot moves in the plane, so a transform is (x, y, z, yaw). A buffer keeps a
bounded history per (parent, child) edge and answers "pose of frame C in frame P at stamp t"
by chaining edges and interpolating each one linearly in time (yaw on the circle). Pure: the
caller feeds it messages; it never reads a clock.
"""

from __future__ import annotations

import bisect
import math
from collections import defaultdict
from dataclasses import dataclass
from typing import Any

from services.bus import codec, stamps

MAX_HISTORY = 4000  # samples per edge: 400 s at 10 Hz


@dataclass(frozen=True)
class Pose2D:
    """A planar pose with a height: frame origin at (x, y, z), heading yaw."""

    x_m: float
    y_m: float
    yaw_rad: float
    z_m: float = 0.0
    # nose-down tilt about the frame's y axis after the yaw (ZYX); only a chain's last edge
    # (the head camera) carries one, so composition simply passes it on
    pitch_rad: float = 0.0

    def compose(self, other: Pose2D) -> Pose2D:
        """``self`` * ``other``: ``other`` expressed in ``self``'s parent frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return Pose2D(
            self.x_m + c * other.x_m - s * other.y_m,
            self.y_m + s * other.x_m + c * other.y_m,
            _wrap(self.yaw_rad + other.yaw_rad),
            self.z_m + other.z_m,
            self.pitch_rad + other.pitch_rad,
        )


class TfLookupError(LookupError):
    """No transform chain covers the requested stamp (yet)."""


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def yaw_of(q: Any) -> float:
    """Yaw of a ``geometry_msgs/Quaternion`` (rotation about z)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pitch_of(q: Any) -> float:
    """Pitch (rotation about y, ZYX convention) of a ``geometry_msgs/Quaternion``."""
    return math.asin(max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.z * q.x))))


def quaternion(yaw_rad: float, pitch_rad: float = 0.0) -> Any:
    """A ``geometry_msgs/Quaternion``: yaw about z, then pitch about the new y (ZYX)."""
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    return codec.make("geometry_msgs/msg/Quaternion", x=-sy * sp, y=cy * sp, z=sy * cp, w=cy * cp)


def transform_stamped(parent: str, child: str, stamp_ns: int, pose: Pose2D) -> Any:
    """A ``geometry_msgs/TransformStamped`` of a planar pose."""
    return codec.make(
        "geometry_msgs/msg/TransformStamped",
        header=stamps.header(stamp_ns, parent),
        child_frame_id=child,
        transform=codec.make(
            "geometry_msgs/msg/Transform",
            translation=codec.make("geometry_msgs/msg/Vector3", x=pose.x_m, y=pose.y_m, z=pose.z_m),
            rotation=quaternion(pose.yaw_rad, pose.pitch_rad),
        ),
    )


class TfBuffer:
    """Transform history per edge, with chained, interpolated look-ups."""

    def __init__(self, max_history: int = MAX_HISTORY) -> None:
        self._max = max_history
        self._stamps: dict[tuple[str, str], list[int]] = defaultdict(list)
        self._poses: dict[tuple[str, str], list[Pose2D]] = defaultdict(list)
        self._parent: dict[str, str] = {}

    def add_message(self, msg: Any) -> int:
        """Add every transform of a ``tf2_msgs/TFMessage``; returns how many were kept."""
        kept = 0
        for tf in msg.transforms:
            t, r = tf.transform.translation, tf.transform.rotation
            pose = Pose2D(float(t.x), float(t.y), yaw_of(r), float(t.z), pitch_of(r))
            if all(math.isfinite(v) for v in (pose.x_m, pose.y_m, pose.yaw_rad, pose.z_m)):
                kept += self.add(
                    tf.header.frame_id, tf.child_frame_id, stamps.to_ns(tf.header.stamp), pose
                )
        return kept

    def add(self, parent: str, child: str, stamp_ns: int, pose: Pose2D) -> bool:
        """Add one transform; an out-of-order stamp is inserted in place, a duplicate replaces."""
        edge = (parent, child)
        self._parent[child] = parent
        ts, ps = self._stamps[edge], self._poses[edge]
        i = bisect.bisect_left(ts, stamp_ns)
        if i < len(ts) and ts[i] == stamp_ns:
            ps[i] = pose
        else:
            ts.insert(i, stamp_ns)
            ps.insert(i, pose)
        if len(ts) > self._max:
            del ts[0], ps[0]
        return True

    def latest_stamp_ns(self, parent: str, child: str) -> int | None:
        """The newest stamp of one edge."""
        ts = self._stamps.get((parent, child))
        return ts[-1] if ts else None

    def _edge_at(self, parent: str, child: str, stamp_ns: int, tolerance_ns: int) -> Pose2D:
        ts, ps = self._stamps.get((parent, child)), self._poses.get((parent, child))
        if not ts:
            raise TfLookupError(f"no transform {parent} -> {child}")
        i = bisect.bisect_left(ts, stamp_ns)
        if i < len(ts) and ts[i] == stamp_ns:
            return ps[i]
        if i == 0:
            if ts[0] - stamp_ns <= tolerance_ns:
                return ps[0]
            raise TfLookupError(f"{parent} -> {child}: {stamp_ns} ns is before the history")
        if i == len(ts):
            if stamp_ns - ts[-1] <= tolerance_ns:
                return ps[-1]
            raise TfLookupError(f"{parent} -> {child}: {stamp_ns} ns is after the newest")
        a, b = ps[i - 1], ps[i]
        f = (stamp_ns - ts[i - 1]) / (ts[i] - ts[i - 1])
        dyaw = _wrap(b.yaw_rad - a.yaw_rad)
        return Pose2D(
            a.x_m + f * (b.x_m - a.x_m),
            a.y_m + f * (b.y_m - a.y_m),
            _wrap(a.yaw_rad + f * dyaw),
            a.z_m + f * (b.z_m - a.z_m),
            a.pitch_rad + f * (b.pitch_rad - a.pitch_rad),
        )

    def lookup(self, target: str, source: str, stamp_ns: int, tolerance_ns: int = 0) -> Pose2D:
        """Pose of frame ``source`` in frame ``target`` at ``stamp_ns``.

        ``target`` must be an ancestor of ``source`` in the tree. Stamps outside an edge's
        history by more than ``tolerance_ns`` raise :class:`TfLookupError`.
        """
        chain: list[tuple[str, str]] = []
        frame = source
        while frame != target:
            parent = self._parent.get(frame)
            if parent is None:
                raise TfLookupError(f"{source} is not connected to {target}")
            chain.append((parent, frame))
            frame = parent
        pose = Pose2D(0.0, 0.0, 0.0)
        for parent, child in reversed(chain):
            pose = pose.compose(self._edge_at(parent, child, stamp_ns, tolerance_ns))
        return pose
