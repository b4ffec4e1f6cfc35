"""Where the camera has looked for objects: cells an object standing there would have shown in.

The LRF maps free space; it does not say whether the camera ever saw a place, and an object
the camera never saw is never a candidate. A cell is *looked at* once, in some image, a point
at an object's centre height above it (on the floor or on a furniture top) projects inside
the image, within the detection range, and the depth image there is not nearer than that
point by more than ``depth_tolerance_m`` (nothing stood in front: a z-buffer test, so walls,
furniture and occluding objects hide what is behind them). Pure and deterministic: state is
the cells looked at, changed only by :meth:`CoverageGrid.add_view`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import CameraPose, Intrinsics


@dataclass(frozen=True)
class CoverageConfig:
    """How looked-at cells are decided.

    resolution_m: cell size; 0.1 m is a quarter of the smallest object (the simulator's
    0.35-0.4 m boxes), fine enough that a box always covers a cell centre.
    max_range_m: the detector's range (``DetectionConfig.max_range_m``).
    support_heights_m: heights objects stand on: the floor, and furniture tops (the
    simulator's and the paper's tables are 0.7 m); a deployment with other furniture says so.
    object_height_m: the smallest object's height; its centre is tested above each support.
    depth_tolerance_m: half the smallest object side: an object at the point would be at
    least this near, so a surface seen up to this much nearer does not hide it.
    border_px: the point must project this far inside the image (a box centred closer to
    the border shows less than half of itself).
    """

    resolution_m: float = 0.1
    max_range_m: float = 9.0
    support_heights_m: tuple[float, ...] = (0.0, 0.7)
    object_height_m: float = 0.35
    depth_tolerance_m: float = 0.175
    border_px: int = 8


class CoverageGrid:
    """The cells looked at so far, on an unbounded grid anchored at the map origin (0, 0)."""

    def __init__(self, cfg: CoverageConfig | None = None) -> None:
        self.cfg = cfg or CoverageConfig()
        # the bounding box of the cells looked at, as a raster (True: looked at) whose cell
        # (0, 0) is grid cell ``_corner``: kept as it grows, so the coverage message of
        # every image is a copy, not a sort of every cell so far (``to_grid``)
        self._looked = np.zeros((0, 0), dtype=bool)
        self._corner = np.zeros(2, dtype=np.int64)  # (ix, iy) of the raster's first cell
        self._disc: np.ndarray | None = None

    def __len__(self) -> int:
        return int(np.count_nonzero(self._looked))

    def _offsets(self) -> np.ndarray:
        """Centres of the cells within range of a camera at the origin, (N, 2), cached."""
        if self._disc is None:
            res, r = self.cfg.resolution_m, self.cfg.max_range_m
            k = np.arange(-math.ceil(r / res) - 1, math.ceil(r / res) + 2)
            gx, gy = np.meshgrid(k * res, k * res)
            disc = np.stack([gx.ravel(), gy.ravel()], axis=-1)
            self._disc = disc[np.hypot(disc[:, 0], disc[:, 1]) <= r + res]
        return self._disc

    def add_view(self, depth_m: np.ndarray, intr: Intrinsics, pose: CameraPose) -> int:
        """Mark the cells this validated image looked at; returns how many are new."""
        cfg, res = self.cfg, self.cfg.resolution_m
        cam = np.asarray(pose.t_map_m, dtype=float)
        # cells of the disc around the camera's cell, kept within the horizontal field of view
        base = np.floor(cam[:2] / res)
        centres = (base + 0.5) * res + self._offsets()
        rel = centres - cam[:2]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        axis = np.asarray(pose.R_map_cam, dtype=float)[:2, 2]
        half_fov = math.atan2(intr.width_px / 2.0, intr.fx_px)
        norm = float(np.hypot(*axis))
        if norm > 1e-6:
            cos_off = (rel @ (axis / norm)) / np.maximum(dist, 1e-9)
            keep = (dist <= cfg.max_range_m) & (cos_off >= math.cos(min(half_fov + 0.2,
                                                                        math.pi)))
        else:  # looking straight down or up: keep the whole disc
            keep = dist <= cfg.max_range_m
        centres = centres[keep]
        seen = np.zeros(len(centres), dtype=bool)
        h, w = depth_m.shape[:2]
        b = cfg.border_px
        for support in cfg.support_heights_m:
            z = np.full((len(centres), 1), support + cfg.object_height_m / 2.0)
            p_cam = pose.to_cam(np.hstack([centres, z]))
            zc = p_cam[:, 2]
            ok = (zc > 0.05) & ~seen
            uv = intr.project(p_cam[ok])
            u, v = uv[:, 0], uv[:, 1]
            inside = (u >= b) & (u < w - b) & (v >= b) & (v < h - b)
            idx = np.flatnonzero(ok)[inside]
            d = depth_m[v[inside].astype(np.int64), u[inside].astype(np.int64)]
            # NaN depth (no return: beyond the far plane) hides nothing
            seen[idx[~(d < zc[idx] - cfg.depth_tolerance_m)]] = True
        return self._mark(np.floor(centres[seen] / res).astype(np.int64))

    def _mark(self, cells: np.ndarray) -> int:
        """Mark distinct grid cells (N, 2) of (ix, iy) as looked at; how many are new."""
        if len(cells) == 0:
            return 0
        self._cover(cells)
        ix, iy = (cells - self._corner).T
        new = ~self._looked[iy, ix]
        self._looked[iy[new], ix[new]] = True
        return int(np.count_nonzero(new))

    def _cover(self, cells: np.ndarray) -> None:
        """Grow the raster to the bounding box of itself and ``cells`` (grid indices)."""
        lo, hi = cells.min(axis=0), cells.max(axis=0)
        h, w = self._looked.shape
        if self._looked.size:
            top = self._corner + (w - 1, h - 1)
            if np.all(lo >= self._corner) and np.all(hi <= top):
                return
            lo, hi = np.minimum(lo, self._corner), np.maximum(hi, top)
        grown = np.zeros((int(hi[1] - lo[1]) + 1, int(hi[0] - lo[0]) + 1), dtype=bool)
        ox, oy = (self._corner - lo).tolist()
        grown[oy:oy + h, ox:ox + w] = self._looked
        self._looked, self._corner = grown, lo

    def looked_at(self, x_m: float, y_m: float) -> bool:
        """Whether the cell holding (x, y) has been looked at."""
        res = self.cfg.resolution_m
        ix = math.floor(x_m / res) - int(self._corner[0])
        iy = math.floor(y_m / res) - int(self._corner[1])
        h, w = self._looked.shape
        return 0 <= ix < w and 0 <= iy < h and bool(self._looked[iy, ix])

    def to_grid(self) -> tuple[float, float, int, int, np.ndarray]:
        """(origin_x_m, origin_y_m, width, height, data) of the bounding box of the cells
        looked at, row-major from the origin, 0 = looked at, -1 = not (ROS OccupancyGrid
        conventions); an empty grid is (0, 0, 0, 0, [])."""
        res = self.cfg.resolution_m
        if not self._looked.size:
            return 0.0, 0.0, 0, 0, np.zeros(0, dtype=np.int8)
        height, width = self._looked.shape
        data = np.full((height, width), -1, dtype=np.int8)
        data[self._looked] = 0
        x0, y0 = (int(v) for v in self._corner)
        return float(x0 * res), float(y0 * res), width, height, data.reshape(-1)
