"""Grid traversal against a brute-force reference."""

from __future__ import annotations

import numpy as np

from services.mapper.core.grid_map import GridGeometry
from services.mapper.core.raytrace import clip_to_grid, traverse


def _brute_cells(geo: GridGeometry, p0, p1, n: int = 20000) -> set[int]:
    t = np.linspace(0.0, 1.0, n)
    pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
    ix, iy, inside = geo.world_to_cell(pts)
    return set((iy[inside] * geo.width + ix[inside]).tolist())


def _touching_cells(geo: GridGeometry, p0, p1, eps: float = 1e-7) -> set[int]:
    """Cells whose closed box, grown by eps, meets the segment (Liang-Barsky per cell)."""
    out = set()
    res = geo.resolution_m
    d = p1 - p0
    for iy in range(geo.height):
        for ix in range(geo.width):
            lo = np.array([geo.origin_x_m + ix * res - eps, geo.origin_y_m + iy * res - eps])
            hi = lo + res + 2 * eps
            t0, t1 = 0.0, 1.0
            ok = True
            for k in range(2):
                if abs(d[k]) < 1e-15:
                    ok &= lo[k] <= p0[k] <= hi[k]
                else:
                    a, b = (lo[k] - p0[k]) / d[k], (hi[k] - p0[k]) / d[k]
                    t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
            if ok and t0 <= t1:
                out.add(iy * geo.width + ix)
    return out


def test_traverse_matches_brute_force():
    geo = GridGeometry(-0.3, 0.1, 0.1, 24, 18)
    rng = np.random.default_rng(3)
    for _ in range(40):
        p0 = np.array([rng.uniform(-0.3, 2.1), rng.uniform(0.1, 1.9)])
        ang = rng.uniform(-np.pi, np.pi)
        p1 = p0 + rng.uniform(0.0, 3.0) * np.array([np.cos(ang), np.sin(ang)])
        ex, ey, _ = clip_to_grid(geo, p0[0], p0[1], np.array([p1[0]]), np.array([p1[1]]))
        p1 = np.array([ex[0], ey[0]])
        got = set(traverse(geo, p0[0], p0[1], np.array([p1[0]]), np.array([p1[1]])).tolist())
        # Every cell a dense sampling visits is found, and nothing the segment does not touch.
        assert _brute_cells(geo, p0, p1) <= got
        assert got <= _touching_cells(geo, p0, p1)


def test_axis_aligned_and_zero_length_segments():
    geo = GridGeometry(0.0, 0.0, 1.0, 5, 5)
    cells = traverse(geo, 0.5, 0.5, np.array([3.5, 0.5, 0.5]), np.array([0.5, 2.5, 0.5]))
    assert set(cells.tolist()) == {0, 1, 2, 3, 5, 10}


def test_clip_to_grid():
    geo = GridGeometry(0.0, 0.0, 1.0, 4, 3)
    x, y, clipped = clip_to_grid(geo, 1.0, 1.0, np.array([9.0, 2.0, 1.0]),
                                 np.array([1.0, 2.0, -5.0]))
    assert np.allclose(x, [4.0, 2.0, 1.0]) and np.allclose(y, [1.0, 2.0, 0.0])
    assert list(clipped) == [True, False, True]
