"""P_recog (Sec. III-B): combine per-orientation-bin probabilities with an 8-bin belief.

``p_recog_by_bin(viewpoints_xy, object_xy, object_class) -> (K, 8)`` is injected (perception
provides the appearance-model one). P_recog(X) = sum_o belief[o] * p(X | o).

``AnalyticRecognitionModel`` is a simple stand-in for tests and offline planning, shaped
after the measured SIFT figures: matches ~ d^-1.8 * g(angle), so an oblique view at distance d
is equivalent to a face-on view at d * g^(-1/1.8); P(face-on) is logistic in distance
(~1 to 2 m, 0.88 at 2.5 m, 0.58 at 3 m, 0.05 at 4 m). Orientation bin o means the object's
yaw is o * 45 deg; its n_faces recognisable faces have normals at yaw + j * 360/n_faces.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

N_BINS = 8
PRecogByBin = Callable[[np.ndarray, np.ndarray, str], np.ndarray]

_ANGLE_DEG = np.array([0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 90.0])
_ANGLE_GAIN = np.array([1.0, 0.95, 0.88, 0.71, 0.46, 0.16, 0.05, 0.0, 0.0])
_BIN_YAW_RAD = np.arange(N_BINS) * (2.0 * np.pi / N_BINS)  # orientation bin o: yaw o * 45 deg


SAME_VIEW_ANGLE_DEG = 10.0
SAME_VIEW_RANGE_FRACTION = 0.15


def same_view_mask(viewpoints_xy: np.ndarray, object_xy: np.ndarray,
                   views_xy: list[tuple[float, float]] | np.ndarray,
                   angle_deg: float = SAME_VIEW_ANGLE_DEG,
                   range_fraction: float = SAME_VIEW_RANGE_FRACTION) -> np.ndarray:
    """(K,) bool: viewpoints from which the camera would take the same image of the object
    as from one of ``views_xy`` (seen from the object: bearing within ``angle_deg`` and
    distance within ``range_fraction`` of that view's).

    A verification that failed from a view fails again from it (the scene has not changed;
    in the simulator the image is identical), so such viewpoints are worth nothing for that
    candidate. The bounds come from the measured SIFT falloff (FACTS.md): inliers ~ d^-1.8
    and g(angle) 1.0/0.95/0.88 at 0/10/20 deg, so within 15 % of the distance and 10 deg
    the expected inlier count changes by at most ~30 %: still the same image for the
    threshold test. A view farther off is a different image and keeps its P_recog."""
    vp = np.asarray(viewpoints_xy, dtype=float).reshape(-1, 2)
    views = np.asarray(views_xy, dtype=float).reshape(-1, 2)
    if views.size == 0 or vp.size == 0:
        return np.zeros(len(vp), dtype=bool)
    o = np.asarray(object_xy, dtype=float).reshape(1, 2)
    rel_v, rel_f = vp - o, views - o
    d_v = np.hypot(rel_v[:, 0], rel_v[:, 1])[:, None]
    d_f = np.hypot(rel_f[:, 0], rel_f[:, 1])[None, :]
    b_v = np.arctan2(rel_v[:, 1], rel_v[:, 0])[:, None]
    b_f = np.arctan2(rel_f[:, 1], rel_f[:, 0])[None, :]
    dang = np.abs(np.angle(np.exp(1j * (b_v - b_f))))
    same = (dang <= np.radians(angle_deg)) & (np.abs(d_v - d_f) <= range_fraction * d_f)
    return np.any(same, axis=1)


def uniform_belief() -> np.ndarray:
    """The 8-bin orientation belief of a candidate nothing is known about."""
    return np.full(N_BINS, 1.0 / N_BINS)


def belief_valid(belief) -> bool:
    """8 finite, non-negative numbers with a positive sum."""
    try:
        b = np.asarray(belief, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return False
    return bool(b.shape[0] == N_BINS and np.all(np.isfinite(b)) and np.all(b >= 0)
                and b.sum() > 0)


def normalise_belief(belief: np.ndarray | None) -> np.ndarray:
    """A valid 8-bin belief: uniform if missing or invalid (see ``belief_valid``)."""
    if belief is None or not belief_valid(belief):
        return uniform_belief()
    b = np.asarray(belief, dtype=float).reshape(-1)
    return b / b.sum()


def combine_belief(p_by_bin: np.ndarray, belief: np.ndarray) -> np.ndarray:
    """P_recog per viewpoint, (K,), from (K, 8) per-bin probabilities and a belief."""
    p = np.asarray(p_by_bin, dtype=float) @ normalise_belief(belief)
    p = np.where(np.isfinite(p), p, 0.0)
    return np.clip(p, 0.0, 1.0)


@dataclass(frozen=True)
class AnalyticRecognitionModel:
    """Logistic-in-effective-distance recognition model (tests, offline planning)."""

    d50_m: float = 3.1
    width_m: float = 0.3
    n_faces: int = 4
    max_range_m: float = 3.0

    def p_by_bin(
        self, viewpoints_xy: np.ndarray, object_xy: np.ndarray, object_class: str = ""
    ) -> np.ndarray:
        """(K, 8) probability of recognition from each viewpoint for each orientation bin."""
        vp = np.asarray(viewpoints_xy, dtype=float).reshape(-1, 2)
        rel = vp - np.asarray(object_xy, dtype=float).reshape(1, 2)
        d = np.hypot(rel[:, 0], rel[:, 1])[:, None]
        bearing = np.arctan2(rel[:, 1], rel[:, 0])
        period = 2.0 * np.pi / self.n_faces
        diff = (bearing[:, None] - _BIN_YAW_RAD[None, :]) % period
        alpha = np.degrees(np.minimum(diff, period - diff))
        gain = np.interp(alpha, _ANGLE_DEG, _ANGLE_GAIN)
        # the divisor is >= 1e-12: no division by zero; gain 0 means never recognised
        d_eff = np.where(gain > 0, d / np.maximum(gain, 1e-12) ** (1 / 1.8), np.inf)
        z = np.minimum(np.maximum((d_eff - self.d50_m) / self.width_m, -50.0), 50.0)
        p = 1.0 / (1.0 + np.exp(z))
        return np.where((d <= self.max_range_m + 1e-9) & np.isfinite(p), p, 0.0)

    __call__ = p_by_bin
