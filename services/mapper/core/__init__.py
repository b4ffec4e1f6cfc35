"""Pure core of the mapper service: occupancy grid, unknown regions, travel times.

No bus, no clock, no global state. See ``mapper_core.MapperCore`` for the composition the node
uses; ``travel_time`` is also the library the planner calls on the /map it receives.

The names below are imported on first use (PEP 562), so the planner, which needs
``grid_map``, ``room``, ``travel_time`` and ``visibility``, does not load the mapper's own
pipeline (log-odds grid, ray tracing, regions and OpenCV) with them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from services.lazy import lazy_exports

if TYPE_CHECKING:
    from .grid_map import (
        OCCUPIED_MIN,
        GridGeometry,
        MapFormatError,
        OccupancyMap,
        from_ros_occupancy,
    )
    from .mapper_core import MapperConfig, MapperCore
    from .metrics import free_space_iou, occupied_precision
    from .occupancy_grid import LogOddsGrid, LogOddsParams, ScanCounters, ScanResult
    from .regions import RegionParams, RegionStats, UnknownRegion, find_unknown_regions
    from .room import polygon_mask
    from .travel_time import (
        QueryCounters,
        TravelTimeField,
        shortest_path,
        travel_time_matrix,
        traversable_mask,
    )

# submodule -> the names it exports here
_MODULES: dict[str, tuple[str, ...]] = {
    "grid_map": ("OCCUPIED_MIN", "GridGeometry", "MapFormatError", "OccupancyMap",
                 "from_ros_occupancy"),
    "mapper_core": ("MapperConfig", "MapperCore"),
    "metrics": ("free_space_iou", "occupied_precision"),
    "occupancy_grid": ("LogOddsGrid", "LogOddsParams", "ScanCounters", "ScanResult"),
    "regions": ("RegionParams", "RegionStats", "UnknownRegion", "find_unknown_regions"),
    "room": ("polygon_mask",),
    "travel_time": ("QueryCounters", "TravelTimeField", "shortest_path", "travel_time_matrix",
                    "traversable_mask"),
}
_EXPORTS: dict[str, str] = {name: module for module, names in _MODULES.items()
                            for name in names}


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = [
    "OCCUPIED_MIN", "GridGeometry", "LogOddsGrid", "LogOddsParams", "MapFormatError",
    "MapperConfig", "MapperCore", "OccupancyMap", "QueryCounters", "RegionParams",
    "RegionStats", "ScanCounters", "ScanResult", "TravelTimeField", "UnknownRegion",
    "find_unknown_regions", "free_space_iou", "from_ros_occupancy", "occupied_precision",
    "polygon_mask", "shortest_path", "traversable_mask", "travel_time_matrix",
]
