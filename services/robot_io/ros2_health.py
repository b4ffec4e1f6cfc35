"""Checks on what a real robot sends: stamp order and age, odometry jumps, silent topics (pure).

The ros2 backend runs every received sample through these before using it. A sample that fails
is dropped and the failure is returned as a *fault* (a sentence naming the topic and the
figures), which the backend turns into a stopped robot and a FAILED ``/robot/status``.
Times are passed in: stamps are the robot's own (``header.stamp``, integer ns); ``recv_s`` is
the receiving process's monotonic clock, used only as differences, so the robot's clock may be
offset from ours by any amount.

- The robot's clock is the newest accepted stamp over all topics.
- A stamp equal to the previous one of its topic is a duplicate (dropped, not a fault); an
  older one is out of order; one more than ``max_age_s`` behind the robot's clock is stale;
  one more than ``max_age_s`` ahead of the robot's clock extrapolated by our elapsed time is a
  clock jump (checked after ``warmup_s``, so a first sample that was itself stale, e.g. a
  latched message, does not poison the clock).
- Odometry jumps: consecutive poses further apart than ``max_jump_m`` (plus what
  ``plausible_speed_m_s`` covers in the stamp gap), or turned by more than ``max_jump_rad``.
- Silence: wall time since the last accepted sample of a topic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from services.bus.tf_buffer import Pose2D

NS = 1_000_000_000


@dataclass(frozen=True)
class Verdict:
    """What to do with one sample: keep it, or drop it (with a fault, unless a duplicate)."""

    accept: bool
    fault: str | None = None

    @property
    def duplicate(self) -> bool:
        return not self.accept and self.fault is None


ACCEPT = Verdict(True)


class StampGuard:
    """Orders and ages the robot's stamps per topic (see the module docstring)."""

    def __init__(self, max_age_s: float, warmup_s: float = 1.0) -> None:
        if not (math.isfinite(max_age_s) and max_age_s > 0):
            raise ValueError(f"max_age_s must be finite and > 0, got {max_age_s}")
        self.max_age_ns = round(max_age_s * NS)
        self.warmup_s = warmup_s
        self._last: dict[str, int] = {}
        self._now_ns: int | None = None
        self._now_recv_s = 0.0
        self._first_recv_s: float | None = None

    @property
    def now_ns(self) -> int | None:
        """The robot's clock: the newest accepted stamp (None before any)."""
        return self._now_ns

    def last_ns(self, topic: str) -> int | None:
        return self._last.get(topic)

    def check(self, topic: str, stamp_ns: int, recv_s: float) -> Verdict:
        """Accept or drop one sample of ``topic`` stamped ``stamp_ns``, received at ``recv_s``."""
        if stamp_ns <= 0:
            return Verdict(False, f"{topic}: unstamped message (header stamp {stamp_ns} ns)")
        last = self._last.get(topic)
        if last is not None and stamp_ns == last:
            return Verdict(False)
        if last is not None and stamp_ns < last:
            return Verdict(
                False,
                f"{topic}: out-of-order stamp, {(last - stamp_ns) / NS:.3f} s before the "
                "previous one",
            )
        if self._now_ns is not None:
            behind = self._now_ns - stamp_ns
            if behind > self.max_age_ns:
                return Verdict(
                    False,
                    f"{topic}: stale stamp, {behind / NS:.3f} s behind the robot's clock "
                    f"(limit {self.max_age_ns / NS:.2f} s)",
                )
            expected = self._now_ns + round((recv_s - self._now_recv_s) * NS)
            ahead = stamp_ns - expected
            warm = self._first_recv_s is not None and recv_s - self._first_recv_s > self.warmup_s
            if warm and ahead > self.max_age_ns:
                return Verdict(
                    False,
                    f"{topic}: stamp {ahead / NS:.3f} s ahead of the robot's clock (clock jump?)",
                )
        if self._first_recv_s is None:
            self._first_recv_s = recv_s
        self._last[topic] = stamp_ns
        if self._now_ns is None or stamp_ns > self._now_ns:
            self._now_ns = stamp_ns
            self._now_recv_s = recv_s
        return ACCEPT


class OdomJumpGuard:
    """Flags implausible jumps between consecutive odometry poses (the pose is still used)."""

    def __init__(
        self, max_jump_m: float, max_jump_rad: float = 0.5, plausible_speed_m_s: float = 1.5
    ) -> None:
        for name, value in (("max_jump_m", max_jump_m), ("max_jump_rad", max_jump_rad)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        self.max_jump_m = max_jump_m
        self.max_jump_rad = max_jump_rad
        self.plausible_speed_m_s = plausible_speed_m_s
        self._last: tuple[int, Pose2D] | None = None

    def check(self, stamp_ns: int, pose: Pose2D) -> str | None:
        """The fault of moving to ``pose`` at ``stamp_ns``, or None."""
        last = self._last
        self._last = (stamp_ns, pose)
        if last is None:
            return None
        dt_s = max(stamp_ns - last[0], 0) / NS
        dist = math.hypot(pose.x_m - last[1].x_m, pose.y_m - last[1].y_m)
        allowed_m = self.max_jump_m + self.plausible_speed_m_s * dt_s
        if dist > allowed_m:
            return (
                f"odometry jumped {dist:.2f} m in {dt_s:.3f} s (limit {allowed_m:.2f} m): "
                "teleport or odometry reset"
            )
        turn = abs((pose.yaw_rad - last[1].yaw_rad + math.pi) % (2 * math.pi) - math.pi)
        allowed_rad = self.max_jump_rad + 2 * self.plausible_speed_m_s * dt_s
        if turn > allowed_rad:
            return f"odometry heading jumped {turn:.2f} rad in {dt_s:.3f} s"
        return None


class SilenceWatch:
    """Wall time since each topic's last accepted sample."""

    def __init__(self, start_s: float) -> None:
        self._start_s = start_s
        self._last: dict[str, float] = {}

    def touch(self, topic: str, recv_s: float) -> None:
        self._last[topic] = max(recv_s, self._last.get(topic, recv_s))

    def seen(self, topic: str) -> bool:
        return topic in self._last

    def silent_s(self, topic: str, now_s: float) -> float:
        """Seconds without a sample of ``topic`` (since start if it never sent one)."""
        return now_s - self._last.get(topic, self._start_s)
