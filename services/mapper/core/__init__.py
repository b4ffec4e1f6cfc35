"""Pure core of the mapper service: occupancy grid, unknown regions, travel times.

No bus, no clock, no global state. See ``mapper_core.MapperCore`` for the composition the node
uses; ``travel_time`` is also the library the planner calls on the /map it receives.
"""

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

__all__ = [
    "OCCUPIED_MIN", "GridGeometry", "LogOddsGrid", "LogOddsParams", "MapFormatError",
    "MapperConfig", "MapperCore", "OccupancyMap", "QueryCounters", "RegionParams",
    "RegionStats", "ScanCounters", "ScanResult", "TravelTimeField", "UnknownRegion",
    "find_unknown_regions", "free_space_iou", "from_ros_occupancy", "occupied_precision",
    "polygon_mask", "shortest_path", "traversable_mask", "travel_time_matrix",
]
