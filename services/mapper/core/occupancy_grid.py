"""Log-odds occupancy grid updated from laser scans (pure, deterministic).

Log-odds are stored as ``int16`` in units of 1/``scale`` (default 0.01), so accumulation is exact
integer arithmetic and the beam geometry is plain float64 numpy with no reductions: replaying the
same scans gives a bit-identical grid (``digest()``). Defaults: hit +0.85 (p=0.70), miss -0.40
(p=0.40), clamped to [-2.0, 3.5]. Within one scan a cell is updated at most once, and a hit wins
over a miss (so a scan is an unordered set of beams).

Beam model: a beam with a valid return ``range_min <= r < range_max`` clears every cell it passes
up to ``r - clear_short_m`` and marks the cell containing the point ``r + hit_extension_m`` along
the beam. Defaults are half a cell each: the obstacle lies *beyond* its surface, so the marked
cell is the one whose centre is most likely inside it; and a beam grazing a wall, whose range
noise carries its end into the wall, must not clear the wall's cells (clearing stops short by
more than twice the range noise of a typical LRF).

A beam with ``r >= range_max`` or ``+inf`` is a no-return: with ``max_range_policy="clear"``
(default) it clears cells up to ``range_max`` and marks nothing; with ``"ignore"`` it is skipped.
REP 117 defines ``+inf`` as "no object detected within range_max", which is what a dark, glassy
or grazed wall gives too, so a no-return is weaker evidence than the map's: it clears only up to
the first cell the map holds occupied (log-odds > 0), never that cell nor what lies behind it.
Walls therefore survive any number of no-returns (a scan of +inf from anyone); only returns
beyond a wall clear it. NaN, negative (incl. ``-inf``, REP 117's "too close") and
``r < range_min`` beams are invalid: ignored and counted. Beams are clipped at the grid's edge
(a clipped beam marks nothing).
"""

from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from .diagnostics import WarnOnce
from .grid_map import GridGeometry, OccupancyMap
from .raytrace import clip_to_grid, end_cells, open_fraction, traverse

logger = logging.getLogger(__name__)

MaxRangePolicy = Literal["clear", "ignore"]


@dataclass(frozen=True)
class LogOddsParams:
    """Integer log-odds increments; real log-odds = value / scale."""

    hit: int = 85
    miss: int = -40
    clamp_min: int = -200
    clamp_max: int = 350
    scale: int = 100

    def __post_init__(self) -> None:
        if not (self.hit > 0 and self.miss < 0 and self.clamp_min < 0 < self.clamp_max):
            raise ValueError("LogOddsParams needs hit > 0, miss < 0, clamp_min < 0 < clamp_max")
        if self.scale <= 0 or max(abs(self.clamp_min), self.clamp_max) + self.hit > 32000:
            raise ValueError("LogOddsParams out of int16 range")


@dataclass
class ScanCounters:
    """Running totals the node can publish (``as_dict``)."""

    scans_received: int = 0
    scans_integrated: int = 0
    scans_rejected_empty: int = 0
    scans_rejected_shape: int = 0
    scans_rejected_angles: int = 0
    scans_rejected_params: int = 0
    scans_rejected_pose: int = 0
    beams_received: int = 0
    beams_hit: int = 0
    beams_max_range: int = 0
    beams_nan: int = 0
    beams_negative: int = 0
    beams_below_min: int = 0
    beams_clipped: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@dataclass(frozen=True)
class ScanResult:
    """Outcome of one ``integrate_scan`` call."""

    accepted: bool
    reason: str = ""  # "" if accepted, else one of: empty, shape, angles, params, pose
    n_hit: int = 0
    n_max_range: int = 0
    n_ignored: int = 0
    n_clipped: int = 0


def _all_finite(values: Sequence[object]) -> bool:
    """True if every value is a finite real scalar (False for NaN, inf, strings, arrays...)."""
    try:
        return all(math.isfinite(float(v)) for v in values)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


def _probability_lut(params: LogOddsParams) -> np.ndarray:
    """ROS value (0..100) for every integer log-odds in [clamp_min, clamp_max].

    The sign of the log-odds is preserved (l < 0 -> <= 49, l > 0 -> >= 51, l == 0 -> 50) so the
    ROS-side classification (occupied >= 50) agrees with the log-odds sign.
    """
    lo = np.arange(params.clamp_min, params.clamp_max + 1)
    p = 1.0 / (1.0 + np.exp(-lo / params.scale))
    v = np.rint(100.0 * p).astype(np.int64)
    v = np.where(lo < 0, np.minimum(v, 49), np.where(lo > 0, np.maximum(v, 51), 50))
    return v.astype(np.int8)


class LogOddsGrid:
    """Occupancy grid over a fixed extent (e.g. the room prior's bounding box plus a margin)."""

    def __init__(self, geometry: GridGeometry, params: LogOddsParams | None = None, *,
                 hit_extension_m: float | None = None, clear_short_m: float | None = None,
                 max_range_policy: MaxRangePolicy = "clear") -> None:
        if max_range_policy not in ("clear", "ignore"):
            raise ValueError(f"max_range_policy must be 'clear' or 'ignore', got "
                             f"{max_range_policy!r}")
        self.geometry = geometry
        self.params = params or LogOddsParams()
        ext = 0.5 * geometry.resolution_m if hit_extension_m is None else float(hit_extension_m)
        if not (math.isfinite(ext) and 0.0 <= ext < 2.0 * geometry.resolution_m):
            raise ValueError("hit_extension_m must be in [0, 2 * resolution)")
        self.hit_extension_m = ext
        short = 0.5 * geometry.resolution_m if clear_short_m is None else float(clear_short_m)
        if not (math.isfinite(short) and short >= 0.0):
            raise ValueError("clear_short_m must be finite and >= 0")
        self.clear_short_m = short
        self.max_range_policy: MaxRangePolicy = max_range_policy
        self.counters = ScanCounters()
        self._log_odds = np.zeros(geometry.shape, dtype=np.int16)
        self._observed = np.zeros(geometry.shape, dtype=bool)
        self._lut = _probability_lut(self.params)
        self._warn = WarnOnce(logger)

    @classmethod
    def from_polygon(cls, polygon_m: Sequence[Sequence[float]] | np.ndarray,
                     resolution_m: float = 0.05, margin_m: float = 0.5,
                     **kwargs: object) -> LogOddsGrid:
        """Grid over the room polygon's bounding box plus ``margin_m``."""
        return cls(GridGeometry.from_polygon(polygon_m, resolution_m, margin_m), **kwargs)

    # ------------------------------------------------------------------ state access
    @property
    def log_odds(self) -> np.ndarray:
        """Read-only view of the integer log-odds, shape ``(height, width)``."""
        view = self._log_odds.view()
        view.setflags(write=False)
        return view

    @property
    def observed(self) -> np.ndarray:
        """Read-only mask of cells updated at least once."""
        view = self._observed.view()
        view.setflags(write=False)
        return view

    def to_ros_occupancy(self) -> np.ndarray:
        """``np.int8 (height, width)``: -1 never observed, else round(100 * p) (sign-preserving)."""
        v = self._lut[self._log_odds.astype(np.int64) - self.params.clamp_min]
        return np.where(self._observed, v, np.int8(-1)).astype(np.int8)

    def to_map(self) -> OccupancyMap:
        """The grid as an :class:`OccupancyMap` (what /map carries)."""
        return OccupancyMap(self.geometry, self.to_ros_occupancy())

    def digest(self) -> str:
        """SHA-256 of the full state: equal digests <=> bit-identical grids."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self._log_odds).tobytes())
        h.update(np.ascontiguousarray(self._observed).tobytes())
        return h.hexdigest()

    # ------------------------------------------------------------------ update
    def _reject(self, reason: str, msg: str, *args: object) -> ScanResult:
        setattr(self.counters, f"scans_rejected_{reason}",
                getattr(self.counters, f"scans_rejected_{reason}") + 1)
        self._warn(f"reject_{reason}", "scan rejected (%s): " + msg, reason, *args)
        return ScanResult(accepted=False, reason=reason)

    def _no_return_misses(self, sx: float, sy: float, x1_m: np.ndarray,
                          y1_m: np.ndarray) -> np.ndarray:
        """Flat mask of the cells no-return beams clear: up to the first occupied cell."""
        occupied = (self._log_odds > 0).reshape(-1)
        frac = open_fraction(self.geometry, sx, sy, x1_m, y1_m, occupied)
        cells = traverse(self.geometry, sx, sy, sx + frac * (x1_m - sx), sy + frac * (y1_m - sy))
        mask = np.zeros(self.geometry.size, dtype=bool)
        mask[cells] = True
        return mask & ~occupied

    def integrate_scan(self, pose_x_m: float, pose_y_m: float, pose_yaw_rad: float,
                       ranges_m: np.ndarray | Sequence[float], angle_min_rad: float,
                       angle_increment_rad: float, range_min_m: float, range_max_m: float, *,
                       angle_max_rad: float | None = None, sensor_x_m: float = 0.0,
                       sensor_y_m: float = 0.0, sensor_yaw_rad: float = 0.0) -> ScanResult:
        """Integrate one scan taken at robot pose ``(x, y, yaw)`` in the map frame.

        Beam ``i`` points at ``pose_yaw + sensor_yaw + angle_min + i * angle_increment`` from the
        sensor at ``pose + R(yaw) @ (sensor_x, sensor_y)``. If ``angle_max_rad`` is given it must
        equal ``angle_min + (n - 1) * increment`` (ROS LaserScan) within half an increment.
        Whole-scan problems (empty, not 1-D, angle mismatch, bad range limits, non-finite pose,
        sensor off the grid) reject the scan; bad beams are ignored. Never raises on bad data;
        everything is counted in :attr:`counters` and logged once per kind.
        """
        c = self.counters
        c.scans_received += 1
        ranges = np.asarray(ranges_m)
        if ranges.ndim != 1 or ranges.dtype.kind not in "fiu":
            return self._reject("shape", "ranges must be a 1-D numeric array, got shape %s "
                                "dtype %s", ranges.shape, ranges.dtype)
        n = int(ranges.size)
        if n == 0:
            return self._reject("empty", "no beams")
        c.beams_received += n
        scalars = (angle_min_rad, angle_increment_rad, range_min_m, range_max_m)
        if not _all_finite(scalars) or angle_increment_rad == 0.0 \
                or not (0.0 <= range_min_m < range_max_m):
            return self._reject("params", "angle_min=%s increment=%s range_min=%s range_max=%s",
                                angle_min_rad, angle_increment_rad, range_min_m, range_max_m)
        if angle_max_rad is not None:
            expected = angle_min_rad + (n - 1) * angle_increment_rad
            if not (_all_finite((angle_max_rad,))
                    and abs(expected - angle_max_rad) <= 0.5 * abs(angle_increment_rad)):
                return self._reject("angles", "%d beams from angle_min %.6f by %.6f end at %.6f, "
                                    "but angle_max is %s", n, angle_min_rad, angle_increment_rad,
                                    expected, angle_max_rad)
        pose = (pose_x_m, pose_y_m, pose_yaw_rad, sensor_x_m, sensor_y_m, sensor_yaw_rad)
        if not _all_finite(pose):
            return self._reject("pose", "non-finite pose or sensor offset %s", pose)
        cos_y, sin_y = math.cos(pose_yaw_rad), math.sin(pose_yaw_rad)
        sx = pose_x_m + cos_y * sensor_x_m - sin_y * sensor_y_m
        sy = pose_y_m + sin_y * sensor_x_m + cos_y * sensor_y_m
        if not self.geometry.contains_point(sx, sy):
            return self._reject("pose", "sensor at (%.3f, %.3f) is outside the map extent",
                                sx, sy)

        r = ranges.astype(np.float64)
        nan = np.isnan(r)
        neg = ~nan & (r < 0.0)
        below = ~nan & (r >= 0.0) & (r < range_min_m)
        no_return = ~nan & (r >= range_max_m)  # includes +inf
        hit = ~(nan | neg | below | no_return)
        n_nan, n_neg, n_below = int(nan.sum()), int(neg.sum()), int(below.sum())
        if n_nan or n_neg or n_below:
            c.beams_nan += n_nan
            c.beams_negative += n_neg
            c.beams_below_min += n_below
            self._warn("bad_beams", "scan has %d NaN, %d negative and %d below-range_min beams "
                       "(ignored)", n_nan, n_neg, n_below)

        trace = hit | no_return if self.max_range_policy == "clear" else hit
        angles = (pose_yaw_rad + sensor_yaw_rad + angle_min_rad
                  + np.arange(n, dtype=np.float64) * angle_increment_rad)[trace]
        cos_a, sin_a = np.cos(angles), np.sin(angles)
        is_hit = hit[trace]
        clear_len = np.where(is_hit, np.maximum(r[trace] - self.clear_short_m, 0.0),
                             range_max_m)
        mark_len = np.where(is_hit, r[trace] + self.hit_extension_m, 0.0)
        cx, cy, _ = clip_to_grid(self.geometry, sx, sy, sx + clear_len * cos_a,
                                 sy + clear_len * sin_a)
        mx, my, clipped = clip_to_grid(self.geometry, sx, sy, sx + mark_len * cos_a,
                                       sy + mark_len * sin_a)
        marks = is_hit & ~clipped
        clipped &= is_hit

        size = self.geometry.size
        miss_mask = np.zeros(size, dtype=bool)
        if np.any(is_hit):
            miss_mask[traverse(self.geometry, sx, sy, cx[is_hit], cy[is_hit])] = True
        if not np.all(is_hit):
            miss_mask |= self._no_return_misses(sx, sy, cx[~is_hit], cy[~is_hit])
        hit_mask = np.zeros(size, dtype=bool)
        hit_mask[end_cells(self.geometry, mx[marks], my[marks])] = True
        miss_mask &= ~hit_mask

        p = self.params
        flat = self._log_odds.reshape(-1)
        delta = np.where(hit_mask, np.int16(p.hit), np.where(miss_mask, np.int16(p.miss),
                                                              np.int16(0)))
        np.clip(flat + delta, p.clamp_min, p.clamp_max, out=flat, casting="unsafe")
        self._observed.reshape(-1)[hit_mask | miss_mask] = True

        n_hit = int(np.count_nonzero(marks))
        n_clipped = int(np.count_nonzero(clipped))
        n_max = int(np.count_nonzero(no_return))
        c.scans_integrated += 1
        c.beams_hit += n_hit
        c.beams_max_range += n_max
        c.beams_clipped += n_clipped
        return ScanResult(accepted=True, n_hit=n_hit, n_max_range=n_max,
                          n_ignored=n_nan + n_neg + n_below, n_clipped=n_clipped)
