"""What the live view draws that no topic carries: the robot's path, the plan, the deadline.

Pure (messages in, messages out, no clock, no bus), so the viewer's loop stays thin:

- :class:`RobotPath`: ``map -> base_link`` from ``/tf`` (map -> odom -> base_link), one pose
  every :data:`PATH_STEP_M` moved, as a ``nav_msgs/Path`` in the map frame;
- :func:`plan_markers`: a ``visualization_msgs/MarkerArray`` of the newest ``/planner/plan``:
  a line from the robot through each group's target in plan order, a sphere and the order
  number at each (the planner declares ``/planner/markers`` but publishes nothing on it);
- :class:`Deadline`: mission time against t_limit for a gauge: elapsed sim time (from the
  plan's ``elapsed_s`` and ``/clock``), remaining time, the plan's estimated end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from services.bus import codec, schema, stamps
from services.bus.tf_buffer import Pose2D, TfBuffer, TfLookupError, quaternion

PATH_STEP_M = 0.05
MAX_PATH_POSES = 20_000
# visualization_msgs/Marker types and actions
SPHERE, LINE_STRIP, TEXT = 2, 4, 9
DELETE_ALL = 3
PLAN_COLOUR = (1.0, 0.55, 0.0, 1.0)  # orange: the step order of summary.png


@dataclass
class RobotPath:
    """The walked path in the map frame, from /tf."""

    tf: TfBuffer = field(default_factory=TfBuffer)
    poses: list[tuple[int, Pose2D]] = field(default_factory=list)

    def add_tf(self, msg: Any) -> bool:
        """Feed one ``TFMessage``; True if the path grew (then :meth:`message` is new)."""
        self.tf.add_message(msg)
        stamp_ns = self.tf.latest_stamp_ns(schema.FRAME_ODOM, schema.FRAME_BASE)
        if stamp_ns is None:
            return False
        try:
            pose = self.tf.lookup(schema.FRAME_MAP, schema.FRAME_BASE, stamp_ns)
        except TfLookupError:
            return False
        if self.poses:
            last = self.poses[-1][1]
            if math.hypot(pose.x_m - last.x_m, pose.y_m - last.y_m) < PATH_STEP_M:
                return False
        self.poses.append((stamp_ns, pose))
        del self.poses[:-MAX_PATH_POSES]
        return True

    @property
    def robot(self) -> Pose2D | None:
        """The newest pose, if any."""
        return self.poses[-1][1] if self.poses else None

    def message(self) -> Any:
        """The path as ``nav_msgs/Path`` (frame ``map``, stamped with the newest pose)."""
        stamp_ns = self.poses[-1][0] if self.poses else 0
        return codec.make("nav_msgs/msg/Path", header=stamps.header(stamp_ns, schema.FRAME_MAP),
                          poses=[_pose_stamped(t, p) for t, p in self.poses])


def _pose_stamped(stamp_ns: int, pose: Pose2D) -> Any:
    return codec.make(
        "geometry_msgs/msg/PoseStamped", header=stamps.header(stamp_ns, schema.FRAME_MAP),
        pose=codec.make("geometry_msgs/msg/Pose", position=_point(pose.x_m, pose.y_m, 0.0),
                        orientation=quaternion(pose.yaw_rad)))


def _point(x: float, y: float, z: float = 0.0) -> Any:
    return codec.make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z))


def _marker(marker_id: int, kind: int, stamp_ns: int, at: tuple[float, float, float],
            scale: tuple[float, float, float], **fields: Any) -> Any:
    r, g, b, a = PLAN_COLOUR
    return codec.make(
        "visualization_msgs/msg/Marker", header=stamps.header(stamp_ns, schema.FRAME_MAP),
        ns="plan", id=marker_id, type=kind, action=0,
        color=codec.make("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a),
        pose=codec.make("geometry_msgs/msg/Pose", position=_point(*at),
                        orientation=quaternion(0.0)),
        scale=codec.make("geometry_msgs/msg/Vector3", x=scale[0], y=scale[1], z=scale[2]),
        **fields)


def plan_markers(plan: Any, robot: Pose2D | None) -> Any:
    """The plan of one cycle as markers (see the module docstring)."""
    stamp_ns = stamps.to_ns(plan.header.stamp)
    clear = codec.make("visualization_msgs/msg/Marker", ns="plan", action=DELETE_ALL,
                       header=stamps.header(stamp_ns, schema.FRAME_MAP))
    targets = [(g.target.x, g.target.y) for g in plan.groups]
    line = ([(robot.x_m, robot.y_m)] if robot is not None else []) + targets
    markers = [clear]
    if len(line) >= 2:
        markers.append(_marker(0, LINE_STRIP, stamp_ns, (0.0, 0.0, 0.0), (0.04, 0.0, 0.0),
                               points=[_point(x, y, 0.05) for x, y in line]))
    for i, (group, (x, y)) in enumerate(zip(plan.groups, targets, strict=True), start=1):
        markers.append(_marker(2 * i - 1, SPHERE, stamp_ns, (x, y, 0.1), (0.2, 0.2, 0.2)))
        markers.append(_marker(2 * i, TEXT, stamp_ns, (x, y, 0.45), (0.0, 0.0, 0.25),
                               text=f"{i} {group.id}"))
    return codec.make("visualization_msgs/msg/MarkerArray", markers=markers)


@dataclass
class Deadline:
    """Mission time against the deadline, for a gauge."""

    t_limit_s: float
    loss: str = "none"
    start_ns: int | None = None  # sim time the mission started (the planner's elapsed 0)
    now_ns: int | None = None
    plan_end_s: float | None = None  # the newest plan's estimated end, mission time

    def on_clock(self, clock_ns: int) -> None:
        """A ``/clock`` tick (sim time)."""
        self.now_ns = clock_ns
        if self.start_ns is None:
            self.start_ns = clock_ns

    def on_plan(self, plan: Any) -> None:
        """A ``/planner/plan``: its stamp and elapsed time fix the mission's start."""
        stamp_ns = stamps.to_ns(plan.header.stamp)
        self.start_ns = stamp_ns - stamps.seconds_to_ns(float(plan.elapsed_s))
        self.now_ns = max(self.now_ns or stamp_ns, stamp_ns)
        self.plan_end_s = float(plan.elapsed_s) + float(plan.time_s)
        self.loss = str(plan.loss) or self.loss

    def message(self) -> dict[str, float | str | None]:
        """The gauge's JSON message (``fraction`` = elapsed / t_limit, 1 = the deadline)."""
        elapsed_s = 0.0
        if self.start_ns is not None and self.now_ns is not None:
            elapsed_s = max(0.0, (self.now_ns - self.start_ns) / stamps.NS_PER_S)
        return {"elapsed_s": elapsed_s, "t_limit_s": self.t_limit_s,
                "remaining_s": self.t_limit_s - elapsed_s,
                "fraction": elapsed_s / self.t_limit_s if self.t_limit_s > 0 else 0.0,
                "plan_end_s": self.plan_end_s, "loss": self.loss}


DEADLINE_SCHEMA = {
    "type": "object",
    "properties": {
        "elapsed_s": {"type": "number"},
        "t_limit_s": {"type": "number"},
        "remaining_s": {"type": "number"},
        "fraction": {"type": "number"},
        "plan_end_s": {"type": ["number", "null"]},
        "loss": {"type": "string"},
    },
}
