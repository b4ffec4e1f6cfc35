"""Map quality against ground truth (tests, benchmarks, the simulator integration test)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .grid_map import OCCUPIED_MIN, OccupancyMap


def _check(occ_map: OccupancyMap, *masks: np.ndarray | None) -> None:
    for m in masks:
        if m is not None and m.shape != occ_map.geometry.shape:
            raise ValueError(f"mask shape {m.shape} != map shape {occ_map.geometry.shape}")


def free_space_iou(occ_map: OccupancyMap, truth_free: np.ndarray,
                   eval_mask: np.ndarray | None = None,
                   occupied_min: int = OCCUPIED_MIN) -> float:
    """Intersection over union of the map's free cells and the true free cells.

    ``eval_mask`` (e.g. the room polygon) restricts the cells considered. Returns 1.0 when both
    sets are empty.
    """
    _check(occ_map, truth_free, eval_mask)
    est = occ_map.free_mask(occupied_min)
    truth = truth_free.astype(bool)
    if eval_mask is not None:
        est = est & eval_mask
        truth = truth & eval_mask
    union = int(np.count_nonzero(est | truth))
    return 1.0 if union == 0 else int(np.count_nonzero(est & truth)) / union


def occupied_precision(occ_map: OccupancyMap, truth_occupied: np.ndarray,
                       eval_mask: np.ndarray | None = None, tolerance_cells: int = 0,
                       occupied_min: int = OCCUPIED_MIN) -> float:
    """Fraction of the map's occupied cells that are truly occupied (within ``tolerance_cells``
    of a truly occupied cell, 8-neighbourhood). Returns 1.0 when the map has no occupied cell."""
    _check(occ_map, truth_occupied, eval_mask)
    est = occ_map.occupied_mask(occupied_min)
    if eval_mask is not None:
        est = est & eval_mask
    truth = truth_occupied.astype(bool)
    if tolerance_cells > 0:
        truth = ndimage.binary_dilation(truth, np.ones((3, 3), bool), iterations=tolerance_cells)
    n = int(np.count_nonzero(est))
    return 1.0 if n == 0 else int(np.count_nonzero(est & truth)) / n
