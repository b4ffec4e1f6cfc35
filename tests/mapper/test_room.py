"""The room polygon tests: the same cells and points inside as matplotlib's contains_points."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from services.mapper.core import room
from services.mapper.core.grid_map import GridGeometry
from services.mapper.core.room import points_in_polygon, polygon_mask


def _polygons(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    polys = []
    for k in range(n):
        m = int(rng.integers(3, 12))
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, m))
        r = rng.uniform(0.5, 3.0, m)
        poly = np.c_[r * np.cos(ang), r * np.sin(ang)]
        if k % 3 == 0:
            poly = np.round(poly * 4) / 4  # vertices on the grid lines
        polys.append(poly[::-1] if k % 2 else poly)  # both windings
    return polys


@pytest.mark.parametrize("block_elements", [room._BLOCK_ELEMENTS, 50])  # one block; many
def test_points_in_polygon_matches_matplotlib_on_edges_and_vertices(monkeypatch, block_elements):
    monkeypatch.setattr(room, "_BLOCK_ELEMENTS", block_elements)
    rng = np.random.default_rng(7)
    for poly in _polygons(rng, 120):
        pts = np.round(rng.uniform(-3.5, 3.5, (3000, 2)) * 8) / 8  # many on edges, vertices
        np.testing.assert_array_equal(points_in_polygon(pts, poly),
                                      Path(poly).contains_points(pts))


def test_polygon_mask_matches_matplotlib_and_ignores_non_finite_points():
    geo = GridGeometry(origin_x_m=-3.5, origin_y_m=-3.5, resolution_m=0.125, width=56,
                       height=56)
    xs, ys = geo.centre_grids()
    for poly in _polygons(np.random.default_rng(8), 40):
        truth = Path(poly).contains_points(np.column_stack([xs.ravel(), ys.ravel()]))
        np.testing.assert_array_equal(polygon_mask(geo, poly), truth.reshape(geo.shape))
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    pts = np.array([[0.5, 0.5], [np.nan, 0.5], [np.inf, np.inf], [2.0, 0.5]])
    assert points_in_polygon(pts, square).tolist() == [True, False, False, False]
    assert points_in_polygon(np.zeros((0, 2)), square).shape == (0,)
