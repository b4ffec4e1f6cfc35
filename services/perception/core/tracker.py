"""Candidate tracks: association of detections across images and position fusion.

One filterpy ``KalmanFilter`` per candidate with a static-object model (state = 3D centre in
the map frame, F = I, tiny process noise). The measurement covariance is anisotropic: along
the viewing ray sigma = a + b r^2 (depth noise grows with range squared, plus the surface ->
centre push error), across it sigma = c + d r^2 (bearing and blob-centroid error). Detections
are associated per class by a Mahalanobis gate (chi-square, 3 dof) or, whatever the
covariances say, when horizontally closer than ``same_object_radius_m`` (two boxes of a
class cannot be closer than their size; near or partial views bias the surface -> centre
push and the height), with an optimal
assignment (scipy ``linear_sum_assignment``); an unassociated detection starts a new track
with the next id of its class (``A-1``, ``A-2``, ...), so ids depend only on the input
sequence. Same-class tracks that converge within that radius are merged into the older.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from .boxgeom import N_BINS
from .detection import Detection

log = logging.getLogger(__name__)

CANDIDATE = "candidate"
VERIFIED = "verified"
REJECTED = "rejected"
STATES = (CANDIDATE, VERIFIED, REJECTED)


@dataclass(frozen=True)
class TrackerConfig:
    """Measurement noise model and gating."""

    sigma_along_m: float = 0.05  # a: along-ray sigma at zero range
    sigma_along_per_m2: float = 0.01  # b
    sigma_across_m: float = 0.03  # c: across-ray sigma at zero range
    sigma_across_per_m2: float = 0.004  # d
    process_noise_m2: float = 1e-6  # per update (static object)
    gate_chi2: float = 16.27  # 3 dof, 99.9 %
    gate_max_m: float = 1.0  # never associate farther than this (Euclidean)
    same_object_radius_m: float = 0.3  # always associate / merge closer (horizontally)


def measurement_cov(ray_map: np.ndarray, range_m: float, cfg: TrackerConfig) -> np.ndarray:
    """3x3 measurement covariance of a detection: along/across-ray sigmas growing with r^2."""
    u = np.asarray(ray_map, dtype=float)
    u = u / max(np.linalg.norm(u), 1e-9)
    s_al = cfg.sigma_along_m + cfg.sigma_along_per_m2 * range_m**2
    s_ac = cfg.sigma_across_m + cfg.sigma_across_per_m2 * range_m**2
    uu = np.outer(u, u)
    return s_al**2 * uu + s_ac**2 * (np.eye(3) - uu)


@dataclass
class Track:
    """One object candidate: fused position, state, orientation belief, verification history."""

    id: str
    class_name: str
    kf: KalmanFilter
    state: str = CANDIDATE
    detections: int = 0
    first_stamp_s: float = 0.0
    last_stamp_s: float = 0.0
    belief: np.ndarray = field(default_factory=lambda: np.full(N_BINS, 1.0 / N_BINS))
    p_target: float = 0.5  # P(this candidate is a real object of its class)
    inliers_history: list[int] = field(default_factory=list)

    @property
    def position_m(self) -> np.ndarray:
        """Fused 3D centre in the map frame."""
        return self.kf.x.reshape(3).copy()

    @property
    def covariance_m2(self) -> np.ndarray:
        """3x3 position covariance."""
        return self.kf.P.copy()


class Tracker:
    """All candidate tracks, updated image by image."""

    def __init__(self, cfg: TrackerConfig | None = None) -> None:
        self.cfg = cfg or TrackerConfig()
        self.tracks: list[Track] = []
        self._next_index: dict[str, int] = {}

    def get(self, track_id: str) -> Track | None:
        """The track with this id, or None."""
        return next((t for t in self.tracks if t.id == track_id), None)

    def _new_track(self, det: Detection, stamp_s: float) -> Track:
        k = self._next_index.get(det.class_name, 0) + 1
        self._next_index[det.class_name] = k
        kf = KalmanFilter(dim_x=3, dim_z=3)
        kf.x = np.asarray(det.position_m, dtype=float).reshape(3, 1)
        kf.F = np.eye(3)
        kf.H = np.eye(3)
        kf.P = measurement_cov(det.ray_map, det.range_m, self.cfg)
        kf.Q = np.eye(3) * self.cfg.process_noise_m2
        tr = Track(f"{det.class_name}-{k}", det.class_name, kf, detections=1,
                   first_stamp_s=stamp_s, last_stamp_s=stamp_s)
        self.tracks.append(tr)
        return tr

    def _gated_cost(self, tr: Track, det: Detection) -> float:
        """Mahalanobis distance squared of a detection to a track (inf outside the gate)."""
        r = measurement_cov(det.ray_map, det.range_m, self.cfg)
        y = np.asarray(det.position_m, dtype=float) - tr.kf.x.reshape(3)
        dist = float(np.linalg.norm(y))
        if dist > self.cfg.gate_max_m:
            return np.inf
        dist_xy = float(np.linalg.norm(y[:2]))
        s = tr.kf.P + self.cfg.process_noise_m2 * np.eye(3) + r
        d2 = float(y @ np.linalg.solve(s, y))
        if d2 <= self.cfg.gate_chi2:
            return d2
        if dist_xy <= self.cfg.same_object_radius_m:
            return self.cfg.gate_chi2 + dist
        return np.inf

    def update(self, detections: list[Detection], stamp_s: float) -> list[Track | None]:
        """Associate one image's detections and fuse them; returns the track of each detection
        (same order; None for a detection with a non-finite position, ignored and logged)."""
        out: list[Track | None] = [None] * len(detections)
        valid = [i for i, d in enumerate(detections) if np.all(np.isfinite(d.position_m))]
        if len(valid) < len(detections):
            log.warning("ignored %d detection(s) with non-finite position",
                        len(detections) - len(valid))
        for name in sorted({detections[i].class_name for i in valid}):
            di = [i for i in valid if detections[i].class_name == name]
            tks = [t for t in self.tracks if t.class_name == name]
            cost = np.array([[self._gated_cost(t, detections[i]) for i in di] for t in tks])
            matched: set[int] = set()
            if tks:
                big = 1e9
                c = np.where(np.isfinite(cost), cost, big)
                rows, cols = linear_sum_assignment(c)
                for r, col in zip(rows, cols, strict=True):
                    if c[r, col] >= big:
                        continue
                    det = detections[di[col]]
                    tr = tks[r]
                    tr.kf.predict()
                    tr.kf.update(np.asarray(det.position_m, float).reshape(3, 1),
                                 R=measurement_cov(det.ray_map, det.range_m, self.cfg))
                    tr.detections += 1
                    tr.last_stamp_s = stamp_s
                    out[di[col]] = tr
                    matched.add(col)
            for col, i in enumerate(di):
                if col not in matched:
                    out[i] = self._new_track(detections[i], stamp_s)
        merged = self._merge_duplicates()
        return [merged.get(id(t), t) if t is not None else None for t in out]

    def _merge_duplicates(self) -> dict[int, Track]:
        """Merge same-class tracks closer than same_object_radius_m into the older one
        (Kalman update with the younger's estimate); returns {id(removed): kept}."""
        replaced: dict[int, Track] = {}
        changed = True
        while changed:
            changed = False
            for i, a in enumerate(self.tracks):
                for b in self.tracks[i + 1:]:
                    if a.class_name != b.class_name:
                        continue
                    gap = np.linalg.norm(a.position_m[:2] - b.position_m[:2])
                    if gap > self.cfg.same_object_radius_m:
                        continue
                    a.kf.update(b.kf.x.copy(), R=b.kf.P.copy())
                    a.detections += b.detections
                    a.last_stamp_s = max(a.last_stamp_s, b.last_stamp_s)
                    a.inliers_history.extend(b.inliers_history)
                    if b.state == VERIFIED:
                        a.state, a.p_target = VERIFIED, 1.0
                    self.tracks.remove(b)
                    replaced[id(b)] = a
                    for k, v in list(replaced.items()):
                        if v is b:
                            replaced[k] = a
                    log.info("merged track %s into %s", b.id, a.id)
                    changed = True
                    break
                if changed:
                    break
        return replaced
