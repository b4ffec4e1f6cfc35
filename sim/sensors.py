"""The robot's sensors in a World's PyBullet client: LRF, head camera, odometry.

Conventions (ROS-like, so robot_io can publish them unchanged):

* Poses are ``(x_m, y_m, yaw_rad)`` in the map frame.
* LRF (`sensor_msgs/LaserScan`): beam k has angle ``angle_min + k * increment`` in the robot
  frame, ``angle_min = -fov/2``, counter-clockwise; the beams start at the robot's centre at
  ``height_m`` and never hit the robot (it is in its own collision group). Ranges follow
  REP 117: ``+inf`` = no return within ``range_max``, ``-inf`` = closer than ``range_min``;
  every finite range lies in ``[range_min, range_max]``. Noise: ``N(0, noise_sigma_m^2)``
  added to each finite true range, from the Generator passed in.
* Head camera: pinhole, square pixels, ``fx = fy = (W/2) / tan(hfov/2)``, principal point
  ``((W-1)/2, (H-1)/2)`` (OpenCV pixel-centre convention); the vertical FOV given to
  ``computeProjectionMatrixFOV`` is ``2 atan((H/2) / fy)``. The eye sits
  :data:`CAMERA_FORWARD_M` ahead of the neck axis, at ``height_m``, turned by the head pan
  and tilted by ``tilt`` (negative = down). TinyRenderer, ``shadow=0``, explicit light.
  Depth (metres along the optical axis, registered to the RGB) gets ``N(0, (k z^2)^2)`` noise;
  pixels that see nothing are ``+inf``.
* Odometry: the true motion plus a seeded random-walk drift (per step of length ds the xy
  error gains ``N(0, sigma^2 ds)`` per axis and the yaw ``N(0, sigma^2 ds)`` rad).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p

from sim.geometry import wrap_angle_rad
from sim.scenario import CameraSpec, LrfSpec, OdometrySpec
from sim.world import SENSOR_RAY_MASK

Pose2 = tuple[float, float, float]

CAMERA_FORWARD_M = 0.12
"""Eye offset ahead of the neck axis (outside the head, so the body is never in view)."""

CAMERA_NEAR_M = 0.05
CAMERA_FAR_M = 25.0
LIGHT_DIRECTION = (0.4, 0.3, 1.0)
"""Fixed light (pybullet's lightDirection persists between calls, so always pass it)."""


def check_pose(pose: Pose2) -> Pose2:
    """Return the pose as floats; ValueError if it is not 3 finite numbers."""
    try:
        x, y, yaw = (float(v) for v in pose)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"pose must be (x_m, y_m, yaw_rad), got {pose!r}") from exc
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ValueError(f"pose must be finite, got {pose!r}")
    return x, y, yaw


LRF_RAY_THREADS = 2
"""Threads Bullet casts a scan's rays on. Each ray is cast alone, so the ranges are the same
for any count (``tests/sim/test_sensors.py``). In lockstep robot_io's main thread is the
mission's critical path and a scan is a fifth of it; on two threads a 1081-beam scan took
1.5-1.7 ms of wall time against 2.4-2.5 ms on one, for 0.1-0.5 ms more CPU, and all of the
machine's threads (``0``) were no faster than two (``python benchmarks/sim.py``)."""


class Lrf:
    """A planar laser range finder (``rayTestBatch``) in a World's client.

    ``static_world``: nothing but the robot (which the rays never hit) moves in the world, so
    a scan from the pose of the previous one has the same true ranges; they are kept and
    not cast again (a robot dwelling to verify scans the same pose at 10 Hz). Noise is
    drawn for every scan either way. Off by default: tests move bodies between scans.
    """

    def __init__(self, spec: LrfSpec, client: int, static_world: bool = False) -> None:
        self.spec = spec
        self.client = client
        self.static_world = static_world
        self._last: tuple[Pose2, np.ndarray] | None = None
        self.angle_min_rad = -math.radians(spec.fov_deg) / 2.0
        self.angle_increment_rad = math.radians(spec.step_deg)
        self.angles_rad = self.angle_min_rad + self.angle_increment_rad * np.arange(spec.n_beams)
        self.angle_max_rad = float(self.angles_rad[-1])

    def true_ranges(self, pose: Pose2) -> np.ndarray:
        """Noise-free ranges (REP 117 conventions) from a pose."""
        x, y, yaw = check_pose(pose)
        if self.static_world and self._last is not None and self._last[0] == (x, y, yaw):
            return self._last[1].copy()
        a = self.angles_rad + yaw
        h = self.spec.height_m
        origin = np.array([x, y, h])
        dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        starts = np.repeat(origin[None], len(a), axis=0)
        ends = origin + dirs * self.spec.range_max_m
        hits = p.rayTestBatch(  # takes (N, 3) arrays as they are: no lists to build
            starts, ends, collisionFilterMask=SENSOR_RAY_MASK, numThreads=LRF_RAY_THREADS,
            physicsClientId=self.client,
        )
        frac = np.array([hit[2] if hit[0] >= 0 else np.inf for hit in hits])
        ranges = self._conventions(frac * self.spec.range_max_m)
        if self.static_world:
            self._last = ((x, y, yaw), ranges.copy())
        return ranges

    def scan(self, pose: Pose2, rng: np.random.Generator | None) -> np.ndarray:
        """Ranges with Gaussian noise (none if rng is None), REP 117 conventions."""
        ranges = self.true_ranges(pose)
        if rng is not None and self.spec.noise_sigma_m > 0.0:
            noise = rng.normal(0.0, self.spec.noise_sigma_m, ranges.shape)
            finite = np.isfinite(ranges)
            ranges = np.where(finite, ranges + noise, ranges)
            ranges = self._conventions(ranges)
        return ranges.astype(np.float32)

    def _conventions(self, ranges: np.ndarray) -> np.ndarray:
        out = ranges.astype(float).copy()
        out[out > self.spec.range_max_m] = np.inf
        out[out < self.spec.range_min_m] = -np.inf
        return out


@dataclass(frozen=True)
class CameraInfo:
    """Pinhole intrinsics (sensor_msgs/CameraInfo fields, no distortion)."""

    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def k(self) -> list[float]:
        """Row-major 3x3 camera matrix K."""
        return [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]

    @property
    def p(self) -> list[float]:
        """Row-major 3x4 projection matrix P (monocular: [K | 0])."""
        return [self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0]

    @property
    def vfov_rad(self) -> float:
        """Vertical field of view."""
        return 2.0 * math.atan((self.height_px / 2.0) / self.fy)


@dataclass(frozen=True)
class CameraPose:
    """Camera eye position and optical-frame axes in the map frame.

    ``rotation`` columns are the optical frame's x (right), y (down), z (forward) axes, so
    ``p_map = eye_m + rotation @ p_optical``.
    """

    eye_m: np.ndarray
    rotation: np.ndarray

    def project(self, info: CameraInfo, pts_map: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) and depths (N,) of map points (depth <= 0: behind)."""
        pts = np.atleast_2d(np.asarray(pts_map, dtype=float))
        cam = (pts - self.eye_m) @ self.rotation
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = info.fx * cam[:, 0] / z + info.cx
            v = info.fy * cam[:, 1] / z + info.cy
        return np.stack([u, v], axis=1), z


@dataclass(frozen=True)
class Frame:
    """One rendered camera frame."""

    rgb: np.ndarray  # HxWx3 uint8
    depth_m: np.ndarray  # HxW float32, +inf where nothing is seen
    segmentation: np.ndarray  # HxW int32 body unique id (-1 = none)
    camera_pose: CameraPose


STEREO_BASELINE_M = 0.12
DISPARITY_STEP_PX = 1.0 / 8.0  # sub-pixel resolution of the block matcher


def stereo_depth(depth_m: np.ndarray, fx_px: float, noise_k: float, rng: np.random.Generator,
                 near_m: float) -> np.ndarray:
    """Depth as a stereo camera measures it: from a noisy disparity, quantised to 1/8 px.

    Disparity d = f b / z gets Gaussian noise of sigma k f b px, so the depth error grows
    with the square of range (sigma_z ~ k z^2, the paper's stereo head) and takes the
    discrete values real block matchers give (which also keeps recordings compressible).
    Float32 throughout; the background (non-finite) is set by the caller.
    """
    fb = np.float32(fx_px * STEREO_BASELINE_M)
    disparity = fb / np.maximum(depth_m, np.float32(near_m))
    disparity += rng.standard_normal(depth_m.shape, dtype=np.float32) * np.float32(noise_k * fb)
    step = np.float32(DISPARITY_STEP_PX)
    disparity = np.maximum(np.round(disparity / step), np.float32(1.0)) * step
    return np.maximum(fb / disparity, np.float32(near_m))


def _nearest_index(n_src: int, n_dst: int) -> np.ndarray:
    """For each of ``n_dst`` pixels along an axis, the source pixel of ``n_src`` (same extent)
    whose cell holds its centre: ``floor((i + 0.5) n_src / n_dst)``."""
    return (np.arange(n_dst) * 2 + 1) * n_src // (2 * n_dst)


DETAIL_MARGIN_PX = 16
"""Full-size pixels drawn around a textured body's projection: perception's tests look past
a blob's outline (occlusion ring 4 px, fragments within 6 px, the image border 2 px), and
SIFT's keypoints near the face's edge see a few pixels beyond it."""

DETAIL_MAX_FRACTION = 0.5
"""Textured bodies covering more of the frame than this: one full-size draw instead. A
TinyRenderer draw costs about 4.6 ms plus 62 ms per 640x480 frame's area drawn (an empty view
vs a full one: ``python benchmarks/sim.py``), so the background at half size (a quarter of the
area) plus n crops is cheaper while the crops cover less than (46.5 - 4.6 n) / 62 of the
frame: 0.68 for one crop, 0.53 for three."""

Rect = tuple[int, int, int, int]  # u0, v0, u1, v1: pixel columns u0..u1-1, rows v0..v1-1


def merge_rects(rects: list[Rect]) -> list[Rect]:
    """Rectangles merged until none overlaps another (each merge: their bounding box), so no
    pixel is drawn twice."""
    out = list(rects)
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i], out[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    out[i] = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]),
                              max(a[3], b[3]))
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return out


_BOX_EDGES = tuple((i, i ^ bit) for i in range(8) for bit in (1, 2, 4) if not i & bit)
"""The 12 edges of a box whose corners are numbered by their (x, y, z) bits (4, 2, 1)."""


class HeadCamera:
    """The head camera rendered with TinyRenderer in a World's client.

    Given ``detail_bodies`` (the world's textured boxes, targets and distractors: all that
    colour detection and SIFT look at) and ``spec.background_subsample`` n > 1 (and no
    supersampling), a frame is drawn in levels of detail: the whole view at 1/n of the size,
    scaled up (bilinear RGB, nearest depth and segmentation), then each of those bodies drawn
    again at full size in its own crop of the frustum, which gives a full-size draw's pixels
    there (up to a texel's rounding at a few pixels in 10^4: tested). Only the untextured,
    flat-coloured surfaces (walls, floor, furniture; ``sim.world``'s colours) are drawn at
    1/n, so a frame costs a fraction of a full draw (TinyRenderer's cost is per pixel) and
    keeps the camera's size and intrinsics.
    Without ``detail_bodies`` (None) every frame is drawn at full size.
    """

    def __init__(self, spec: CameraSpec, client: int,
                 detail_bodies: Sequence[int] | None = None) -> None:
        self.spec = spec
        self.client = client
        self.detail_bodies = None if detail_bodies is None else tuple(detail_bodies)
        w, h = spec.width_px, spec.height_px
        fx = (w / 2.0) / math.tan(math.radians(spec.hfov_deg) / 2.0)
        self.info = CameraInfo(w, h, fx, fx, (w - 1) / 2.0, (h - 1) / 2.0)
        self._proj = p.computeProjectionMatrixFOV(
            fov=math.degrees(self.info.vfov_rad), aspect=w / h, nearVal=CAMERA_NEAR_M,
            farVal=CAMERA_FAR_M, physicsClientId=client,
        )
        self._top_m = CAMERA_NEAR_M * math.tan(self.info.vfov_rad / 2.0)  # at the near plane

    def pose(self, robot_pose: Pose2, pan_rad: float = 0.0, tilt_rad: float | None = None
             ) -> CameraPose:
        """Camera pose for a robot pose, head pan (left +) and tilt (up +)."""
        x, y, yaw = check_pose(robot_pose)
        tilt = math.radians(self.spec.tilt_deg) if tilt_rad is None else float(tilt_rad)
        pan = float(pan_rad)
        if not (math.isfinite(pan) and math.isfinite(tilt)):
            raise ValueError(f"pan/tilt must be finite, got {pan_rad!r}, {tilt_rad!r}")
        heading = yaw + pan
        ch, sh, ct, st = math.cos(heading), math.sin(heading), math.cos(tilt), math.sin(tilt)
        forward = np.array([ch * ct, sh * ct, st])
        right = np.array([sh, -ch, 0.0])
        down = np.cross(forward, right)
        eye = np.array([x + CAMERA_FORWARD_M * ch, y + CAMERA_FORWARD_M * sh,
                        self.spec.height_m])
        return CameraPose(eye, np.stack([right, down, forward], axis=1))

    def render(self, robot_pose: Pose2, pan_rad: float = 0.0, tilt_rad: float | None = None,
               rng: np.random.Generator | None = None, segmentation: bool = True) -> Frame:
        """Render RGB + registered depth (noisy if rng is given) from the head camera, in
        levels of detail when the spec asks (class docstring).

        ``segmentation`` False: no segmentation mask (``Frame.segmentation`` all -1): the
        renderer skips it and the RGB and depth are the same, a few ms less per frame (what
        robot_io publishes has none)."""
        cam = self.pose(robot_pose, pan_rad, tilt_rad)
        size = (self.info.width_px, self.info.height_px)
        ss = self.spec.supersample
        n = self.spec.background_subsample
        lod = n > 1 and ss == 1 and self.detail_bodies is not None
        rects = self.detail_rects(cam) if lod else None
        if rects is None:
            rgb, buf, seg = self._draw(cam, size[0] * ss, size[1] * ss, segmentation)
        else:
            rgb, buf, seg = self._draw_in_detail(cam, rects, n, segmentation)
        near, far = CAMERA_NEAR_M, CAMERA_FAR_M
        background = buf >= np.float32(1.0 - 1e-6)
        depth = np.float32(far * near) / (np.float32(far) - np.float32(far - near) * buf)
        if ss > 1:
            rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
            depth = depth[ss // 2 :: ss, ss // 2 :: ss]
            background = background[ss // 2 :: ss, ss // 2 :: ss]
            seg = seg[ss // 2 :: ss, ss // 2 :: ss] if seg is not None else None
        if rng is not None and self.spec.depth_noise_k > 0.0:
            depth = stereo_depth(depth, self.info.fx, self.spec.depth_noise_k, rng, near)
        depth[background] = np.inf
        if seg is None:
            seg = np.full(depth.shape, -1, dtype=np.int32)
        else:
            seg = np.where(seg < 0, -1, seg & ((1 << 24) - 1))
        return Frame(np.ascontiguousarray(rgb), np.ascontiguousarray(depth), seg, cam)

    def detail_rects(self, cam: CameraPose) -> list[Rect] | None:
        """The frame's rectangles that hold a textured body (:meth:`box_rect`), merged; None
        when one full-size draw is the better choice: they cover more than
        ``DETAIL_MAX_FRACTION`` of the frame."""
        w, h = self.info.width_px, self.info.height_px
        rects: list[Rect] = []
        for body in self.detail_bodies or ():
            lo, hi = p.getAABB(body, physicsClientId=self.client)
            rect = self.box_rect(cam, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
            if rect is not None:
                rects.append(rect)
        rects = merge_rects(rects)
        if sum((r[2] - r[0]) * (r[3] - r[1]) for r in rects) > DETAIL_MAX_FRACTION * w * h:
            return None
        return rects

    def box_rect(self, cam: CameraPose, lo_m: np.ndarray, hi_m: np.ndarray) -> Rect | None:
        """The pixels (plus ``DETAIL_MARGIN_PX``) where an axis-aligned box ``lo..hi`` can
        appear, or None if nowhere: the box is culled when all its corners lie outside one
        side of the frustum (behind the near plane, or beyond an image edge); where it
        crosses the near plane, its edges are cut there, so the part in front of the camera
        is what is projected (a box beside the robot, half behind the camera, is not seen)."""
        info = self.info
        w, h = info.width_px, info.height_px
        corners = np.array([(x, y, z) for x in (lo_m[0], hi_m[0]) for y in (lo_m[1], hi_m[1])
                            for z in (lo_m[2], hi_m[2])])
        c = (corners - cam.eye_m) @ cam.rotation  # camera frame: x right, y down, z ahead
        x, y, z = c[:, 0], c[:, 1], c[:, 2]
        sides = (info.fx * x + (info.cx + 0.5) * z, (w - 0.5 - info.cx) * z - info.fx * x,
                 info.fy * y + (info.cy + 0.5) * z, (h - 0.5 - info.cy) * z - info.fy * y,
                 z - CAMERA_NEAR_M)  # >= 0 inside each half-space of the frustum
        if any(np.all(side < 0) for side in sides):
            return None
        front = z > CAMERA_NEAR_M
        pts = [c[front]]
        for i, j in _BOX_EDGES:  # cut the edges that cross the near plane
            if front[i] != front[j]:
                t = (CAMERA_NEAR_M - z[i]) / (z[j] - z[i])
                pts.append((c[i] + t * (c[j] - c[i]))[None])
        q = np.concatenate(pts)
        zq = np.maximum(q[:, 2], CAMERA_NEAR_M)
        u = info.fx * q[:, 0] / zq + info.cx
        v = info.fy * q[:, 1] / zq + info.cy
        u0 = max(0, math.floor(float(u.min()) + 0.5) - DETAIL_MARGIN_PX)
        v0 = max(0, math.floor(float(v.min()) + 0.5) - DETAIL_MARGIN_PX)
        u1 = min(w, math.ceil(float(u.max()) + 0.5) + DETAIL_MARGIN_PX)
        v1 = min(h, math.ceil(float(v.max()) + 0.5) + DETAIL_MARGIN_PX)
        return (u0, v0, u1, v1) if u0 < u1 and v0 < v1 else None

    def _draw_in_detail(self, cam: CameraPose, rects: list[Rect], n: int, segmentation: bool
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The frame at 1/n scaled up, with each rectangle drawn again at full size."""
        w, h = self.info.width_px, self.info.height_px
        sw, sh = max(1, w // n), max(1, h // n)
        rgb_s, buf_s, seg_s = self._draw(cam, sw, sh, segmentation)
        rgb = cv2.resize(rgb_s, (w, h), interpolation=cv2.INTER_LINEAR)
        rows, cols = _nearest_index(sh, h)[:, None], _nearest_index(sw, w)
        buf = buf_s[rows, cols]
        seg = seg_s[rows, cols] if seg_s is not None else None
        for u0, v0, u1, v1 in rects:
            crop_rgb, crop_buf, crop_seg = self._draw(cam, u1 - u0, v1 - v0, segmentation,
                                                      self._crop_projection((u0, v0, u1, v1)))
            rgb[v0:v1, u0:u1] = crop_rgb
            buf[v0:v1, u0:u1] = crop_buf
            if seg is not None and crop_seg is not None:
                seg[v0:v1, u0:u1] = crop_seg
        return rgb, buf, seg

    def _crop_projection(self, rect: Rect) -> tuple[float, ...]:
        """The projection of the frustum's part that shows pixels ``rect`` of the frame: a
        draw of that size with it has a full-size draw's pixels there (tested)."""
        u0, v0, u1, v1 = rect
        w, h = self.info.width_px, self.info.height_px
        top = self._top_m
        right = top * w / h
        return p.computeProjectionMatrix(
            right * (2.0 * u0 / w - 1.0), right * (2.0 * u1 / w - 1.0),
            top * (1.0 - 2.0 * v1 / h), top * (1.0 - 2.0 * v0 / h),
            CAMERA_NEAR_M, CAMERA_FAR_M, physicsClientId=self.client)

    def _draw(self, cam: CameraPose, w: int, h: int, segmentation: bool,
              projection: tuple[float, ...] | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """TinyRenderer's RGB (h, w, 3) uint8, depth buffer (h, w) float32 and raw
        segmentation (or None) of a w x h image: the camera's whole field of view, or the
        crop of it ``projection`` gives."""
        forward = cam.rotation[:, 2]
        up = -cam.rotation[:, 1]
        view = p.computeViewMatrix(cam.eye_m.tolist(), (cam.eye_m + forward).tolist(),
                                   up.tolist(), physicsClientId=self.client)
        _, _, rgba, depth_buf, seg = p.getCameraImage(
            w, h, viewMatrix=view, projectionMatrix=projection or self._proj, shadow=0,
            lightDirection=list(LIGHT_DIRECTION), lightAmbientCoeff=0.6,
            lightDiffuseCoeff=0.4, lightSpecularCoeff=0.0,
            renderer=p.ER_TINY_RENDERER,
            flags=0 if segmentation else p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
        buf = np.asarray(depth_buf, dtype=np.float32).reshape(h, w)
        seg_px = np.asarray(seg, dtype=np.int32).reshape(h, w) if segmentation else None
        return rgb, buf, seg_px


class Odometry:
    """Dead-reckoned pose: true increments plus an optional seeded random-walk drift."""

    def __init__(self, spec: OdometrySpec, start_pose: Pose2, rng: np.random.Generator) -> None:
        self.spec = spec
        self.rng = rng
        self.pose: Pose2 = check_pose(start_pose)
        self.distance_m = 0.0

    def update(self, old_true: Pose2, new_true: Pose2) -> Pose2:
        """Apply the true motion old -> new (expressed in the robot frame) plus drift."""
        x0, y0, t0 = old_true
        x1, y1, t1 = new_true
        c, s = math.cos(t0), math.sin(t0)
        dx_r = c * (x1 - x0) + s * (y1 - y0)
        dy_r = -s * (x1 - x0) + c * (y1 - y0)
        dyaw = wrap_angle_rad(t1 - t0)
        ds = math.hypot(dx_r, dy_r)
        sigma = self.spec.drift_sigma_per_m
        if sigma > 0.0 and ds > 0.0:
            ex, ey, eyaw = self.rng.normal(0.0, sigma * math.sqrt(ds), 3)
            dx_r, dy_r, dyaw = dx_r + ex, dy_r + ey, dyaw + eyaw
        ox, oy, oyaw = self.pose
        co, so = math.cos(oyaw), math.sin(oyaw)
        self.pose = (ox + co * dx_r - so * dy_r, oy + so * dx_r + co * dy_r,
                     wrap_angle_rad(oyaw + dyaw))
        self.distance_m += ds
        return self.pose
