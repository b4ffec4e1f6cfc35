"""The perception core: one call per registered RGB-D image with its camera pose.

detect colour candidates -> associate/fuse them into tracks -> SIFT-verify each detected
track on its image region -> update its orientation belief and P(real object) from the
per-surface scores. Pure: no clock (the stamp is passed in), no I/O, deterministic.
Bad input (empty / wrong-size image, unknown encoding, depth not registered, bad pose or
intrinsics) is logged and counted in ``counts`` and yields an empty result, never a raise.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .appearance import AppearanceModel
from .camera import CameraPose, Intrinsics
from .colour import ColourModels
from .coverage import CoverageConfig, CoverageGrid
from .detection import (
    Detection,
    DetectionConfig,
    detect,
    face_side_m,
    verification_candidate,
)
from .facepose import yaw_from_face_quad
from .images import InputError, to_depth_m, to_rgb
from .orientation import (
    OrientationConfig,
    bin_log_likelihood,
    noise_log_likelihood,
    update_belief,
    update_p_target,
)
from .tracker import CANDIDATE, REJECTED, VERIFIED, Track, Tracker, TrackerConfig
from .verification import RefStore, SurfaceScores, VerificationConfig, Verifier

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PerceptionConfig:
    """Every parameter of the core, with FACTS.md-derived defaults."""

    detection: DetectionConfig = field(default_factory=DetectionConfig)
    verification: VerificationConfig = field(default_factory=VerificationConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    orientation: OrientationConfig = field(default_factory=OrientationConfig)
    verify_max_range_m: float = 9.0  # no SIFT on candidates farther (= detection range)
    reject_p_target: float = 0.02  # P(real object) below this -> rejected ...
    reject_min_attempts: int = 2  # ... after at least this many SIFT attempts
    # a candidate is partly hidden when more than max_occluded_frac of its outline has
    # something nearer in front, or when its blob (not at the image border) is smaller than
    # min_fill_frac of a face-on face at its depth: then its scores update neither the
    # belief nor P(real) (the appearance model assumes an unoccluded box)
    max_occluded_frac: float = 0.1
    min_fill_frac: float = 0.5


@dataclass(frozen=True)
class Observation:
    """One detection in one image, its track and (if run) its SIFT scores."""

    detection: Detection
    track_id: str
    scores: SurfaceScores | None


@dataclass(frozen=True)
class FrameResult:
    """What one image produced."""

    stamp_s: float
    observations: list[Observation]
    error: str | None = None


class PerceptionCore:
    """Colour models, SIFT references, tracks and beliefs: the whole perception state."""

    def __init__(
        self,
        references: Mapping[str, Sequence[np.ndarray]],
        sizes_m: Mapping[str, Sequence[float]],
        model: AppearanceModel | None = None,
        cfg: PerceptionConfig | None = None,
        ref_store: RefStore | None = None,
    ) -> None:
        """``references[class]``: six RGB face textures (the prior object models);
        ``sizes_m[class]``: box size (x, y, z); ``model``: appearance model (default: the
        shipped file); ``ref_store``: where SIFT reference descriptors are kept between
        processes (none: computed here). Classes without a size are ignored."""
        self.cfg = cfg or PerceptionConfig()
        refs = {k: v for k, v in references.items() if k in sizes_m}
        self.sizes_m = {k: np.asarray(sizes_m[k], dtype=float) for k in refs}
        self.colours = ColourModels.from_textures(refs, self.cfg.detection.colour)
        self.verifier = Verifier(refs, self.cfg.verification, ref_store)
        self.model = model if model is not None else AppearanceModel.load()
        self.tracker = Tracker(self.cfg.tracker, self.sizes_m)
        self.counts: Counter = Counter()
        self.push_m = {k: 0.25 * float(s[0] + s[1]) for k, s in self.sizes_m.items()}
        self.max_size_m = {k: float(np.max(s)) for k, s in self.sizes_m.items()}
        self.coverage = CoverageGrid(self._coverage_config())

    def _coverage_config(self) -> CoverageConfig:
        """Looked-at cells for the smallest object of the catalog within detection range."""
        if not self.sizes_m:
            return CoverageConfig(max_range_m=self.cfg.detection.max_range_m)
        height = min(float(s[2]) for s in self.sizes_m.values())
        side = min(float(min(s[0], s[1])) for s in self.sizes_m.values())
        return CoverageConfig(max_range_m=self.cfg.detection.max_range_m,
                              object_height_m=height, depth_tolerance_m=side / 2.0)

    # ---- per image ------------------------------------------------------------------------
    def detect(self, image_rgb: np.ndarray, depth_m: np.ndarray, intr: Intrinsics,
               pose: CameraPose) -> list[Detection]:
        """Colour candidates of one validated image (no tracking)."""
        dets, counts = detect(image_rgb, depth_m, intr, pose, self.colours, self.push_m,
                              self.cfg.detection, self.max_size_m)
        self.counts.update(counts)
        return dets

    def process_frame(
        self,
        stamp_s: float,
        image: np.ndarray,
        encoding: str,
        depth_m: np.ndarray,
        intr: Intrinsics,
        pose: CameraPose,
        verify: bool = True,
    ) -> FrameResult:
        """Detect, track, verify and update beliefs for one image (see module docstring)."""
        try:
            stamp = float(stamp_s)
            if not np.isfinite(stamp):
                raise InputError(f"stamp {stamp_s!r} is not finite")
            intr.validate()
            pose.validate()
            rgb = to_rgb(image, encoding, intr)
            depth = to_depth_m(depth_m, rgb.shape[:2])
        except (InputError, ValueError, TypeError, AttributeError) as exc:
            self.counts["bad_input"] += 1
            log.warning("perception: image ignored: %s", exc)
            return FrameResult(0.0, [], str(exc))
        if not np.any(np.isfinite(depth)):
            self.counts["depth_all_nan"] += 1
            log.warning("perception: depth image has no valid pixel; candidates not localised")
        self.coverage.add_view(depth, intr, pose)
        dets = self.detect(rgb, depth, intr, pose)
        tracks = self.tracker.update(dets, stamp)
        obs: list[Observation] = []
        for det, tr in zip(dets, tracks, strict=True):
            if tr is None:
                continue
            scores = None
            if verify and det.range_m <= self.cfg.verify_max_range_m:
                cand = verification_candidate(det, depth, intr, self.sizes_m[det.class_name])
                scores = self.verifier.verify(rgb, det.class_name, cand)
                if scores.verified and tr.state != VERIFIED and self.tracker.pin(tr, det):
                    self.counts["reseated"] += 1
                self._apply_scores(tr, scores, intr, pose, self._partly_hidden(det, intr))
            obs.append(Observation(det, tr.id, scores))
        return FrameResult(stamp, obs)

    def _partly_hidden(self, det: Detection, intr: Intrinsics) -> bool:
        """Is something in front of the candidate, or its blob much smaller than any view of
        the box at its depth?"""
        if det.occluded_frac > self.cfg.max_occluded_frac:
            return True
        if det.touches_border:  # cut by the image edge: the visible fraction models that
            return False
        side_px = intr.fx_px * face_side_m(self.sizes_m[det.class_name]) / max(
            det.surface_depth_m, 1e-3)
        return det.area_px < self.cfg.min_fill_frac * side_px**2

    def _apply_scores(self, tr: Track, scores: SurfaceScores, intr: Intrinsics,
                      pose: CameraPose, hidden: bool = False) -> None:
        """Record a SIFT attempt: state, orientation belief, P(real object). A success always
        verifies; a partly hidden candidate's scores do not update belief or P(real)."""
        tr.inliers_history.append(scores.best_inliers)
        if scores.verified:
            tr.state = VERIFIED
            tr.p_target = 1.0
        if hidden:
            self.counts["partly_hidden"] += 1
            return
        ocfg = self.cfg.orientation
        yaw_meas, yaw_inl = None, 0
        side = int(np.argmax(scores.inliers[:4]))
        if scores.inliers[side] >= ocfg.pose_min_inliers and scores.quads_px is not None:
            yaw_meas = yaw_from_face_quad(scores.quads_px[side], side,
                                          self.sizes_m[tr.class_name], intr, pose)
            yaw_inl = int(scores.inliers[side])
        ll = bin_log_likelihood(scores.inliers, tr.class_name, pose, intr, tr.position_m,
                                self.model, ocfg, yaw_meas, yaw_inl)
        ll_noise = noise_log_likelihood(scores.inliers, self.model)
        if tr.state != VERIFIED:
            tr.p_target = update_p_target(tr.p_target, tr.belief, ll, ll_noise,
                                          self.cfg.orientation)
            self._update_rejection(tr)
        tr.belief = update_belief(tr.belief, ll, self.cfg.orientation)

    def _update_rejection(self, tr: Track) -> None:
        """Rejected while P(real) stays below ``reject_p_target`` (after at least
        ``reject_min_attempts`` attempts), a candidate again when later scores raise it: a
        rejection is a belief, and a view that then matches the object (10 inliers after
        two empty views of a floor box from steep angles, measured) must be able to undo
        it, or the planner never looks at that object again."""
        low = (tr.p_target < self.cfg.reject_p_target
               and len(tr.inliers_history) >= self.cfg.reject_min_attempts)
        if low and tr.state != REJECTED:
            log.info("candidate %s rejected (P(real)=%.3g)", tr.id, tr.p_target)
            self.counts["rejected"] += 1
        elif not low and tr.state == REJECTED:
            log.info("candidate %s is a candidate again (P(real)=%.3g)", tr.id, tr.p_target)
            self.counts["unrejected"] += 1
        tr.state = REJECTED if low else CANDIDATE

    # ---- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every track and counter (a new mission); models are kept."""
        self.tracker = Tracker(self.cfg.tracker, self.sizes_m)
        self.counts = Counter()

    def candidates(self) -> list[Track]:
        """All tracks (candidate, verified and rejected), in creation order."""
        return list(self.tracker.tracks)


__all__ = ["CANDIDATE", "REJECTED", "VERIFIED", "FrameResult", "Observation",
           "PerceptionConfig", "PerceptionCore"]
