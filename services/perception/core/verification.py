"""SIFT verification of a candidate against its class's per-surface reference images.

The query (the candidate's image region, or the whole image) is matched query -> reference
against each of the class's six face textures: Lowe ratio test, then a RANSAC homography;
a surface's score is its number of RANSAC inliers, counted only when the homography maps the
reference onto a plausible, non-mirrored convex quadrilateral that is the candidate's own
face (``Candidate``): centred on the candidate's blob, at the candidate's depth (another
object of the class seen behind or beside a same-coloured distractor must not verify it),
and of the size a face of the class has at that depth. The candidate is verified when the
best surface reaches ``threshold`` inliers. Reference descriptors are computed once per
process, or loaded from a ``RefStore`` the caller passes (the node's on-disk cache, keyed by
the face's pixels and OpenCV's version, so a stored result is the one SIFT would compute).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from .boxgeom import N_FACES


@dataclass(frozen=True)
class VerificationConfig:
    """SIFT verification parameters (FACTS.md "SIFT verification")."""

    ratio: float = 0.75
    ransac_px: float = 5.0
    threshold: int = 12  # inliers needed on the best surface
    roi_margin_frac: float = 0.35  # ROI = blob bbox grown by this fraction of its size ...
    roi_margin_px: int = 16  # ... plus this many pixels on each side
    max_roi_side_px: int = 400  # larger ROIs are downscaled (INTER_AREA) before SIFT
    min_quad_area_px: float = 64.0  # the reference's projection must be at least this big
    # the matched face must belong to the candidate: its (in-image) centre inside the blob's
    # bbox grown by this fraction, and its size sqrt(area) within these factors of the size a
    # face of the class has at the blob's depth (when that is given)
    bbox_grow_frac: float = 0.15
    depth_tol_m: float = 0.3  # face depth within tol_m + tol_frac * depth of the blob's
    depth_tol_frac: float = 0.1
    scale_ratio_min: float = 0.5  # sqrt(quad area) / (f * face side / face depth)
    scale_ratio_max: float = 1.5


@dataclass(frozen=True)
class Candidate:
    """What the verifier knows about the candidate whose region it matches."""

    bbox_px: tuple[int, int, int, int]  # the colour blob's x, y, w, h
    depth_image_m: np.ndarray | None = None  # registered depth (NaN = none)
    surface_depth_m: float | None = None  # the blob's depth (median 3D point's z)
    fx_px: float | None = None
    face_side_m: float | None = None  # sqrt of a side face's area


@dataclass(frozen=True)
class SurfaceScores:
    """Result of matching one query against one class's six surfaces."""

    class_name: str
    inliers: np.ndarray  # (6,) int, per-surface score (plausible RANSAC inliers)
    verified: bool
    best_surface: int
    corners_px: np.ndarray | None  # (4, 2) best surface's reference corners in image pixels
    quads_px: np.ndarray | None = None  # (6, 4, 2) every surface's corners (NaN: no match)

    @property
    def best_inliers(self) -> int:
        """Score of the best surface."""
        return int(self.inliers[self.best_surface])


@dataclass(frozen=True)
class _Ref:
    pts: np.ndarray  # (N, 2) float32 keypoint positions
    desc: np.ndarray  # (N, 128) float32
    corners: np.ndarray  # (4, 1, 2) float32 image corners


def _quad_depth(quad_img: np.ndarray, depth_m: np.ndarray | None, n: int = 5) -> float | None:
    """Median depth at n x n points spread inside the quad (those in the image)."""
    if depth_m is None:
        return None
    t = (np.arange(n) + 0.5) / n
    a, b = np.meshgrid(t, t)
    a, b = a.ravel()[:, None], b.ravel()[:, None]
    tl, tr, br, bl = (quad_img[i].astype(float) for i in range(4))
    pts = (1 - b) * ((1 - a) * tl + a * tr) + b * ((1 - a) * bl + a * br)
    h, w = depth_m.shape
    u, v = np.round(pts[:, 0]).astype(int), np.round(pts[:, 1]).astype(int)
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if not ok.any():
        return None
    z = depth_m[v[ok], u[ok]]
    z = z[np.isfinite(z)]
    return float(np.median(z)) if z.size else None


class RefStore(Protocol):
    """Where reference descriptors computed once are kept (see ``services.perception.
    ref_store``): ``get`` returns the stored (points, descriptors) or None; neither raises."""

    def get(self, key: str) -> tuple[np.ndarray, np.ndarray] | None: ...

    def put(self, key: str, pts: np.ndarray, desc: np.ndarray) -> None: ...


def ref_key(gray: np.ndarray) -> str:
    """What a face's SIFT result depends on: its grey pixels, their shape, OpenCV's version
    and the detector's (default) parameters."""
    h = hashlib.sha256()
    h.update(f"sift-default|cv2 {cv2.__version__}|{gray.shape}|{gray.dtype}|".encode())
    h.update(np.ascontiguousarray(gray).tobytes())
    return h.hexdigest()


def _sift() -> cv2.SIFT:
    return cv2.SIFT_create()


def _plausible_quad(quad: np.ndarray, min_area: float, max_area: float) -> bool:
    """Convex, non-mirrored (same winding as the reference), finite, reasonable area."""
    q = quad.reshape(4, 2).astype(float)
    if not np.all(np.isfinite(q)):
        return False
    e = np.roll(q, -1, axis=0) - q
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    if not np.all(cross > 0):  # reference corners wind clockwise-in-image => cross > 0
        return False
    area = 0.5 * float(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1]))
    return min_area <= area <= max_area


class Verifier:
    """Per-class reference descriptors (built once, when the class is first matched: SIFT of
    six faces is a fifth of a second per class, which a mission that never verifies that
    class need not pay at start) and the matching of a query against them."""

    def __init__(self, references: Mapping[str, Sequence[np.ndarray]],
                 cfg: VerificationConfig | None = None, store: RefStore | None = None) -> None:
        """``references[class]``: the six HxWx3 uint8 RGB face images, face order of boxgeom;
        ``store``: where reference descriptors are looked up before being computed."""
        self.cfg = cfg or VerificationConfig()
        self._store = store
        self._sift = _sift()
        self._matcher = cv2.BFMatcher(cv2.NORM_L2)
        for name, faces in references.items():
            if len(faces) != N_FACES:
                raise ValueError(f"class {name}: need {N_FACES} reference faces, got {len(faces)}")
        self._faces = {name: list(faces) for name, faces in references.items()}
        self._refs: dict[str, list[_Ref]] = {}

    @property
    def classes(self) -> list[str]:
        """Classes with references."""
        return list(self._faces)

    def _class_refs(self, class_name: str) -> list[_Ref]:
        """The reference descriptors of one class (computed on first use)."""
        refs = self._refs.get(class_name)
        if refs is None:
            refs = self._refs[class_name] = [self._make_ref(f) for f in self._faces[class_name]]
        return refs

    def _make_ref(self, face_rgb: np.ndarray) -> _Ref:
        gray = cv2.cvtColor(np.ascontiguousarray(face_rgb), cv2.COLOR_RGB2GRAY)
        h, w = gray.shape
        corners = np.float32([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]]).reshape(-1, 1, 2)
        key = ref_key(gray) if self._store is not None else ""
        stored = self._store.get(key) if self._store is not None else None
        if stored is not None:
            return _Ref(stored[0], stored[1], corners)
        kps, desc = self._sift.detectAndCompute(gray, None)
        pts = np.float32([k.pt for k in kps]).reshape(-1, 2)
        d = desc if desc is not None else np.zeros((0, 128), np.float32)
        if self._store is not None:
            self._store.put(key, pts, d)
        return _Ref(pts, d, corners)

    def roi_of_bbox(self, bbox_px: tuple[int, int, int, int], shape_hw: tuple[int, int]
                    ) -> tuple[int, int, int, int]:
        """The query region (x0, y0, x1, y1) for a blob bbox: grown by the margins, clipped."""
        x, y, w, h = bbox_px
        mx = int(self.cfg.roi_margin_frac * w) + self.cfg.roi_margin_px
        my = int(self.cfg.roi_margin_frac * h) + self.cfg.roi_margin_px
        hh, ww = shape_hw
        return max(0, x - mx), max(0, y - my), min(ww, x + w + mx), min(hh, y + h + my)

    def query_features(self, image_rgb: np.ndarray, roi: tuple[int, int, int, int] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, float, tuple[int, int]]:
        """SIFT of the query region: points (ROI pixels, after scaling), descriptors, the
        scale applied, and the ROI origin; reusable for several classes."""
        x0, y0, x1, y1 = roi if roi is not None else (0, 0, image_rgb.shape[1], image_rgb.shape[0])
        crop = image_rgb[y0:y1, x0:x1]
        if crop.size == 0:
            return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32), 1.0, (x0, y0)
        gray = cv2.cvtColor(np.ascontiguousarray(crop), cv2.COLOR_RGB2GRAY)
        side = max(gray.shape)
        scale = 1.0
        if roi is not None and side > self.cfg.max_roi_side_px:
            scale = self.cfg.max_roi_side_px / side
            gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        kps, desc = self._sift.detectAndCompute(gray, None)
        if desc is None:
            return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32), scale, (x0, y0)
        return np.float32([k.pt for k in kps]).reshape(-1, 2), desc, scale, (x0, y0)

    def _belongs(self, quad_img: np.ndarray, cand: Candidate | None,
                 shape_hw: tuple[int, int]) -> bool:
        """Is a matched face (quad in image pixels) the candidate's own face?"""
        if cand is None:
            return True
        x, y, w, h = cand.bbox_px
        g = self.cfg.bbox_grow_frac
        c = np.clip(quad_img.mean(axis=0), [0, 0], [shape_hw[1] - 1, shape_hw[0] - 1])
        if not (x - g * w <= c[0] <= x + w + g * w and y - g * h <= c[1] <= y + h + g * h):
            return False
        face_z = _quad_depth(quad_img, cand.depth_image_m)
        ref_z = cand.surface_depth_m
        if face_z is not None and ref_z is not None:
            if abs(face_z - ref_z) > self.cfg.depth_tol_m + self.cfg.depth_tol_frac * ref_z:
                return False
        z = face_z if face_z is not None else ref_z
        if z is not None and cand.fx_px and cand.face_side_m:
            q = quad_img
            area = 0.5 * abs(float(np.sum(q[:, 0] * np.roll(q[:, 1], -1)
                                          - np.roll(q[:, 0], -1) * q[:, 1])))
            ratio = np.sqrt(area) / (cand.fx_px * cand.face_side_m / max(z, 1e-3))
            if not self.cfg.scale_ratio_min <= ratio <= self.cfg.scale_ratio_max:
                return False
        return True

    def match_class(self, features: tuple[np.ndarray, np.ndarray, float, tuple[int, int]],
                    class_name: str, image_area_px: float, cand: Candidate | None = None,
                    shape_hw: tuple[int, int] = (480, 640)) -> SurfaceScores:
        """Per-surface inliers of precomputed query features against one class (a surface
        counts only if its face is plausible and, given ``cand``, the candidate's)."""
        q_pts, q_desc, scale, (x0, y0) = features
        inl = np.zeros(N_FACES, int)
        quads: list[np.ndarray | None] = [None] * N_FACES
        max_area = 2.0 * image_area_px * scale * scale
        min_area = self.cfg.min_quad_area_px * scale * scale
        for s, ref in enumerate(self._class_refs(class_name)):
            if len(q_desc) < 2 or len(ref.desc) < 2:
                continue
            knn = self._matcher.knnMatch(q_desc, ref.desc, k=2)
            good = [m[0] for m in knn
                    if len(m) == 2 and m[0].distance < self.cfg.ratio * m[1].distance]
            if len(good) < 4:
                continue
            src = ref.pts[[m.trainIdx for m in good]].reshape(-1, 1, 2)
            dst = q_pts[[m.queryIdx for m in good]].reshape(-1, 1, 2)
            hmat, mask = cv2.findHomography(src, dst, cv2.RANSAC, self.cfg.ransac_px)
            if hmat is None or mask is None:
                continue
            quad = cv2.perspectiveTransform(ref.corners, hmat)
            if not _plausible_quad(quad, min_area, max_area):
                continue
            quad_img = quad.reshape(4, 2) / scale + np.float32([x0, y0])
            if not self._belongs(quad_img, cand, shape_hw):
                continue
            inl[s] = int(mask.sum())
            quads[s] = quad_img
        best = int(np.argmax(inl))
        all_q = np.full((N_FACES, 4, 2), np.nan)
        for k, q in enumerate(quads):
            if q is not None:
                all_q[k] = q
        return SurfaceScores(class_name, inl, bool(inl[best] >= self.cfg.threshold), best,
                             quads[best], all_q)

    def verify(self, image_rgb: np.ndarray, class_name: str,
               cand: Candidate | tuple[int, int, int, int] | None = None) -> SurfaceScores:
        """Match the candidate's region (its bbox grown to an ROI; None = the whole image).
        A bare bbox tuple is accepted (checks: centre only)."""
        shape = image_rgb.shape[:2]
        if cand is not None and not isinstance(cand, Candidate):
            cand = Candidate(tuple(int(v) for v in cand))  # type: ignore[arg-type]
        roi = None if cand is None else self.roi_of_bbox(cand.bbox_px, shape)
        feats = self.query_features(image_rgb, roi)
        return self.match_class(feats, class_name, float(shape[0] * shape[1]), cand, shape)
