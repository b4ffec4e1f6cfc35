"""The mapper's pure core: scans in, /map and /mapper/regions out (no bus, no clock).

A thin composition of :class:`LogOddsGrid` (map), :func:`find_unknown_regions` (regions) and
:class:`TravelTimeField` (reachability), with the results cached per map version so the node can
publish them at any rate without recomputation.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .diagnostics import WarnOnce
from .grid_map import GridGeometry, OccupancyMap
from .occupancy_grid import LogOddsGrid, LogOddsParams, MaxRangePolicy, ScanResult
from .regions import RegionParams, RegionStats, UnknownRegion, find_unknown_regions
from .room import as_polygon, polygon_mask
from .travel_time import TravelTimeField


@dataclass(frozen=True)
class MapperConfig:
    """Everything the mapper core needs besides the room polygon."""

    resolution_m: float = 0.05
    margin_m: float = 0.5
    log_odds: LogOddsParams = field(default_factory=LogOddsParams)
    max_range_policy: MaxRangePolicy = "clear"
    hit_extension_m: float | None = None  # None: half a cell
    sensor_x_m: float = 0.0  # LRF position in the robot frame
    sensor_y_m: float = 0.0
    sensor_yaw_rad: float = 0.0
    robot_radius_m: float = 0.3
    regions: RegionParams = field(default_factory=RegionParams)


class MapperCore:
    """Occupancy mapping + unknown regions over the room given as prior knowledge."""

    def __init__(self, room_polygon_m: Sequence[Sequence[float]] | np.ndarray,
                 config: MapperConfig | None = None) -> None:
        self.config = config or MapperConfig()
        self.room_polygon_m = as_polygon(room_polygon_m)
        geometry = GridGeometry.from_polygon(self.room_polygon_m, self.config.resolution_m,
                                             self.config.margin_m)
        self.grid = LogOddsGrid(geometry, self.config.log_odds,
                                hit_extension_m=self.config.hit_extension_m,
                                max_range_policy=self.config.max_range_policy)
        self.room_mask = polygon_mask(geometry, self.room_polygon_m)
        self.room_mask.setflags(write=False)
        self.version = 0  # number of accepted scans
        self._map_cache: tuple[int, OccupancyMap] | None = None
        self._field_cache: tuple[int, TravelTimeField] | None = None
        self._warn = WarnOnce(logging.getLogger(__name__))

    @property
    def geometry(self) -> GridGeometry:
        return self.grid.geometry

    def integrate_scan(self, pose_x_m: float, pose_y_m: float, pose_yaw_rad: float,
                       ranges_m: np.ndarray | Sequence[float], angle_min_rad: float,
                       angle_increment_rad: float, range_min_m: float, range_max_m: float,
                       angle_max_rad: float | None = None) -> ScanResult:
        """Integrate a LaserScan taken at the robot pose (sensor offset from the config)."""
        c = self.config
        result = self.grid.integrate_scan(
            pose_x_m, pose_y_m, pose_yaw_rad, ranges_m, angle_min_rad, angle_increment_rad,
            range_min_m, range_max_m, angle_max_rad=angle_max_rad, sensor_x_m=c.sensor_x_m,
            sensor_y_m=c.sensor_y_m, sensor_yaw_rad=c.sensor_yaw_rad)
        if result.accepted:
            self.version += 1
        return result

    def occupancy_map(self) -> OccupancyMap:
        """The current map (what /map carries)."""
        if self._map_cache is None or self._map_cache[0] != self.version:
            self._map_cache = (self.version, self.grid.to_map())
        return self._map_cache[1]

    def travel_time_field(self) -> TravelTimeField:
        """Travel-time graph of the current map for the configured robot radius."""
        if self._field_cache is None or self._field_cache[0] != self.version:
            self._field_cache = (self.version, TravelTimeField(
                self.occupancy_map(), self.config.robot_radius_m,
                occupied_min=self.config.regions.occupied_min))
        return self._field_cache[1]

    def unknown_regions(self, robot_xy_m: Sequence[float]
                        ) -> tuple[list[UnknownRegion], RegionStats]:
        """Unknown regions reachable from the robot (see :mod:`.regions`)."""
        return find_unknown_regions(self.occupancy_map(), None, robot_xy_m,
                                    robot_radius_m=self.config.robot_radius_m,
                                    params=self.config.regions, field=self.travel_time_field(),
                                    room_mask=self.room_mask, warn=self._warn)

    def counters(self) -> dict[str, int]:
        """Scan counters for the node to publish."""
        return self.grid.counters.as_dict()
