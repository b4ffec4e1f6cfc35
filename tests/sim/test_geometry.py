"""``point_segment_distance_m`` in Python floats gives NumPy's values to the bit (it replaced
a NumPy version that robot_io's path check spent most of its time in)."""

from __future__ import annotations

import numpy as np

from sim.geometry import point_segment_distance_m


def _numpy_reference(pt, a, b) -> float:
    p, a_, b_ = (np.asarray(v, dtype=float) for v in (pt, a, b))
    ab = b_ - a_
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else float(np.clip((p - a_) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(p - (a_ + t * ab)))


def test_point_segment_distance_is_numpys_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    rows = rng.uniform(-12.0, 12.0, (20_000, 6))
    rows[::5] = np.round(rows[::5], 2)  # map-like coordinates: ties, shared corners
    rows[::7, 4:] = rows[::7, 2:4]  # degenerate segments
    rows[::11, :2] = rows[::11, 2:4]  # the point on an end
    for r in rows:
        pt, a, b = (r[0], r[1]), (r[2], r[3]), (r[4], r[5])
        assert point_segment_distance_m(pt, a, b) == _numpy_reference(pt, a, b), r.tolist()


def test_point_segment_distance_values() -> None:
    assert point_segment_distance_m((0.0, 1.0), (-1.0, 0.0), (1.0, 0.0)) == 1.0
    assert point_segment_distance_m((3.0, 4.0), (0.0, 0.0), (0.0, 0.0)) == 5.0
    assert point_segment_distance_m((2.0, 0.0), (-1.0, 0.0), (1.0, 0.0)) == 1.0
    assert np.isnan(point_segment_distance_m((np.nan, 0.0), (0.0, 0.0), (1.0, 0.0)))
