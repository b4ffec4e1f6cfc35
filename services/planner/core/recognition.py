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
        d = np.hypot(rel[:, 0], rel[:, 1])
        bearing = np.arctan2(rel[:, 1], rel[:, 0])
        yaw = np.arange(N_BINS) * (2.0 * np.pi / N_BINS)
        period = 2.0 * np.pi / self.n_faces
        diff = (bearing[:, None] - yaw[None, :]) % period
        alpha = np.degrees(np.minimum(diff, period - diff))
        gain = np.interp(alpha, _ANGLE_DEG, _ANGLE_GAIN)
        with np.errstate(divide="ignore"):
            d_eff = np.where(gain > 0, d[:, None] / np.maximum(gain, 1e-12) ** (1 / 1.8), np.inf)
        p = 1.0 / (1.0 + np.exp(np.clip((d_eff - self.d50_m) / self.width_m, -50, 50)))
        p = np.where(d[:, None] <= self.max_range_m + 1e-9, p, 0.0)
        return np.where(np.isfinite(p), p, 0.0)

    __call__ = p_by_bin
