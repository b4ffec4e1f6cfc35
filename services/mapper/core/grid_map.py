"""Grid geometry and the ROS-convention occupancy map shared by the mapper and its consumers.

Conventions (identical to ``nav_msgs/OccupancyGrid``):
- ``data`` is a 2-D ``np.int8`` array of shape ``(height, width)``: row index = y cell index
  ``iy``, column index = x cell index ``ix``; flattening it row-major gives the message's data.
- ``origin`` is the world position (map frame) of the *lower-left corner* of cell ``(0, 0)``;
  cell ``(ix, iy)`` covers ``[ox + ix*res, ox + (ix+1)*res) x [oy + iy*res, oy + (iy+1)*res)``
  and its centre is at ``origin + (i + 0.5) * res``. Origin yaw is always 0.
- Values: ``-1`` unknown, ``0..100`` occupancy probability in percent.
  Classification used by every consumer here: unknown ``< 0``; occupied ``>= occupied_min``
  (default 50); free ``0 <= v < occupied_min``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

#: Default classification threshold: a cell with ROS value >= this is occupied.
OCCUPIED_MIN = 50
UNKNOWN = -1


def finite_rows(pts: np.ndarray) -> np.ndarray:
    """Rows of an ``(N, 2)`` array with both coordinates finite: two element-wise tests and
    an and, the same booleans as ``np.all(np.isfinite(pts), axis=1)``, which walks the
    length-2 axis element by element (20x the time at 20 000 points, measured)."""
    return np.isfinite(pts[:, 0]) & np.isfinite(pts[:, 1])


class MapFormatError(ValueError):
    """Raised when an occupancy map (or its geometry) is malformed or unsupported."""


@dataclass(frozen=True)
class GridGeometry:
    """Placement of a regular grid in the map frame (see module docstring for conventions)."""

    origin_x_m: float
    origin_y_m: float
    resolution_m: float
    width: int  # number of columns (x cells)
    height: int  # number of rows (y cells)

    def __post_init__(self) -> None:
        for name in ("origin_x_m", "origin_y_m", "resolution_m"):
            if not math.isfinite(getattr(self, name)):
                raise MapFormatError(f"GridGeometry.{name} must be finite")
        if self.resolution_m <= 0.0:
            raise MapFormatError("GridGeometry.resolution_m must be > 0")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise MapFormatError(f"GridGeometry size must be positive, got "
                                 f"{self.width}x{self.height}")

    @classmethod
    def from_polygon(cls, polygon_m: Sequence[Sequence[float]] | np.ndarray,
                     resolution_m: float = 0.05, margin_m: float = 0.5) -> GridGeometry:
        """Grid covering the polygon's bounding box plus ``margin_m`` on every side.

        The origin is exactly ``bbox_min - margin`` so the same polygon always gives the same grid.
        """
        poly = np.asarray(polygon_m, dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
            raise MapFormatError(f"room polygon must be (P>=3, 2), got shape {poly.shape}")
        if not np.all(np.isfinite(poly)):
            raise MapFormatError("room polygon has non-finite vertices")
        if not (math.isfinite(margin_m) and margin_m >= 0.0):
            raise MapFormatError("margin_m must be finite and >= 0")
        lo = poly.min(axis=0) - margin_m
        hi = poly.max(axis=0) + margin_m
        # The 1e-9 guard keeps e.g. 8.0 / 0.05 = 160.00000000000003 from becoming 161.
        width = int(math.ceil((hi[0] - lo[0]) / resolution_m - 1e-9))
        height = int(math.ceil((hi[1] - lo[1]) / resolution_m - 1e-9))
        return cls(float(lo[0]), float(lo[1]), float(resolution_m), width, height)

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(height, width)``."""
        return (int(self.height), int(self.width))

    @property
    def size(self) -> int:
        return int(self.height) * int(self.width)

    def world_to_cell(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell indices ``(ix, iy)`` of ``(N, 2)`` points and a mask of those inside the grid.

        Non-finite points and points off the grid get ``inside=False`` (their indices are 0).
        """
        pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        finite = finite_rows(pts)
        gx = np.where(finite, (pts[:, 0] - self.origin_x_m) / self.resolution_m, -1.0)
        gy = np.where(finite, (pts[:, 1] - self.origin_y_m) / self.resolution_m, -1.0)
        ix = np.floor(gx)
        iy = np.floor(gy)
        inside = finite & (ix >= 0) & (ix < self.width) & (iy >= 0) & (iy < self.height)
        ix = np.where(inside, ix, 0).astype(np.int64)
        iy = np.where(inside, iy, 0).astype(np.int64)
        return ix, iy, inside

    def cell_centres(self, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        """World coordinates ``(N, 2)`` of the centres of cells ``(ix, iy)``."""
        x = self.origin_x_m + (np.asarray(ix, dtype=np.float64) + 0.5) * self.resolution_m
        y = self.origin_y_m + (np.asarray(iy, dtype=np.float64) + 0.5) * self.resolution_m
        return np.stack([x, y], axis=-1)

    def centre_grids(self) -> tuple[np.ndarray, np.ndarray]:
        """``(X, Y)`` arrays of shape ``(height, width)`` with every cell centre."""
        xs = self.origin_x_m + (np.arange(self.width) + 0.5) * self.resolution_m
        ys = self.origin_y_m + (np.arange(self.height) + 0.5) * self.resolution_m
        return np.meshgrid(xs, ys)

    def contains_point(self, x_m: float, y_m: float) -> bool:
        """True if the world point lies on the grid (finite and inside its extent)."""
        _, _, inside = self.world_to_cell(np.array([[x_m, y_m]], dtype=np.float64))
        return bool(inside[0])


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """An occupancy grid in ROS convention: ``data`` int8 ``(height, width)``, -1 unknown."""

    geometry: GridGeometry
    data: np.ndarray

    def __post_init__(self) -> None:
        arr = np.asarray(self.data)
        if arr.shape != self.geometry.shape:
            raise MapFormatError(f"data shape {arr.shape} != geometry shape {self.geometry.shape}")
        if arr.dtype != np.int8:
            raise MapFormatError(f"data must be int8, got {arr.dtype}")
        frozen = np.array(arr, dtype=np.int8, copy=True)
        frozen.setflags(write=False)
        object.__setattr__(self, "data", frozen)

    @property
    def resolution_m(self) -> float:
        return self.geometry.resolution_m

    @property
    def origin_m(self) -> tuple[float, float]:
        return (self.geometry.origin_x_m, self.geometry.origin_y_m)

    def unknown_mask(self) -> np.ndarray:
        return self.data < 0

    def occupied_mask(self, occupied_min: int = OCCUPIED_MIN) -> np.ndarray:
        return self.data >= occupied_min

    def free_mask(self, occupied_min: int = OCCUPIED_MIN) -> np.ndarray:
        return (self.data >= 0) & (self.data < occupied_min)

    def ros_fields(self) -> dict[str, object]:
        """Fields for a ``nav_msgs/OccupancyGrid`` (info + flat row-major data)."""
        return {
            "width": int(self.geometry.width),
            "height": int(self.geometry.height),
            "resolution_m": float(self.geometry.resolution_m),
            "origin_x_m": float(self.geometry.origin_x_m),
            "origin_y_m": float(self.geometry.origin_y_m),
            "data": self.data.reshape(-1).copy(),
        }


def from_ros_occupancy(data: Sequence[int] | np.ndarray, width: int, height: int,
                       resolution_m: float, origin_x_m: float, origin_y_m: float,
                       origin_yaw_rad: float = 0.0) -> OccupancyMap:
    """Build an :class:`OccupancyMap` from the fields of a received ``nav_msgs/OccupancyGrid``.

    ``data`` may be the flat row-major message data or a ``(height, width)`` array. Values
    outside ``[-1, 100]`` are repaired (``< -1`` -> unknown, ``> 100`` -> 100) and logged with a
    count. Raises :class:`MapFormatError` for a size mismatch, a bad resolution or origin, or a
    non-zero origin yaw (rotated maps are not supported).
    """
    if not math.isfinite(origin_yaw_rad) or abs(origin_yaw_rad) > 1e-9:
        raise MapFormatError(f"rotated map origins are not supported (yaw={origin_yaw_rad})")
    try:
        geometry = GridGeometry(float(origin_x_m), float(origin_y_m), float(resolution_m),
                                int(width), int(height))
    except (TypeError, ValueError, OverflowError) as exc:
        if isinstance(exc, MapFormatError):
            raise
        raise MapFormatError(f"bad map info: {exc}") from exc
    arr = np.asarray(data)
    if arr.size != geometry.size:
        raise MapFormatError(f"map data has {arr.size} cells, expected {width}x{height}")
    if arr.dtype.kind not in "iub":
        raise MapFormatError(f"map data must be integers, got dtype {arr.dtype}")
    wide = arr.astype(np.int64).reshape(geometry.shape)
    n_low = int(np.count_nonzero(wide < -1))
    n_high = int(np.count_nonzero(wide > 100))
    if n_low or n_high:
        logger.warning("occupancy map: %d values < -1 set to unknown, %d values > 100 set to 100",
                       n_low, n_high)
        wide = np.where(wide < -1, -1, np.minimum(wide, 100))
    return OccupancyMap(geometry, wide.astype(np.int8))
