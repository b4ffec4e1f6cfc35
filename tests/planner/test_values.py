"""t̄_mov's mean distance in a region (eq. (3)): the numbers scipy's pdist and matplotlib's
contains_points give, without either at run time."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.path import Path
from scipy.spatial.distance import pdist

from services.planner.core.values import _pairwise_distances_m, mean_distance_in_region_m


def _reference_m(area_m2: float, poly: np.ndarray, n_side: int = 12) -> float:
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    gx = lo[0] + (np.arange(n_side) + 0.5) * (hi[0] - lo[0]) / n_side
    gy = lo[1] + (np.arange(n_side) + 0.5) * (hi[1] - lo[1]) / n_side
    pts = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    pts = pts[Path(poly).contains_points(pts)]
    return 0.5214 * math.sqrt(area_m2) if len(pts) < 2 else float(pdist(pts).mean())


def test_pairwise_distances_equal_pdist():
    rng = np.random.default_rng(3)
    for n in (2, 3, 17, 144):
        pts = rng.uniform(-5.0, 5.0, (n, 2))
        np.testing.assert_array_equal(_pairwise_distances_m(pts), pdist(pts))


def test_mean_distance_equals_the_scipy_matplotlib_reference():
    rng = np.random.default_rng(4)
    for _ in range(60):
        m = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, m))
        r = rng.uniform(0.2, 4.0, m)
        poly = np.c_[r * np.cos(ang), r * np.sin(ang)] + rng.uniform(-3.0, 3.0, 2)
        assert mean_distance_in_region_m(2.0, tuple(map(tuple, poly))) == _reference_m(2.0, poly)
    square = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
    assert math.isclose(mean_distance_in_region_m(4.0, square), 0.5214 * 2.0, rel_tol=0.02)
    assert mean_distance_in_region_m(4.0) == 0.5214 * 2.0  # no polygon: the square's formula
