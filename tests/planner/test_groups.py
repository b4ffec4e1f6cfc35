"""Groups (Sec. IV-A): a set is one group iff some point is within range of every member."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.core import cluster_candidates, common_point


def _grid_has_common_point(c, r, step=0.02):
    lo, hi = c.min(axis=0) - r.max(), c.max(axis=0) + r.max()
    xs, ys = np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    return bool(np.any(np.all(np.linalg.norm(pts[:, None] - c[None], axis=-1) <= r, axis=1)))


def test_common_point_against_grid_search():
    rng = np.random.default_rng(0)
    agree = 0
    for _ in range(40):
        k = int(rng.integers(2, 5))
        c = rng.uniform(0, 4, (k, 2))
        r = rng.uniform(0.8, 2.5, k)
        w = common_point(c, r)
        grid = _grid_has_common_point(c, r)
        if w is not None:
            assert np.all(np.linalg.norm(w - c, axis=1) <= r + 1e-6)
        if (w is not None) == grid:
            agree += 1
        else:  # disagreement only on a razor-thin intersection the grid misses
            assert w is not None
    assert agree >= 37


def test_pairwise_overlap_is_not_enough_for_three():
    # Equilateral triangle of side 2: r = 1.1 overlaps pairwise but the circumradius is 1.155.
    c = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, np.sqrt(3.0)]])
    assert common_point(c, np.full(3, 1.1)) is None
    assert common_point(c, np.full(3, 1.2)) is not None
    groups = cluster_candidates(c, np.full(3, 1.1))
    assert sorted(len(g) for g in groups) == [1, 2]


def test_clustering_paper_fig7b_layout():
    pos = np.array([[1.0, 2.2], [1.6, 2.8], [3.6, 3.0], [6.2, 1.4]])  # A1, C1, B1, B2
    assert cluster_candidates(pos, np.full(4, 1.3)) == [[0, 1], [2], [3]]
    assert cluster_candidates(pos, np.full(4, 3.0)) == [[0, 1, 2, 3]]


@pytest.mark.parametrize("n", [0, 1])
def test_trivial_inputs(n):
    assert cluster_candidates(np.zeros((n, 2)), np.ones(n)) == [[i] for i in range(n)]
    assert (common_point(np.zeros((n, 2)), np.ones(n)) is None) == (n == 0)


def test_unequal_ranges_and_nested_disks():
    c = np.array([[0.0, 0.0], [0.5, 0.0]])
    w = common_point(c, np.array([3.0, 0.2]))  # small disk inside the big one
    assert w is not None and np.linalg.norm(w - c[1]) <= 0.2 + 1e-9
