"""S_obs: the 24 verification viewpoints of Sec. IV-B around one object.

Three concentric circles, 8 viewpoints each (ring-major order: index = ring * 8 + k), at
bearings k * 45 deg from +x so every viewpoint faces one of the 8 orientation bins head-on.
Radii: ``ring_fractions`` of the maximum recognisable range, default (1/3, 2/3, 1); the
outermost circle has radius = maximum recognisable range (the paper) and its 8 points are
the object's entry points (Sec. IV-C-2).
"""

from __future__ import annotations

import numpy as np

N_PER_RING = 8
DEFAULT_RING_FRACTIONS = (1.0 / 3.0, 2.0 / 3.0, 1.0)


def viewpoint_offsets(
    max_range_m: float, ring_fractions: tuple[float, ...] = DEFAULT_RING_FRACTIONS
) -> np.ndarray:
    """(3 * 8, 2) offsets of the viewpoints from the object centre, metres."""
    ang = np.arange(N_PER_RING) * (2.0 * np.pi / N_PER_RING)
    unit = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return np.concatenate([unit * (f * max_range_m) for f in ring_fractions], axis=0)


def viewpoints_around(
    object_xy: np.ndarray,
    max_range_m: float,
    ring_fractions: tuple[float, ...] = DEFAULT_RING_FRACTIONS,
) -> np.ndarray:
    """World positions (24, 2) of S_obs for an object at ``object_xy``."""
    return np.asarray(object_xy, dtype=float)[None, :] + viewpoint_offsets(
        max_range_m, ring_fractions
    )


def outer_ring_indices(n_rings: int = 3) -> np.ndarray:
    """Indices of the outermost circle (the entry points) in the ring-major order."""
    return np.arange((n_rings - 1) * N_PER_RING, n_rings * N_PER_RING)
