"""perception service: colour candidates, SIFT verification, orientation beliefs.

Inputs: ``/camera/image_raw`` (rgb8/bgr8), ``/camera/depth`` (32FC1 m, registered),
``/camera/camera_info``, ``/tf`` (camera pose at each image's stamp), ``/robot/status``
(which action an image belongs to; an action's end).
Outputs: ``/perception/candidates`` (eis_msgs/CandidateArray: id, class, position and
covariance, state, orientation belief, inliers history; ``last_image_stamp`` = every image
up to it processed) and ``/perception/markers`` (visualization_msgs/MarkerArray).

Every image feeds colour detection and the tracker. SIFT verification runs on the images of
``verify`` actions and, unless the mission says ``verify_still_images = false`` (the paper's
protocol: observe for the map and candidates, verify by local features), on every image the
camera took standing still: the capture of an observation or a look-around, whose camera
pose (``/tf``) did not change through the half of the robot's declared capture dwell
(``robot.capture_s``) before it. Images taken while walking or turning are not matched.
Prior knowledge: the mission's catalog (per-face reference images and box sizes) and its
appearance model (default: the shipped one).

Acknowledgements are independent of each other: one still waiting for its last image never
holds back a later one that is complete. A ``/robot/status`` (or image) stamped further
ahead of the newest sensor stamp seen than ``limits.MAX_STAMP_AHEAD_NS`` (derived there from
robot_io's bounds on an action's duration) is rejected: logged once, counted in ``rejected``.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from services.bus import codec, limits, schema, stamps
from services.bus.cli_args import add_bus_args
from services.bus.node_runner import Output, ReactiveHandler, Rejections, service_main
from services.bus.tf_buffer import TfBuffer, TfLookupError
from services.bus.zenoh_bus import Received
from services.mission.load import (
    add_mission_args,
    appearance_model,
    check_mission,
    mission_from_args,
    reference_images,
)
from services.perception.core.camera import CameraPose, Intrinsics
from services.perception.core.pipeline import PerceptionCore
from services.perception.core.tracker import REJECTED, VERIFIED
from services.perception.ref_store import default_store

log = logging.getLogger("perception")

STATE_CODES = {"candidate": 0, VERIFIED: 1, REJECTED: 2}
TERMINAL_STATES = (2, 3)
RUNNING = 1
# A frame waits for its image, depth, camera_info (robot_io sends all three with one stamp)
# and camera pose however long they take: what is processed, and in which order, must not
# depend on when messages arrive (topics overtake each other on Zenoh). Only a frame stuck
# this long in wall time (a part was lost: a fault) is dropped, live only (tick).
FRAME_WAIT_WALL_S = 10.0
COLOURS = {0: (0.0, 1.0, 0.0), 1: (0.0, 0.5, 1.0), 2: (0.5, 0.5, 0.5)}
# A camera "still" through its window moved less than this (localisation jitter of a standing
# robot; a camera creeping 2 cm or turning 1 deg in a quarter second blurs by under a pixel)
STILL_TOLERANCE_M = 0.02
STILL_TOLERANCE_RAD = 0.0175


@dataclass
class PerceptionHandler(ReactiveHandler):
    """Perception as a message handler (see the module docstring)."""

    core: PerceptionCore
    name: str = "perception"
    inputs: tuple = (schema.CAMERA_INFO, schema.IMAGE, schema.DEPTH, schema.TF,
                     schema.ROBOT_STATUS)
    outputs: tuple = (schema.CANDIDATES, schema.PERCEPTION_MARKERS)
    requires: tuple = ()
    tf: TfBuffer = field(default_factory=TfBuffer)
    intrinsics: Intrinsics | None = None  # of the last frame (or a camera_info without one)
    infos: dict[int, Intrinsics] = field(default_factory=dict)
    images: dict[int, Any] = field(default_factory=dict)
    depths: dict[int, Any] = field(default_factory=dict)
    verify_windows: list[list[Any]] = field(default_factory=list)  # [start, end] stamps
    # SIFT also on an image whose camera stood still this long before it (None: verify only)
    still_s: float | None = None
    acks: list[tuple[int, int, str]] = field(default_factory=list)  # (upto, image, action)
    seen_image_ns: int = 0
    last_image_ns: int = 0
    frames_dropped: int = 0
    rejected: Rejections = field(default_factory=lambda: Rejections("perception"))
    _stuck_since_s: float | None = None  # wall time the oldest pending frame began waiting

    def handle(self, received: Received) -> Sequence[Output]:
        topic, msg = received.topic, received.msg
        if topic is schema.TF:
            self.tf.add_message(msg)
        elif topic is schema.CAMERA_INFO:
            self.infos[stamps.to_ns(msg.header.stamp)] = Intrinsics.from_k(
                np.asarray(msg.k), msg.width, msg.height)
        elif topic is schema.ROBOT_STATUS:
            if not self._future_status(msg):
                self._on_status(msg)
        elif topic in (schema.IMAGE, schema.DEPTH):
            stamp_ns = stamps.to_ns(msg.header.stamp)
            problem = limits.stamp_ahead_problem(stamp_ns, self._newest_sensor_ns())
            if problem:
                self.rejected.reject("future_stamp", topic.name, problem)
            else:
                store = self.images if topic is schema.IMAGE else self.depths
                store[stamp_ns] = msg
        return self._process_ready() + self._acknowledge()

    def _on_status(self, msg: Any) -> None:
        """Open or close a verify window; queue the acknowledgement of an ended action."""
        if msg.state == RUNNING and msg.action == "verify":
            self.verify_windows.append([stamps.to_ns(msg.header.stamp), None])
        elif msg.state in TERMINAL_STATES:
            if msg.action == "verify" and self.verify_windows:
                self.verify_windows[-1][1] = stamps.to_ns(msg.header.stamp)
            self.acks.append((stamps.to_ns(msg.last_sensor_stamp),
                              stamps.to_ns(msg.last_image_stamp), msg.action))

    def _process_ready(self) -> list[Output]:
        """Process frames in stamp order while the oldest one is complete (image, depth,
        camera_info and camera pose all arrived); a frame never overtakes an older one."""
        outputs: list[Output] = []
        newest_tf = self.tf.latest_stamp_ns(schema.FRAME_ODOM, schema.FRAME_BASE) or 0
        for stamp_ns in sorted(set(self.images) | set(self.depths)):
            complete = (stamp_ns in self.images and stamp_ns in self.depths
                        and stamp_ns in self.infos and newest_tf >= stamp_ns)
            if not complete:
                break
            outputs += self._take(stamp_ns)
        return outputs

    def _take(self, stamp_ns: int) -> list[Output]:
        """Process (or, with a part missing, drop) the frame at ``stamp_ns``."""
        image, depth = self.images.pop(stamp_ns, None), self.depths.pop(stamp_ns, None)
        if stamp_ns in self.infos:
            self.intrinsics = self.infos.pop(stamp_ns)
        self.seen_image_ns = max(self.seen_image_ns, stamp_ns)
        self._stuck_since_s = None
        for old in [t for t in self.infos if t < stamp_ns]:
            del self.infos[old]  # camera_info of frames that never came
        if image is None or depth is None:
            self._drop(stamp_ns, "image without depth (or depth without image)")
            return []
        if self._process(stamp_ns, image, depth):
            return self._publish(self.last_image_ns)
        return []

    def tick(self, wall_s: float) -> Sequence[Output]:
        """Fault path: the oldest frame has waited ``FRAME_WAIT_WALL_S`` for a lost part."""
        pending = set(self.images) | set(self.depths)
        if not pending:
            self._stuck_since_s = None
            return ()
        if self._stuck_since_s is None:
            self._stuck_since_s = wall_s
            return ()
        if wall_s - self._stuck_since_s < FRAME_WAIT_WALL_S:
            return ()
        oldest = min(pending)
        log.warning("frame at %.3f s still incomplete after %.0f s: dropping it",
                    oldest / 1e9, FRAME_WAIT_WALL_S)
        if oldest not in self.infos and self.intrinsics is not None:
            self.infos[oldest] = self.intrinsics  # a lost camera_info: use the last one
        return self._take(oldest) + self._process_ready() + self._acknowledge()

    def _newest_sensor_ns(self) -> int | None:
        """The newest pose or processed image stamp (None before any): the node's clock."""
        newest_tf = self.tf.latest_stamp_ns(schema.FRAME_ODOM, schema.FRAME_BASE)
        if newest_tf is None and not self.seen_image_ns:
            return None
        return max(newest_tf or 0, self.seen_image_ns)

    def _future_status(self, msg: Any) -> bool:
        """Reject (log once, count) a status stamped implausibly far ahead of our sensors."""
        stamp_ns = max(stamps.to_ns(msg.header.stamp), stamps.to_ns(msg.last_sensor_stamp),
                       stamps.to_ns(msg.last_image_stamp))
        problem = limits.stamp_ahead_problem(stamp_ns, self._newest_sensor_ns())
        if problem:
            self.rejected.reject("future_stamp", schema.ROBOT_STATUS.name, problem)
        return problem is not None

    def _acknowledge(self) -> list[Output]:
        """Publish for each ended action once its last image has been processed.

        Topics may arrive out of order with each other (a status before the action's last
        depth image), so the acknowledgement waits for that frame, not for the status. Genuine
        acknowledgements come in stamp order, so one that is complete never has an earlier
        one still waiting; a bogus one (queued before any sensor stamp was seen) waits alone,
        and goes once it is found too far in the future.
        """
        outputs: list[Output] = []
        newest_ns, waiting_acks = self._newest_sensor_ns(), []
        for upto_ns, image_ns, action in self.acks:
            problem = limits.stamp_ahead_problem(max(upto_ns, image_ns), newest_ns)
            if problem:
                self.rejected.reject("future_stamp", schema.ROBOT_STATUS.name, problem)
                continue
            waiting = any(t <= image_ns for t in (*self.images, *self.depths))
            if self.seen_image_ns < image_ns or waiting:
                waiting_acks.append((upto_ns, image_ns, action))
                continue
            outputs += self._publish(max(upto_ns, self.last_image_ns))
        self.acks = waiting_acks
        return outputs

    def _process(self, stamp_ns: int, image: Any, depth: Any) -> bool:
        if self.intrinsics is None:
            return self._drop(stamp_ns, "no camera_info yet")
        try:
            cam = self.tf.lookup(schema.FRAME_MAP, image.header.frame_id or schema.FRAME_CAMERA,
                                 stamp_ns)
        except TfLookupError as exc:
            return self._drop(stamp_ns, f"no camera pose ({exc})")
        pose = CameraPose.from_yaw_pitch([cam.x_m, cam.y_m, cam.z_m], cam.yaw_rad, cam.pitch_rad)
        rgb = _image_array(image)
        depth_m = _depth_array(depth)
        if rgb is None or depth_m is None:
            return self._drop(stamp_ns, f"malformed image ({image.encoding}, {depth.encoding})")
        verify = self._is_verify(stamp_ns) or self._is_still(image.header.frame_id, stamp_ns, cam)
        self.core.process_frame(stamp_ns / 1e9, rgb, image.encoding, depth_m, self.intrinsics,
                                pose, verify=verify)
        self.last_image_ns = max(self.last_image_ns, stamp_ns)
        return True

    def _is_verify(self, stamp_ns: int) -> bool:
        """Whether the image was taken during a verify action (by stamp: order-proof)."""
        return any(start <= stamp_ns and (end is None or stamp_ns <= end)
                   for start, end in self.verify_windows)

    def _is_still(self, frame_id: str, stamp_ns: int, cam: Any) -> bool:
        """Whether the camera (pose ``cam`` at the image's stamp) stood still through the
        ``still_s`` before it, by ``/tf`` (which arrives in stamp order, so what it holds
        that far back is settled once the image's own pose is: order-proof)."""
        if self.still_s is None:
            return False
        try:
            was = self.tf.lookup(schema.FRAME_MAP, frame_id or schema.FRAME_CAMERA,
                                 stamp_ns - round(self.still_s * 1e9))
        except TfLookupError:
            return False
        moved_m = math.dist((cam.x_m, cam.y_m, cam.z_m), (was.x_m, was.y_m, was.z_m))
        turned_rad = max(abs(math.remainder(cam.yaw_rad - was.yaw_rad, math.tau)),
                         abs(cam.pitch_rad - was.pitch_rad))
        return moved_m <= STILL_TOLERANCE_M and turned_rad <= STILL_TOLERANCE_RAD

    def _drop(self, stamp_ns: int, why: str) -> bool:
        self.frames_dropped += 1
        log.warning("image at %.3f s dropped: %s [%d dropped]", stamp_ns / 1e9, why,
                    self.frames_dropped)
        return False

    def _coverage_grid(self, header: Any) -> Any:
        return _coverage_msg(self.core.coverage, header)

    def _publish(self, upto_ns: int) -> list[Output]:
        cands, markers = [], []
        for i, tr in enumerate(self.core.candidates()):
            state = STATE_CODES.get(tr.state, 0)
            pos = tr.position_m
            cov = tr.covariance_m2
            cands.append(codec.make(
                "eis_msgs/msg/Candidate", id=tr.id, class_name=tr.class_name,
                position=codec.make("geometry_msgs/msg/Point", x=float(pos[0]),
                                    y=float(pos[1]), z=float(pos[2])),
                covariance_xy=[cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1]], state=state,
                orientation_belief=np.asarray(tr.belief, dtype=float),
                inliers_history=[int(v) for v in tr.inliers_history],
                detections=int(tr.detections),
                p_real=float(tr.p_target), p_real_prior=float(self.core.tracker.cfg.p_real_prior),
            ))
            markers.append(_marker(i, tr.id, pos, state, upto_ns))
        header = stamps.header(self.last_image_ns, schema.FRAME_MAP)
        array = codec.make(schema.CANDIDATES.type, header=header,
                           last_image_stamp=stamps.from_ns(upto_ns), candidates=cands,
                           coverage=self._coverage_grid(header))
        return [Output(schema.CANDIDATES, array),
                Output(schema.PERCEPTION_MARKERS,
                       codec.make(schema.PERCEPTION_MARKERS.type, markers=markers))]


def _coverage_msg(coverage: Any, header: Any) -> Any:
    """The cells the camera has looked at as a nav_msgs/OccupancyGrid (0 looked, -1 not)."""
    x0, y0, width, height, data = coverage.to_grid()
    info = codec.make(
        "nav_msgs/msg/MapMetaData", map_load_time=header.stamp,
        resolution=float(coverage.cfg.resolution_m), width=width, height=height,
        origin=codec.make("geometry_msgs/msg/Pose",
                          position=codec.make("geometry_msgs/msg/Point", x=x0, y=y0),
                          orientation=codec.make("geometry_msgs/msg/Quaternion", w=1.0)))
    return codec.make("nav_msgs/msg/OccupancyGrid", header=header, info=info, data=data)


def _image_array(msg: Any) -> np.ndarray | None:
    channels = {"rgb8": 3, "bgr8": 3}.get(msg.encoding)
    data = np.asarray(msg.data, dtype=np.uint8)
    if channels is None or data.size != msg.height * msg.width * channels:
        return None
    return data.reshape(msg.height, msg.width, channels)


def _depth_array(msg: Any) -> np.ndarray | None:
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.encoding != "32FC1" or data.size != msg.height * msg.width * 4:
        return None
    return data.view(np.float32).reshape(msg.height, msg.width)


def _marker(index: int, label: str, pos: np.ndarray, state: int, stamp_ns: int) -> Any:
    r, g, b = COLOURS[state]
    return codec.make(
        "visualization_msgs/msg/Marker", header=stamps.header(stamp_ns, schema.FRAME_MAP),
        ns="candidates", id=index, type=2, action=0, text=label,
        pose=codec.make("geometry_msgs/msg/Pose",
                        position=codec.make("geometry_msgs/msg/Point", x=float(pos[0]),
                                            y=float(pos[1]), z=float(pos[2])),
                        orientation=codec.make("geometry_msgs/msg/Quaternion", w=1.0)),
        scale=codec.make("geometry_msgs/msg/Vector3", x=0.3, y=0.3, z=0.3),
        color=codec.make("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=0.8),
    )


#: OpenCV's threads in this process. One: on a machine shared with the other services (the
#: local stack, compose on one host), a second thread's core is theirs. Measured on two cores
#: (replay of a none-loss paper_fig10 mission): 1.64-1.87 CPU-s with OpenCV's default of two
#: threads, 1.23-1.31 with one, for 1.05-1.25 s against 1.23-1.31 s of wall time alone;
#: outputs are the same bytes. Perception on a machine of its own may pass more.
CV_THREADS = 1


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="eis service perception",
                                description=__doc__.split("\n")[0])
    add_mission_args(p, default="paper_fig10")
    add_bus_args(p)
    p.add_argument("--cv-threads", type=int, default=CV_THREADS,
                   help=f"OpenCV threads (default {CV_THREADS}; 0: OpenCV's own choice)")
    return p.parse_args(argv)


def build_handler(argv: list[str]) -> PerceptionHandler:
    """A fresh perception service for these flags (also what ``eis replay`` builds)."""
    args = parse_args(argv)
    _set_cv_threads(args.cv_threads)
    mission = check_mission(mission_from_args(args))
    sizes = {name: c.size_m for name, c in mission.catalog.items()}
    # SIFT of the reference faces is kept on disk between processes (same result, computed
    # once per machine): services.perception.ref_store
    # robot_io captures after dwelling capture_s; half of it tells such an image from one
    # taken while walking or turning, with room for the pose samples' spacing
    still_s = mission.robot.capture_s / 2.0 if mission.planner.verify_still_images else None
    return PerceptionHandler(PerceptionCore(reference_images(mission), sizes,
                                            model=appearance_model(mission),
                                            ref_store=default_store()), still_s=still_s)


def _set_cv_threads(n: int) -> None:
    """OpenCV's thread count for this process (``--cv-threads``; 0 or less: its default)."""
    cv2.setNumThreads(n if n > 0 else -1)


def main(argv: list[str]) -> int:
    """Entry point of ``eis service perception``."""
    return service_main("perception", argv, build_handler, parse_args)
