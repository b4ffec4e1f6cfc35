"""What the planner knows, built only from received topics (so replays decide identically).

The latest ``/map`` gives travel times (the mapper's travel-time function on that grid), the
latest ``/mapper/regions`` the unknown regions, the latest ``/perception/candidates`` the
candidates and their orientation beliefs (P_recog from perception's appearance model).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.bus import stamps
from services.mapper.core.grid_map import from_ros_occupancy
from services.mapper.core.travel_time import TravelTimeField
from services.perception.core.appearance import AppearanceModel
from services.perception.core.recognition import p_recog_by_bin
from services.planner.core import Candidate, ClassPrior, PlannerState, Region

log = logging.getLogger(__name__)

CANDIDATE_STATE = 0  # eis_msgs/Candidate.CANDIDATE
VERIFIED_STATE = 1


@dataclass
class WorldModel:
    """The newest map, regions and candidates, and what they acknowledge."""

    robot_radius_m: float
    camera_height_m: float
    classes: dict[str, ClassPrior]
    model: AppearanceModel
    grid: Any = None
    regions: Any = None
    candidates: Any = None
    _field: TravelTimeField | None = field(default=None, repr=False)

    def update(self, topic_name: str, msg: Any) -> None:
        """Keep the newest message of each input topic."""
        if topic_name == "/map":
            self.grid, self._field = msg, None
        elif topic_name == "/mapper/regions":
            self.regions = msg
        elif topic_name == "/perception/candidates":
            self.candidates = msg

    def consistent(self, upto_ns: int) -> bool:
        """Map, regions and candidates have processed every observation up to ``upto_ns``."""
        if self.grid is None or self.regions is None or self.candidates is None:
            return False
        return (
            stamps.to_ns(self.grid.info.map_load_time) >= upto_ns
            and stamps.to_ns(self.regions.last_scan_stamp) >= upto_ns
            and stamps.to_ns(self.candidates.last_image_stamp) >= upto_ns
        )

    def field(self) -> TravelTimeField:
        """The travel-time graph on the newest map (built once per map)."""
        if self._field is None:
            info = self.grid.info
            occ = from_ros_occupancy(
                np.asarray(self.grid.data), int(info.width), int(info.height),
                float(info.resolution), float(info.origin.position.x),
                float(info.origin.position.y),
            )
            self._field = TravelTimeField(occ, self.robot_radius_m)
        return self._field

    def travel_time_fn(self, v_robot_m_s: float, scale: float = 1.0
                       ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """``(N,2), (M,2) -> (N,M)`` seconds on the newest map, times ``scale`` (margin)."""
        tt_field = self.field()

        def fn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return tt_field.travel_time_matrix(a, b, v_robot_m_s) * scale

        return fn

    def path(self, a_xy: tuple[float, float], b_xy: tuple[float, float]) -> np.ndarray | None:
        """Waypoints of the shortest path on the newest map (None if unreachable)."""
        return self.field().shortest_path(np.asarray(a_xy), np.asarray(b_xy))

    def open_candidates(self, excluded: set[str]) -> list[Any]:
        """Candidate messages still to verify (not verified, rejected or given up)."""
        if self.candidates is None:
            return []
        return [c for c in self.candidates.candidates
                if c.state == CANDIDATE_STATE and c.id not in excluded
                and c.class_name in self.classes]

    def p_recog_fn(self) -> Callable[[np.ndarray, np.ndarray, str], np.ndarray]:
        """P_recog per orientation bin from perception's appearance model."""
        heights = {(round(c.position.x, 3), round(c.position.y, 3)): float(c.position.z)
                   for c in (self.candidates.candidates if self.candidates else [])}

        def fn(viewpoints: np.ndarray, object_xy: np.ndarray, object_class: str) -> np.ndarray:
            key = (round(float(object_xy[0]), 3), round(float(object_xy[1]), 3))
            z = heights.get(key, 0.9)
            return p_recog_by_bin(np.asarray(viewpoints, float), np.asarray(object_xy, float),
                                  object_class, self.camera_height_m, z, self.model)

        return fn

    def state(self, robot_xy: tuple[float, float], goal_xy: tuple[float, float],
              elapsed_s: float, excluded: set[str]) -> PlannerState:
        """The planner core's state from the newest messages."""
        cands = tuple(
            Candidate(c.id, c.class_name, (float(c.position.x), float(c.position.y)),
                      tuple(float(b) for b in c.orientation_belief)
                      if float(np.sum(c.orientation_belief)) > 0 else None)
            for c in self.open_candidates(excluded)
        )
        regions = tuple(
            Region(f"R{r.id}", float(r.area_m2),
                   tuple((float(p.x), float(p.y)) for p in r.entry_points))
            for r in (self.regions.regions if self.regions else [])
            if f"R{r.id}" not in excluded and r.entry_points
        )
        area = float(self.regions.unknown_area_m2) if self.regions else 0.0
        return PlannerState(robot_xy, goal_xy, elapsed_s, cands, regions,
                            area if area > 0 else None, dict(self.classes))

    def region_centroid(self, region_id: str) -> tuple[float, float] | None:
        for r in self.regions.regions if self.regions else []:
            if f"R{r.id}" == region_id:
                return (float(r.centroid.x), float(r.centroid.y))
        return None

    def candidate(self, cid: str) -> Any | None:
        for c in self.candidates.candidates if self.candidates else []:
            if c.id == cid:
                return c
        return None


def bearing(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Heading from a to b."""
    return math.atan2(b[1] - a[1], b[0] - a[0])
