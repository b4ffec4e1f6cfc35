"""t̄_mov's mean distance in a region (eq. (3)): the numbers scipy's pdist and matplotlib's
contains_points give (to rounding), without either at run time."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.path import Path
from scipy.spatial.distance import pdist

from services.planner.core.values import _grid_pair_distance_sum_m, mean_distance_in_region_m


def _reference_m(area_m2: float, poly: np.ndarray, n_side: int = 12) -> float:
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    gx = lo[0] + (np.arange(n_side) + 0.5) * (hi[0] - lo[0]) / n_side
    gy = lo[1] + (np.arange(n_side) + 0.5) * (hi[1] - lo[1]) / n_side
    pts = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    pts = pts[Path(poly).contains_points(pts)]
    return 0.5214 * math.sqrt(area_m2) if len(pts) < 2 else float(pdist(pts).mean())


def test_grid_pair_distance_sum_equals_every_pair():
    """The offset-count sum against pdist over every pair of the marked cells."""
    rng = np.random.default_rng(3)
    for ny, nx, keep in ((1, 2, 1.0), (3, 3, 0.5), (12, 12, 0.7), (12, 12, 1.0), (5, 9, 0.3)):
        inside = rng.uniform(size=(ny, nx)) < keep
        sx, sy = rng.uniform(0.05, 1.0, 2)
        yy, xx = np.nonzero(inside)
        pts = np.c_[xx * sx, yy * sy]
        want = 2.0 * pdist(pts).sum() if len(pts) > 1 else 0.0
        assert math.isclose(_grid_pair_distance_sum_m(inside, sx, sy), want, rel_tol=1e-12,
                            abs_tol=1e-12)


def test_mean_distance_equals_the_scipy_matplotlib_reference():
    rng = np.random.default_rng(4)
    for _ in range(60):
        m = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, m))
        r = rng.uniform(0.2, 4.0, m)
        poly = np.c_[r * np.cos(ang), r * np.sin(ang)] + rng.uniform(-3.0, 3.0, 2)
        assert math.isclose(mean_distance_in_region_m(2.0, tuple(map(tuple, poly))),
                            _reference_m(2.0, poly), rel_tol=1e-12)
    square = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
    assert math.isclose(mean_distance_in_region_m(4.0, square), 0.5214 * 2.0, rel_tol=0.02)
    assert mean_distance_in_region_m(4.0) == 0.5214 * 2.0  # no polygon: the square's formula
