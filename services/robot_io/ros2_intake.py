"""Robot samples in, the backend's sensor events out, in stamp order (pure: no Zenoh, no clock).

The ros2 backend's Zenoh callbacks wrap each sample as a :class:`RawSample` (key, payload,
attachment, our monotonic receive time); :class:`Ros2Intake` decodes and checks it
(``ros2_health``), keeps the robot's state (odometry history, map -> odom, latest image and
depth, camera intrinsics) and turns it into :class:`PoseEvent` / :class:`ScanEvent` /
:class:`CameraEvent` for the node to republish under our contract.

Ordering: events are held for ``reorder_s`` of robot time and released sorted by stamp, so
``/clock`` and ``/tf`` go forward even though scans arrive after odometry stamped later. Every
scan and camera frame is preceded by a pose event at its own stamp (odometry interpolated), as
the Backend contract asks; one that arrives after the released stream has passed its stamp is
released alone (consumers interpolate /tf) and counted as ``late``.

Bad samples never raise: a wrong type name, an undecodable payload, a NaN pose or a malformed
attachment is dropped, counted in :attr:`Ros2Intake.counts` and logged once per kind; stamp
and odometry problems also become *faults* (see ``ros2_health``), collected by
:meth:`Ros2Intake.take_faults`. Samples without an attachment are accepted (the bridge sends
none; rmw_zenoh would drop them, we do not need it); samples carrying one of robot_io's own
GIDs (our contract echoed back) are ignored.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

from services.bus import codec
from services.bus.tf_buffer import Pose2D, TfBuffer, TfLookupError
from services.bus.zenoh_bus import unpack_attachment
from services.robot_io import ros2_convert as conv
from services.robot_io.backend import CameraEvent, CameraModel, PoseEvent, SensorEvent
from services.robot_io.ros2_config import Ros2Config
from services.robot_io.ros2_health import OdomJumpGuard, SilenceWatch, StampGuard

log = logging.getLogger("robot_io.ros2")

NS = 1_000_000_000
POSE_TOLERANCE_NS = NS // 2  # a scan's pose may be held this far past the newest odometry
DEPTH_PAIR_NS = NS // 5
"""A depth image stamped this close to a colour frame is that frame's (the nearest one). A
robot's camera publishes the two as separate topics, so the depth image may arrive just after
its frame: a frame waits for it up to this long in receive time, while no depth image stamped
at or after the frame has come, then goes without depth (NaN)."""
DEPTH_KEPT = 8  # the latest depth images kept for pairing (a few frame periods)
ODOM, BASE = "odom", "base_link"  # edge names inside our pose history


@dataclass(frozen=True)
class RawSample:
    """One Zenoh sample of a robot stream, as received."""

    stream: str
    key: str
    payload: bytes
    attachment: bytes | None
    recv_s: float  # our monotonic clock at receipt


@dataclass(order=True)
class _Held:
    stamp_ns: int
    order: int
    kind: str = field(compare=False)
    data: Any = field(compare=False)
    held_s: float = field(compare=False, default=0.0)


@dataclass(frozen=True)
class CameraFrame:
    """The latest camera frame (decoded lazily: JPEG decoding only when an action wants it)."""

    stamp_ns: int
    msg: Any
    recv_s: float = 0.0


class Ros2Intake:
    """Decodes, checks and orders one robot's samples (see the module docstring)."""

    def __init__(self, config: Ros2Config, own_gids: set[bytes], start_s: float) -> None:
        self.config = config
        self.own_gids = own_gids
        self.counts: Counter[str] = Counter()
        self.silence = SilenceWatch(start_s)
        self.stamps = StampGuard(config.max_age_s)
        self.jumps = OdomJumpGuard(config.max_odom_jump_m)
        self.poses = TfBuffer()
        self.camera: CameraModel | None = None
        self.frame: CameraFrame | None = None
        self.depths: deque[tuple[int, Any]] = deque(maxlen=DEPTH_KEPT)
        self.velocity: tuple[float, float] = (0.0, 0.0)
        self._map_to_odom = Pose2D(*config.map_to_odom)
        self._faults: list[str] = []
        self._logged: set[str] = set()
        self._held: list[_Held] = []
        self._order = itertools.count()
        self._released_ns = 0  # newest stamp released so far
        self._latest_odom: tuple[int, Pose2D] | None = None
        self._pose_from_tf = "odom" not in config.streams

    # --- state -------------------------------------------------------------------------
    @property
    def now_ns(self) -> int:
        """The robot's clock: its newest accepted stamp (0 before any)."""
        return self.stamps.now_ns or 0

    @property
    def has_pose(self) -> bool:
        return self._latest_odom is not None

    def odom_pose(self) -> Pose2D | None:
        """The newest odometry pose (odom -> base)."""
        return None if self._latest_odom is None else self._latest_odom[1]

    @property
    def map_to_odom(self) -> Pose2D:
        return self._map_to_odom

    def map_pose(self) -> Pose2D | None:
        """The newest pose of the robot in the map frame."""
        odom = self.odom_pose()
        return None if odom is None else self._map_to_odom.compose(odom)

    def take_faults(self) -> list[str]:
        """Faults found since the last call."""
        faults, self._faults = self._faults, []
        return faults

    def _drop(self, kind: str, msg: str) -> None:
        self.counts[kind] += 1
        if kind not in self._logged or self.counts[kind] in (10, 100, 1000):
            self._logged.add(kind)
            log.warning("dropped robot sample (%s): %s [%d so far]", kind, msg, self.counts[kind])

    def _fault(self, kind: str, msg: str) -> None:
        self._drop(kind, msg)
        self._faults.append(msg)

    # --- input -------------------------------------------------------------------------
    def push(self, raw: RawSample) -> None:
        """Take one sample (never raises on bad input)."""
        type_name = self.config.parse_type(raw.stream, raw.key)
        if type_name is None:
            if raw.key.count("/") > self.config.subscribe_key(raw.stream).count("/") + 1:
                return  # a longer topic under the same prefix (e.g. .../image_raw/compressed)
            self._drop(f"{raw.stream}_wrong_type", f"{raw.key}: not a {raw.stream} type")
            return
        if raw.attachment is None:
            self.counts["no_attachment"] += 1
        else:
            try:
                _, _, gid = unpack_attachment(raw.attachment)
            except ValueError as exc:
                self._drop("bad_attachment", f"{raw.key}: {exc} (payload still used)")
            else:
                if gid in self.own_gids:
                    self.counts["own_echo"] += 1
                    return
        try:
            msg = codec.decode(raw.payload, type_name)
        except codec.CodecError as exc:
            self._drop(f"{raw.stream}_undecodable", str(exc))
            return
        try:
            getattr(self, f"_on_{raw.stream}")(msg, raw)
        except (ValueError, TypeError, AttributeError) as exc:
            self._drop(f"{raw.stream}_invalid", f"{raw.key}: {exc}")

    def _accept(self, stream: str, stamp_ns: int, recv_s: float) -> bool:
        verdict = self.stamps.check(self.config.robot_topic(stream), stamp_ns, recv_s)
        if verdict.accept:
            self.silence.touch(stream, recv_s)
            self.counts[f"{stream}_ok"] += 1
            return True
        if verdict.duplicate:
            self.counts[f"{stream}_duplicate"] += 1
        else:
            self._fault(f"{stream}_stamp", verdict.fault or "")
        return False

    def _on_odom(self, msg: Any, raw: RawSample) -> None:
        stamp, pose, v, w = conv.odom_sample(msg)
        if self._accept("odom", stamp, raw.recv_s):
            self._pose(stamp, pose, v, w, raw.recv_s)

    def _pose(self, stamp: int, pose: Pose2D, v: float, w: float, recv_s: float) -> None:
        jump = self.jumps.check(stamp, pose)
        if jump:
            self._fault("odom_jump", jump)
        self.poses.add(ODOM, BASE, stamp, pose)
        if self._latest_odom is None or stamp >= self._latest_odom[0]:
            self._latest_odom = (stamp, pose)
            self.velocity = (v, w)
        self._hold(stamp, "pose", (pose, v, w), recv_s)

    def _on_tf(self, msg: Any, raw: RawSample) -> None:
        c = self.config
        for parent, child, stamp, pose in conv.tf_edges(msg):
            if (parent, child) == (c.map_frame, c.odom_frame):
                self._map_to_odom = pose
            elif self._pose_from_tf and (parent, child) == (c.odom_frame, c.base_frame):
                if self._accept("tf", stamp, raw.recv_s):
                    self._pose(stamp, pose, 0.0, 0.0, raw.recv_s)

    def _on_scan(self, msg: Any, raw: RawSample) -> None:
        ev = conv.scan_event(msg)
        if self._accept("scan", ev.stamp_ns, raw.recv_s):
            self._hold(ev.stamp_ns, "scan", ev, raw.recv_s)

    def _on_image(self, msg: Any, raw: RawSample) -> None:
        stamp = conv.message_stamp(msg)
        if self._accept("image", stamp, raw.recv_s):
            self.frame = CameraFrame(stamp, msg, raw.recv_s)

    def _on_depth(self, msg: Any, raw: RawSample) -> None:
        stamp = conv.message_stamp(msg)
        if self._accept("depth", stamp, raw.recv_s):
            self.depths.append((stamp, msg))

    def _on_camera_info(self, msg: Any, raw: RawSample) -> None:
        c = self.config
        cam = conv.camera_model(msg, c.camera_z_m, c.camera_x_m, c.camera_tilt_rad)
        self.silence.touch("camera_info", raw.recv_s)
        if cam != self.camera:
            log.info("camera intrinsics from the robot: %s", cam)
        self.camera = cam

    # --- camera frames on demand -------------------------------------------------------
    def grab_frame(self, min_stamp_ns: int, recv_s: float) -> int | None:
        """Queue the latest camera frame if it is stamped at or after ``min_stamp_ns``.

        Returns its stamp (the frame is released, with its pose and the nearest depth image,
        in stamp order), or None if there is no such frame yet, its depth image may still
        come (``DEPTH_PAIR_NS``), or it cannot be decoded (counted).
        """
        frame = self.frame
        if frame is None or frame.stamp_ns < min_stamp_ns:
            return None
        if (self.depths and max(s for s, _ in self.depths) < frame.stamp_ns
                and recv_s - frame.recv_s < DEPTH_PAIR_NS / NS):
            return None  # its depth image may still be on its way (DEPTH_PAIR_NS)
        try:
            rgb = conv.image_rgb(frame.msg)
            depth = None
            near = min(self.depths, key=lambda d: abs(d[0] - frame.stamp_ns), default=None)
            if near is not None and abs(near[0] - frame.stamp_ns) <= DEPTH_PAIR_NS:
                depth = conv.depth_m(near[1])
        except ValueError as exc:
            self._drop("image_invalid", str(exc))
            self.frame = None
            return None
        self.frame = None  # one event per frame
        self._hold(frame.stamp_ns, "camera", (rgb, conv.fit_depth(depth, rgb.shape[:2])), recv_s)
        return frame.stamp_ns

    # --- output ------------------------------------------------------------------------
    def _hold(self, stamp_ns: int, kind: str, data: Any, recv_s: float) -> None:
        heapq.heappush(self._held, _Held(stamp_ns, next(self._order), kind, data, recv_s))

    def pending(self, kind: str) -> int:
        """How many held events of ``kind`` wait for release."""
        return sum(1 for h in self._held if h.kind == kind)

    def release(self, now_s: float, flush: bool = False) -> list[SensorEvent]:
        """Events whose stamp is older than the robot's clock minus the reorder window (or
        that were held more than twice the window of our time), oldest first."""
        window_ns = round(self.config.reorder_s * NS)
        watermark = self.now_ns - window_ns
        events: list[SensorEvent] = []
        while self._held:
            top = self._held[0]
            waited = now_s - top.held_s > 2 * self.config.reorder_s + 0.05
            if not (flush or top.stamp_ns <= watermark or waited):
                break
            heapq.heappop(self._held)
            events.extend(self._events_of(top))
        return events

    def release_newest_pose(self) -> list[SensorEvent]:
        """Only the newest held pose event, dropping everything held before it (start-up: the
        first event out should be as fresh as possible, see ``Ros2Backend.advance``)."""
        poses = [h for h in self._held if h.kind == "pose"]
        if not poses:
            return []
        newest = max(poses)
        self.counts["startup_skipped"] += len(self._held) - 1
        self._held = [h for h in self._held if h.stamp_ns > newest.stamp_ns]
        heapq.heapify(self._held)
        return self._events_of(newest)

    def _events_of(self, held: _Held) -> list[SensorEvent]:
        stamp = held.stamp_ns
        late = stamp < self._released_ns
        if held.kind == "pose":
            if late:
                self.counts["pose_late"] += 1
                return []
            self._released_ns = stamp
            pose, v, w = held.data
            return [PoseEvent(stamp, pose, self._map_to_odom, v, w, 0.0)]
        if held.kind == "scan":
            sensor: SensorEvent = held.data
        else:
            rgb, depth = held.data
            sensor = CameraEvent(stamp, rgb, depth, 0.0)
        if late:
            self.counts[f"{held.kind}_late"] += 1
            return [sensor]
        try:
            pose = self.poses.lookup(ODOM, BASE, stamp, tolerance_ns=POSE_TOLERANCE_NS)
        except TfLookupError as exc:
            self._drop(f"{held.kind}_without_pose", f"no odometry near {stamp} ns: {exc}")
            return []
        self._released_ns = stamp
        v, w = self.velocity
        return [PoseEvent(stamp, pose, self._map_to_odom, v, w, 0.0), sensor]

    def camera_for(self, width_px: int, height_px: int) -> CameraModel | None:
        """The robot's intrinsics scaled to a frame size (None without CameraInfo)."""
        if self.camera is None:
            return None
        return conv.scale_camera(self.camera, width_px, height_px)


def finite_pose(pose: Pose2D | None) -> bool:
    """A pose that exists and has finite coordinates."""
    return pose is not None and all(math.isfinite(v) for v in (pose.x_m, pose.y_m, pose.yaw_rad))
