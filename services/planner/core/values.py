"""Values and estimated times of groups: eqs. (3), (7)-(9)."""

from __future__ import annotations

import numpy as np

from services.mapper.core.room import points_in_polygon

from .types import ClassPrior


def value_object_group(classes_of_members: list[str], classes: dict[str, ClassPrior]) -> float:
    """Eq. (8), object group: sum of V_obj over the members (unknown class -> 0)."""
    return float(sum(classes[c].value if c in classes else 0.0 for c in classes_of_members))


def value_unknown_region(area_m2: float, total_unknown_m2: float,
                         classes: dict[str, ClassPrior], k_area: float) -> float:
    """Eq. (9): V_unk = k_area |R| + |R| / A_U * sum_j n̄_j V_obj(obj_j)."""
    if total_unknown_m2 <= 0:
        return 0.0
    expected = sum(p.expected_number * p.value for p in classes.values())
    return float(k_area * area_m2 + area_m2 / total_unknown_m2 * expected)


def t_hat_obj(area_m2: float, total_unknown_m2: float, classes: dict[str, ClassPrior],
              t_star_by_class: dict[str, float], t_mov_bar_s: float) -> float:
    """Eq. (3): expected time to verify the objects to be found in a region.

    |R|/A_U { sum_j n̄_j t*_j + t̄_mov (sum_j n̄_j - 1) }; the last factor is clamped at 0
    (for sum n̄ < 1 the paper's formula would make a travel time negative).
    """
    if total_unknown_m2 <= 0:
        return 0.0
    n_sum = sum(p.expected_number for p in classes.values())
    verify = sum(p.expected_number * t_star_by_class[name] for name, p in classes.items())
    return float(area_m2 / total_unknown_m2 * (verify + t_mov_bar_s * max(n_sum - 1.0, 0.0)))


def mean_distance_in_region_m(area_m2: float, polygon_m: tuple = (), n_side: int = 12
                              ) -> float:
    """Mean distance between two points of the region (t̄_mov estimate, eq. (3)).

    Deterministic: a regular grid of points inside the polygon, mean pairwise distance. With
    no polygon the region is taken as a square of the same area (mean distance 0.5214 a).
    """
    poly = np.asarray(polygon_m, dtype=float).reshape(-1, 2) if len(polygon_m) else None
    if poly is None or poly.shape[0] < 3 or not np.all(np.isfinite(poly)):
        return 0.5214 * float(np.sqrt(max(area_m2, 0.0)))
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    gx = lo[0] + (np.arange(n_side) + 0.5) * (hi[0] - lo[0]) / n_side
    gy = lo[1] + (np.arange(n_side) + 0.5) * (hi[1] - lo[1]) / n_side
    pts = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    inside = points_in_polygon(pts, poly).reshape(n_side, n_side)
    n = int(inside.sum())
    if n < 2:
        return 0.5214 * float(np.sqrt(max(area_m2, 0.0)))
    step = (hi - lo) / n_side
    return float(_grid_pair_distance_sum_m(inside, float(step[0]), float(step[1]))
                 / (n * (n - 1)))


def _grid_pair_distance_sum_m(inside: np.ndarray, step_x_m: float, step_y_m: float) -> float:
    """Sum of the distances of all ordered pairs of marked cells of a regular grid.

    On a grid a pair's distance depends only on its offset, so the sum is over the
    (2n-1)^2 offsets of (number of pairs at that offset) x (its length): the pair counts
    are the mask's autocorrelation (an FFT, rounded: integer counts far below 2^52), not the
    n^2 x n^2 distance matrix of every pair (16x less time at 12 x 12, measured)."""
    ny, nx = inside.shape
    shape = (2 * ny, 2 * nx)  # >= 2n - 1: no wrap-around
    f = np.fft.rfft2(inside.astype(float), shape)
    counts = np.rint(np.fft.irfft2(f * np.conj(f), shape))
    counts[0, 0] = 0.0  # a cell with itself
    dy = np.fft.fftfreq(shape[0], 1.0 / shape[0])[:, None] * step_y_m  # signed offsets
    dx = np.fft.fftfreq(shape[1], 1.0 / shape[1])[None, :] * step_x_m
    return float((counts * np.sqrt(dx * dx + dy * dy)).sum())


def polygon_area_m2(polygon_m) -> float:
    """Shoelace area of a polygon (0 for fewer than 3 finite vertices)."""
    p = np.asarray(polygon_m, dtype=float).reshape(-1, 2)
    if p.shape[0] < 3 or not np.all(np.isfinite(p)):
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)
