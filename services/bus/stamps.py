"""Conversions between ROS ``builtin_interfaces/Time`` and integer nanoseconds.

Stamps are integer nanoseconds everywhere inside the project, so comparisons and replays are
exact; seconds as floats appear only at the edges (logs, plans).
"""

from __future__ import annotations

from typing import Any

from services.bus import codec

NS_PER_S = 1_000_000_000


def to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def from_ns(ns: int) -> Any:
    """A ``builtin_interfaces/Time`` for ``ns`` nanoseconds."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return codec.make("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def header(ns: int, frame_id: str = "") -> Any:
    """A ``std_msgs/Header`` stamped ``ns`` in ``frame_id``."""
    return codec.make("std_msgs/msg/Header", stamp=from_ns(ns), frame_id=frame_id)


def seconds_to_ns(seconds: float) -> int:
    """Round seconds to integer nanoseconds."""
    return round(seconds * NS_PER_S)


def message_stamp_ns(msg: Any) -> int | None:
    """The source stamp of a message: its header, its clock, or its first transform's."""
    if hasattr(msg, "header"):
        return to_ns(msg.header.stamp)
    if hasattr(msg, "clock"):
        return to_ns(msg.clock)
    transforms = getattr(msg, "transforms", None)
    if transforms:
        return to_ns(transforms[0].header.stamp)
    markers = getattr(msg, "markers", None)
    if markers:
        return to_ns(markers[0].header.stamp)
    return None
