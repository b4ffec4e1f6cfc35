"""Candidate tracks: association of detections across images and position fusion.

One Kalman filter per candidate with a static-object model (state = 3D centre in the map
frame, F = H = I; :class:`StaticKalmanFilter`, filterpy's ``KalmanFilter`` equations).
Measurement covariance (``measurement_cov``): along the viewing ray sigma = a + b r^2 (depth
noise, surface -> centre push), across it c + d r^2 (bearing, blob centroid); a partial view
(blob cut by the image border or partly hidden) adds an isotropic ``partial_sigma_frac`` x
the class's largest side, because the centre of the visible part can be anywhere on the box.
The filter's own P is the detections' information (F = I, tiny Q), so a track averages its
views' random error and partial views weigh little; but views share a systematic error that
averaging does not remove, so wherever the track's uncertainty is used (the gate,
``Track.covariance_m2``) P is floored at ``sigma_floor_m`` per axis: the track is never more
confident than the detector's measured systematic error.

Association is per class, by a Mahalanobis gate (chi-square, 3 dof) or, whatever the
covariances say, when horizontally closer than the class's ``radius_m``: the smallest side of
its box's footprint (each box holds a disc of that diameter, so two boxes of a class cannot
have centres closer), then an optimal assignment (``assign``). An
unassociated detection starts a new track with the next id of its class (``A-1``, ``A-2``,
...), so ids depend only on the input sequence. Same-class tracks closer than the radius are
merged into the older one (information-weighted fusion; verified state and SIFT history
carried over). Distinct boxes side by side (gap g) stay two tracks while their estimates are
more than the radius apart, i.e. while the two estimates' errors towards each other add up to
less than g: true for clear views (clean error p90 0.05 m, see ``MEASURED``) of a 0.05 m gap
seen across the line of boxes from up to ~3 m (tested at 1.5-3 m); at the limit (merged
blobs, one box hiding the other) the two estimates come within the radius and are merged into
one track, and a neighbour first seen alone from beyond ~3.5 m falls inside the gate of the
first box's track (the across-ray model c + d r^2 is wide there) unless both are in one image.

MEASURED (``pytest -m slow -s tests/perception/test_ghosts.py -k measured``; PyBullet,
640x480, camera 1.4 m high, tilt -15 deg, depth noise 0.005 z^2; 0.35-0.4 m boxes on 0.7 m
tables and on the floor, 8 sides x 6 distances 0.8-5 m x 4 pans; the error of one detection's
centre against ground truth):
  clean views (not at the border, not occluded), table and floor, 1.5-5 m: horizontal error
    median 0.03 m, p90 0.04-0.054 m, max 0.07 m; along the ray a systematic +0.03 m, across
    p90 0.02 m, height p90 0.03 m. Not seen clean from closer than 1.5 m (at 0.8-1.2 m every
    table box touches the image border, floor boxes are cut by the lower edge or out of view).
  partial views (blob touches the border): table, < 1.5 m: median 0.09 m, p90 0.15 m, max
    0.18 m; a 0.4 m floor box seen steeply from 1.4 m (estimate 1.6-1.9 m away, only the
    box's far top part in view): median 0.12 m, p90 0.36 m, max 0.43 m, mostly along the ray
    (0.35 m floor box: 0.10 / 0.14 / 0.15 m).
Hence sigma_floor_m = 0.05 (the clean p90; unfloored, P falls to ~0.012 m after 20-30 views
and the gate then rejected the 0.32-0.39 m partial views of a floor box: the ghosts) and
partial_sigma_frac = 0.5 (0.2 m for a 0.4 m box: the 0.43 m worst case is ~2 sigma of the
innovation, well inside the 99.9 % gate).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import min_weight_full_bipartite_matching

from .boxgeom import N_BINS
from .detection import Detection

log = logging.getLogger(__name__)

#: the cost of a pair outside the gate in ``assign``: above any sum of gated costs
UNGATED_COST = 1e9


def assign(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An optimal assignment of rows to columns of ``cost`` (inf: outside the gate), the
    most gated pairs first, then the least total cost: (rows, cols), rows ascending,
    min(rows, cols) pairs (some may be ungated). The minimum-weight full matching of
    ``scipy.sparse.csgraph`` (LAPJVsp), what ``scipy.optimize.linear_sum_assignment`` finds:
    the same optimum, and no import of ``scipy.optimize`` (its solvers, ``scipy.linalg`` and
    ``scipy.spatial``, 0.17 CPU-s) in the fork server's preload, the critical path of
    ``eis up``'s start-up (csgraph is loaded anyway). Every entry is stored (1 + cost, never
    an implicit zero), so a full matching always exists."""
    c = np.where(np.isfinite(cost), cost, UNGATED_COST) + 1.0
    rows, cols = min_weight_full_bipartite_matching(csr_matrix(c))
    order = np.argsort(rows)
    return rows[order], cols[order]


CANDIDATE = "candidate"
VERIFIED = "verified"
REJECTED = "rejected"
STATES = (CANDIDATE, VERIFIED, REJECTED)


@dataclass(frozen=True)
class TrackerConfig:
    """Measurement noise model and gating (derivations in the module docstring)."""

    sigma_along_m: float = 0.05  # a: along-ray sigma at zero range
    sigma_along_per_m2: float = 0.01  # b
    sigma_across_m: float = 0.03  # c: across-ray sigma at zero range
    sigma_across_per_m2: float = 0.004  # d
    partial_sigma_frac: float = 0.5  # partial view: + this x largest box side (isotropic)
    partial_occluded_frac: float = 0.1  # a blob more occluded than this is a partial view
    sigma_floor_m: float = 0.05  # track sigma never below this per axis (systematic error)
    process_noise_m2: float = 1e-6  # per update (static object)
    gate_chi2: float = 16.27  # 3 dof, 99.9 %
    gate_max_m: float = 1.0  # never associate farther than this (Euclidean)
    same_object_radius_m: float | None = None  # override of every class's radius_m
    default_size_m: tuple[float, float, float] = (0.4, 0.4, 0.4)  # a class without a size
    p_real_prior: float = 0.5  # P(real object of its class) of a new track: no score yet


def combine_evidence(p_a: float, p_b: float, prior: float) -> float:
    """P(real) of one object seen as two tracks with posteriors p_a and p_b from the same
    prior: their scores are disjoint evidence, so log-odds add (less the prior once)."""
    def logit(p: float) -> float:
        q = min(max(float(p), 1e-9), 1.0 - 1e-9)
        return math.log(q) - math.log1p(-q)

    z = logit(p_a) + logit(p_b) - logit(prior)
    return 1.0 / (1.0 + math.exp(-min(max(z, -50.0), 50.0)))


def measurement_cov(ray_map: np.ndarray, range_m: float, cfg: TrackerConfig,
                    partial_sigma_m: float = 0.0) -> np.ndarray:
    """3x3 measurement covariance of a detection: along/across-ray sigmas growing with r^2,
    plus an isotropic ``partial_sigma_m`` for a partial view."""
    u = np.asarray(ray_map, dtype=float)
    u = u / max(np.linalg.norm(u), 1e-9)
    s_al = cfg.sigma_along_m + cfg.sigma_along_per_m2 * range_m**2
    s_ac = cfg.sigma_across_m + cfg.sigma_across_per_m2 * range_m**2
    uu = np.outer(u, u)
    return s_al**2 * uu + s_ac**2 * (np.eye(3) - uu) + partial_sigma_m**2 * np.eye(3)


def floor_cov(p: np.ndarray, sigma_floor_m: float) -> np.ndarray:
    """``p`` with every eigenvalue raised to at least sigma_floor_m^2 (same axes)."""
    w, v = np.linalg.eigh(0.5 * (p + p.T))
    return (v * np.maximum(w, sigma_floor_m**2)) @ v.T


def fuse(x_a: np.ndarray, p_a: np.ndarray, x_b: np.ndarray, p_b: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """Information-weighted fusion of two independent estimates (mean, covariance)."""
    info_a, info_b = np.linalg.inv(p_a), np.linalg.inv(p_b)
    p = np.linalg.inv(info_a + info_b)
    return p @ (info_a @ x_a + info_b @ x_b), 0.5 * (p + p.T)


class StaticKalmanFilter:
    """A 3D position filter with F = H = I: the predict and update of filterpy's
    ``KalmanFilter`` (same operations in the same order, so bit-identical estimates; the
    Joseph-form covariance update), without importing filterpy, whose package loads
    ``scipy.stats`` (0.6-0.9 s of CPU at each start) for likelihoods this tracker never reads."""

    def __init__(self, x: np.ndarray, p: np.ndarray, q: np.ndarray) -> None:
        self.x = x  # (3, 1) state
        self.P = p  # (3, 3) covariance
        self.Q = q  # (3, 3) process noise per predict
        self.F = np.eye(3)
        self.H = np.eye(3)
        self._I = np.eye(3)

    def predict(self) -> None:
        """x = F x, P = F P F' + Q (times filterpy's fading-memory factor, 1)."""
        self.x = np.dot(self.F, self.x)
        self.P = 1.0 * np.dot(np.dot(self.F, self.P), self.F.T) + self.Q

    def update(self, z: np.ndarray, R: np.ndarray) -> None:
        """Fuse a (3, 1) measurement ``z`` with covariance ``R``."""
        H = self.H
        y = z - np.dot(H, self.x)
        pht = np.dot(self.P, H.T)
        s = np.dot(H, pht) + R
        k = np.dot(pht, np.linalg.inv(s))
        self.x = self.x + np.dot(k, y)
        i_kh = self._I - np.dot(k, H)
        self.P = np.dot(np.dot(i_kh, self.P), i_kh.T) + np.dot(np.dot(k, R), k.T)


@dataclass
class Track:
    """One object candidate: fused position, state, orientation belief, verification history."""

    id: str
    class_name: str
    kf: StaticKalmanFilter
    state: str = CANDIDATE
    detections: int = 0
    first_stamp_s: float = 0.0
    last_stamp_s: float = 0.0
    belief: np.ndarray = field(default_factory=lambda: np.full(N_BINS, 1.0 / N_BINS))
    p_target: float = 0.5  # P(this candidate is a real object of its class)
    inliers_history: list[int] = field(default_factory=list)
    sigma_floor_m: float = 0.0  # covariance_m2 never below this per axis

    @property
    def position_m(self) -> np.ndarray:
        """Fused 3D centre in the map frame."""
        return self.kf.x.reshape(3).copy()

    @property
    def covariance_m2(self) -> np.ndarray:
        """3x3 position covariance, floored at the systematic error (see module docstring)."""
        return floor_cov(self.kf.P, self.sigma_floor_m)


class Tracker:
    """All candidate tracks, updated image by image."""

    def __init__(self, cfg: TrackerConfig | None = None,
                 sizes_m: Mapping[str, Sequence[float]] | None = None) -> None:
        """``sizes_m[class]``: box size (x, y, z), for the radius and partial-view noise."""
        self.cfg = cfg or TrackerConfig()
        self.sizes_m = {k: np.asarray(v, dtype=float) for k, v in (sizes_m or {}).items()}
        self.tracks: list[Track] = []
        self._next_index: dict[str, int] = {}

    def get(self, track_id: str) -> Track | None:
        """The track with this id, or None."""
        return next((t for t in self.tracks if t.id == track_id), None)

    def _size(self, class_name: str) -> np.ndarray:
        return self.sizes_m.get(class_name, np.asarray(self.cfg.default_size_m, dtype=float))

    def radius_m(self, class_name: str) -> float:
        """Same-object radius of a class: its footprint's smallest side (or the override)."""
        if self.cfg.same_object_radius_m is not None:
            return float(self.cfg.same_object_radius_m)
        return float(np.min(self._size(class_name)[:2]))

    def is_partial(self, det: Detection) -> bool:
        """Is the blob cut by the image border or partly hidden (centre estimate biased)?"""
        return bool(det.touches_border or det.occluded_frac > self.cfg.partial_occluded_frac)

    def detection_cov(self, det: Detection) -> np.ndarray:
        """Measurement covariance of one detection (partial views inflated)."""
        partial = self.cfg.partial_sigma_frac * float(np.max(self._size(det.class_name)))
        return measurement_cov(det.ray_map, det.range_m, self.cfg,
                               partial if self.is_partial(det) else 0.0)

    def _new_track(self, det: Detection, stamp_s: float) -> Track:
        k = self._next_index.get(det.class_name, 0) + 1
        self._next_index[det.class_name] = k
        kf = StaticKalmanFilter(np.asarray(det.position_m, dtype=float).reshape(3, 1),
                                self.detection_cov(det), np.eye(3) * self.cfg.process_noise_m2)
        tr = Track(f"{det.class_name}-{k}", det.class_name, kf, detections=1,
                   first_stamp_s=stamp_s, last_stamp_s=stamp_s,
                   p_target=self.cfg.p_real_prior, sigma_floor_m=self.cfg.sigma_floor_m)
        self.tracks.append(tr)
        return tr

    def _gated_cost(self, tr: Track, det: Detection) -> float:
        """Mahalanobis distance squared of a detection to a track (inf outside the gate)."""
        y = np.asarray(det.position_m, dtype=float) - tr.kf.x.reshape(3)
        dist = float(np.linalg.norm(y))
        if dist > self.cfg.gate_max_m:
            return np.inf
        s = tr.covariance_m2 + self.cfg.process_noise_m2 * np.eye(3) + self.detection_cov(det)
        d2 = float(y @ np.linalg.solve(s, y))
        if d2 <= self.cfg.gate_chi2:
            return d2
        if float(np.linalg.norm(y[:2])) <= self.radius_m(tr.class_name):
            return self.cfg.gate_chi2 + dist
        return np.inf

    def _apply(self, tr: Track, det: Detection, stamp_s: float) -> None:
        """Kalman update of a track with one detection."""
        tr.kf.predict()
        tr.kf.update(np.asarray(det.position_m, float).reshape(3, 1), R=self.detection_cov(det))
        tr.detections += 1
        tr.last_stamp_s = stamp_s

    def pin(self, tr: Track, det: Detection) -> bool:
        """SIFT verified the object of ``det``: if the track's estimate lies horizontally
        farther than the class's radius from that detection, it fused views of two boxes of
        the class (seen from far, where the across-ray gate is wide: module docstring), and
        the verified object is the detected one, so the track restarts from ``det``. Returns
        whether it did."""
        y = np.asarray(det.position_m, dtype=float) - tr.kf.x.reshape(3)
        if float(np.linalg.norm(y[:2])) <= self.radius_m(tr.class_name):
            return False
        log.info("track %s re-seated on its verified detection (%.2f m from its estimate)",
                 tr.id, float(np.linalg.norm(y[:2])))
        tr.kf.x = np.asarray(det.position_m, dtype=float).reshape(3, 1)
        tr.kf.P = self.detection_cov(det)
        return True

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
            matched: set[int] = set()
            if tks:
                cost = np.array([[self._gated_cost(t, detections[i]) for i in di] for t in tks])
                rows, cols = assign(cost)
                for r, col in zip(rows, cols, strict=True):
                    if not math.isfinite(cost[r, col]):
                        continue
                    self._apply(tks[r], detections[di[col]], stamp_s)
                    out[di[col]] = tks[r]
                    matched.add(col)
            for col, i in enumerate(di):
                if col not in matched:
                    out[i] = self._new_track(detections[i], stamp_s)
        merged = self._merge_duplicates()
        return [merged.get(id(t), t) if t is not None else None for t in out]

    def _absorb(self, a: Track, b: Track) -> None:
        """Fold track b into track a: fused position, counts, SIFT history, verified state."""
        x, p = fuse(a.kf.x.reshape(3), a.kf.P, b.kf.x.reshape(3), b.kf.P)
        a.kf.x = x.reshape(3, 1)
        a.kf.P = p
        a.detections += b.detections
        a.first_stamp_s = min(a.first_stamp_s, b.first_stamp_s)
        a.last_stamp_s = max(a.last_stamp_s, b.last_stamp_s)
        a.inliers_history.extend(b.inliers_history)
        a.p_target = combine_evidence(a.p_target, b.p_target, self.cfg.p_real_prior)
        if b.state == VERIFIED:
            a.state, a.p_target = VERIFIED, 1.0

    def _duplicate_pair(self) -> tuple[Track, Track] | None:
        """The first (older, younger) same-class pair horizontally closer than the radius."""
        for i, a in enumerate(self.tracks):
            for b in self.tracks[i + 1:]:
                if a.class_name != b.class_name:
                    continue
                if np.linalg.norm(a.position_m[:2] - b.position_m[:2]) <= self.radius_m(
                        a.class_name):
                    return a, b
        return None

    def _merge_duplicates(self) -> dict[int, Track]:
        """Merge same-class tracks closer than the class radius into the older one (tracks
        are kept in creation order, so ids stay stable); returns {id(removed): kept}."""
        replaced: dict[int, Track] = {}
        while (pair := self._duplicate_pair()) is not None:
            a, b = pair
            self._absorb(a, b)
            self.tracks.remove(b)
            replaced[id(b)] = a
            for k, v in list(replaced.items()):
                if v is b:
                    replaced[k] = a
            log.info("merged track %s into %s", b.id, a.id)
        return replaced
