"""What the planner knows, built only from received topics (so replays decide identically).

The latest ``/map`` gives travel times (the mapper's travel-time function on that grid), the
latest ``/mapper/regions`` the unknown regions, the latest ``/perception/candidates`` the
candidates and their orientation beliefs (P_recog from perception's appearance model).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.bus import stamps
from services.mapper.core.grid_map import OCCUPIED_MIN, OccupancyMap, from_ros_occupancy
from services.mapper.core.room import polygon_mask
from services.mapper.core.travel_time import TravelTimeField
from services.mapper.core.visibility import blocking_mask, line_of_sight
from services.perception.core.appearance import AppearanceModel
from services.perception.core.recognition import p_recog_by_bin
from services.planner.core import Candidate, ClassPrior, PlannerState, Region
from services.planner.core.recognition import same_view_mask
from services.planner.core.unlooked import UnlookedRegion, looked_mask, unlooked_regions

log = logging.getLogger(__name__)

CANDIDATE_STATE = 0  # eis_msgs/Candidate.CANDIDATE
VERIFIED_STATE = 1


def evidence_factor(p_real: float, p_real_prior: float) -> float:
    """min(1, P(real | scores) / P(real)): how much perception's evidence lowered the
    chance that a candidate is its object (``Candidate.value_factor``); a message without
    a usable prior (0, not finite) gives 1, the paper's full value."""
    if not (math.isfinite(p_real) and math.isfinite(p_real_prior) and 0.0 < p_real_prior <= 1.0):
        return 1.0
    return min(max(p_real, 0.0) / p_real_prior, 1.0)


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
    unknown_clearance_m: float = 0.0  # walked paths keep this far from unknown cells
    # unlooked regions (services.planner.core.unlooked): off = the paper's LRF regions only
    look_rings_m: tuple[float, ...] = ()  # ring radii of their entry points; () = off
    room_outline_m: tuple[tuple[float, float], ...] = ()  # the room prior; () = unknown
    refuse_radius_m: float = 0.2  # robot_io refuses paths closer than this to obstacles
    refused_m: list[tuple[tuple[float, float], ...]] = field(default_factory=list)
    _unlooked: tuple[list[UnlookedRegion], float] | None = field(default=None, repr=False)
    _field: TravelTimeField | None = field(default=None, repr=False)
    _safe_field: TravelTimeField | None = field(default=None, repr=False)
    _blocking: np.ndarray | None = field(default=None, repr=False)

    def update(self, topic_name: str, msg: Any) -> None:
        """Keep the newest message of each input topic."""
        if topic_name == "/map":
            self.grid, self._field, self._safe_field, self._blocking = msg, None, None, None
            self._unlooked = None
        elif topic_name == "/mapper/regions":
            self.regions = msg
        elif topic_name == "/perception/candidates":
            self.candidates, self._unlooked = msg, None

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
            occ = self._occupancy()
            self._field = TravelTimeField(occ, self.robot_radius_m,
                                          blocked=self._refused_mask(occ))
        return self._field

    def _occupancy(self) -> OccupancyMap:
        """The newest map, with every cell outside the room prior's outline occupied.

        The robot's mission area is the room (a simulated robot refuses any pose outside
        it): the LRF sees free floor through the doorway, and a path that cuts through the
        door gap would be refused, so outside the outline counts as a wall for paths, sight
        lines and inflation. Unknown room (no outline): the map as it is."""
        info = self.grid.info
        occ = from_ros_occupancy(
            np.asarray(self.grid.data), int(info.width), int(info.height),
            float(info.resolution), float(info.origin.position.x),
            float(info.origin.position.y),
        )
        if len(self.room_outline_m) < 3:
            return occ
        outside = ~polygon_mask(occ.geometry, self.room_outline_m)
        if not np.any(outside & (occ.data < OCCUPIED_MIN)):
            return occ
        data = np.where(outside, np.int8(100), occ.data).astype(np.int8)
        return OccupancyMap(occ.geometry, data)

    def safe_field(self) -> TravelTimeField:
        """Like :meth:`field`, also keeping ``unknown_clearance_m`` from unknown cells (a
        wall the LRF has not seen yet may stand there); targets on the frontier snap to the
        nearest such cell (within the clearance plus a cell)."""
        if self._safe_field is None:
            occ = self.field().map
            self._safe_field = TravelTimeField(
                occ, self.robot_radius_m, unknown_clearance_m=self.unknown_clearance_m,
                snap_tolerance_m=self.unknown_clearance_m + 2 * occ.resolution_m,
                blocked=self._refused_mask(occ))
        return self._safe_field

    def _footprint_diagonal_m(self) -> float:
        """Largest horizontal diagonal of any class's box (0.4 m boxes if none modelled)."""
        sizes = [np.asarray(self.model.size_m(c))[:2] for c in self.classes
                 if c in self.model.classes]
        return max((float(np.hypot(*s)) for s in sizes), default=float(np.hypot(0.4, 0.4)))

    def line_of_sight_fn(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """``(K,2) viewpoints, (2,) object -> bool (K,)`` on the newest map.

        The object's own cells (within half its diagonal plus a cell) are not tested, and
        obstacles no longer than an object's diagonal plus 0.1 m (boxes, table legs) do not
        block: they stand below the camera's ray (see services.mapper.core.visibility)."""
        occ = self.field().map
        blocking = self._blocking_mask()
        ignore_m = 0.5 * self._footprint_diagonal_m() + occ.resolution_m

        def fn(viewpoints: np.ndarray, object_xy: np.ndarray) -> np.ndarray:
            return line_of_sight(occ, blocking, viewpoints, object_xy, ignore_m)

        return fn

    def _blocking_mask(self) -> np.ndarray:
        """Obstacles longer than an object's diagonal plus 0.1 m (walls, not boxes or legs),
        built once per map."""
        if self._blocking is None:
            self._blocking = blocking_mask(self.field().map, self._footprint_diagonal_m() + 0.1)
        return self._blocking

    def centre_in_view(self, entries: Sequence[Sequence[float]],
                       centre: Sequence[float] | None) -> tuple[bool, ...]:
        """Per entry point: is the straight line to a region's centre free of walls?
        Unknown cells do not block it: they are what observing the region is to map."""
        if self.grid is None or centre is None or not len(entries):
            return ()
        seen = line_of_sight(self.field().map, self._blocking_mask(),
                             np.asarray(entries, dtype=float).reshape(-1, 2),
                             np.asarray(centre, dtype=float).reshape(2), 0.0, math.inf)
        return tuple(bool(v) for v in seen)

    def travel_time_fn(self, v_robot_m_s: float, scale: float = 1.0
                       ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """``(N,2), (M,2) -> (N,M)`` seconds on the newest map, times ``scale`` (margin)."""
        tt_field = self.field()

        def fn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return tt_field.travel_time_matrix(a, b, v_robot_m_s) * scale

        return fn

    def escape_xy(self, xy: tuple[float, float]) -> tuple[float, float] | None:
        """Where a robot that stands closer to an obstacle than the planner's radius (the
        map filled in around it, e.g. a box seen only on arrival) steps first: the nearest
        traversable cell within the radius plus a cell. None if it needs no step (or none
        is that close)."""
        fld = self.field()
        if fld.nodes_of(np.asarray([xy], dtype=float))[0] >= 0:
            return None
        near = fld.nearest_traversable_m(xy)
        if near is None or near[1] > self.robot_radius_m + fld.geometry.resolution_m:
            return None
        return (float(near[0][0]), float(near[0][1]))

    def walk_path(self, a_xy: tuple[float, float], b_xy: tuple[float, float]
                  ) -> np.ndarray | None:
        """The waypoints the robot is sent along from a to b (not including a; None if
        unreachable): the shortest path keeping clear of unknown space if there is one,
        else the shortest path; collinear grid points dropped, then pulled straight. From
        a point inside the inflated map the robot first steps to :meth:`escape_xy`."""
        escape = self.escape_xy(a_xy)
        if escape is not None:
            rest = self.walk_path(escape, b_xy)
            return None if rest is None else np.vstack([np.asarray([escape]), rest])
        fields = [self.safe_field(), self.field()] if self.unknown_clearance_m > 0 \
            else [self.field()]
        for fld in fields:
            path = fld.shortest_path(np.asarray(a_xy), np.asarray(b_xy))
            if path is None or len(path) == 0:
                continue
            path = simplify_path(np.asarray(path, float))
            if len(path):
                return self.pull_straight(a_xy, path, fld)
        return None

    def refuse(self, a_xy: tuple[float, float], b_xy: tuple[float, float],
               robot_xy: tuple[float, float]) -> None:
        """The robot refused to walk from a to b: an obstacle the map does not show (whole)
        stands within its refuse radius of that segment (a table top between the legs the
        LRF sees, a box side it has not scanned). No path or viewpoint uses the cells within
        ``refuse_radius_m`` of it for the rest of the mission, except around where the robot
        stands (within that radius plus a cell: it must be able to leave)."""
        self.refused_m.append(((float(a_xy[0]), float(a_xy[1])),
                               (float(b_xy[0]), float(b_xy[1])),
                               (float(robot_xy[0]), float(robot_xy[1]))))
        self._field = self._safe_field = self._unlooked = None  # sight lines are unchanged

    def _refused_mask(self, occ: OccupancyMap) -> np.ndarray | None:
        """Cells within ``refuse_radius_m`` of a refused segment (None if there is none)."""
        if not self.refused_m:
            return None
        geo = occ.geometry
        xs, ys = geo.centre_grids()
        pts = np.stack([xs, ys], axis=-1)
        mask = np.zeros(geo.shape, dtype=bool)
        keep_m = self.refuse_radius_m + geo.resolution_m  # the robot can leave any way
        for a, b, robot in self.refused_m:
            a_, b_ = np.asarray(a), np.asarray(b)
            ab = b_ - a_
            t = np.clip(((pts - a_) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
            d = np.linalg.norm(pts - (a_ + t[..., None] * ab), axis=-1)
            near = d <= self.refuse_radius_m
            near &= np.linalg.norm(pts - np.asarray(robot), axis=-1) > keep_m
            mask |= near
        return mask

    def pull_straight(self, start_xy: tuple[float, float], path: np.ndarray,
                      fld: TravelTimeField | None = None) -> np.ndarray:
        """``path`` pulled taut on the traversable cells of ``fld`` (default :meth:`field`):
        see :func:`pull_taut`. Every turn is a turn in place for the humanoid, so the fewer
        and the smaller, the sooner it arrives."""
        fld = fld or self.field()
        return pull_taut(start_xy, path, fld.traversable, fld.geometry)

    def open_candidates(self, excluded: set[str]) -> list[Any]:
        """Candidate messages still to verify (not verified, rejected or given up)."""
        if self.candidates is None:
            return []
        return [c for c in self.candidates.candidates
                if c.state == CANDIDATE_STATE and c.id not in excluded
                and c.class_name in self.classes]

    def p_recog_fn(self, failed_views: dict[str, list[tuple[float, float]]] | None = None
                   ) -> Callable[[np.ndarray, np.ndarray, str], np.ndarray]:
        """P_recog per orientation bin from perception's appearance model.

        ``failed_views``: candidate id -> robot positions it was verified from without
        success; a viewpoint that would take the same image again
        (services.planner.core.recognition.same_view_mask) gets P = 0 for that candidate."""
        cands = self.candidates.candidates if self.candidates else []
        heights = {(round(c.position.x, 3), round(c.position.y, 3)): float(c.position.z)
                   for c in cands}
        views = {(round(c.position.x, 3), round(c.position.y, 3)): failed_views[c.id]
                 for c in cands if failed_views and failed_views.get(c.id)}

        def fn(viewpoints: np.ndarray, object_xy: np.ndarray, object_class: str) -> np.ndarray:
            key = (round(float(object_xy[0]), 3), round(float(object_xy[1]), 3))
            z = heights.get(key, 0.9)
            vp, xy = np.asarray(viewpoints, float), np.asarray(object_xy, float)
            p = p_recog_by_bin(vp, xy, object_class, self.camera_height_m, z, self.model)
            if key in views:
                p = np.where(self._same_view(vp, xy, views[key])[:, None], 0.0, p)
            return p

        return fn

    def _same_view(self, vp: np.ndarray, xy: np.ndarray,
                   views: list[tuple[float, float]]) -> np.ndarray:
        """Viewpoints that repeat a failed view, where they are or where the robot would
        stand for them (a viewpoint off the traversable cells is snapped to the nearest one,
        on the fields paths are planned on)."""
        same = same_view_mask(vp, xy, views)
        for fld in (self.field(), self.safe_field()) if self.grid is not None else ():
            nodes = fld.nodes_of(vp)
            at = np.where((nodes >= 0)[:, None], fld.node_positions_m(nodes), vp)
            same |= same_view_mask(at, xy, views)
        return same

    def _smallest_side_m(self) -> float:
        """The smallest horizontal side of any class's box: what an unlooked place must hold."""
        sides = [float(np.min(np.asarray(self.model.size_m(c))[:2])) for c in self.classes
                 if c in self.model.classes]
        return min(sides, default=0.35)

    def unlooked(self) -> tuple[list[UnlookedRegion], float]:
        """Unlooked regions on the newest map and coverage, and the whole unlooked area."""
        if not self.look_rings_m or self.grid is None or self.candidates is None:
            return [], 0.0
        if self._unlooked is None:
            cov = self.candidates.coverage
            occ = self.field().map
            looked = looked_mask(
                occ, (float(cov.info.origin.position.x), float(cov.info.origin.position.y)),
                float(cov.info.resolution), int(cov.info.width), int(cov.info.height),
                np.asarray(cov.data))
            fld, sight = self.field(), self.line_of_sight_fn()
            room = polygon_mask(occ.geometry, self.room_outline_m) \
                if len(self.room_outline_m) >= 3 else None
            self._unlooked = unlooked_regions(
                occ, looked, self._smallest_side_m(), self.look_rings_m,
                lambda pts: fld.nodes_of(pts) >= 0, sight, room)
        return self._unlooked

    def state(self, robot_xy: tuple[float, float], goal_xy: tuple[float, float],
              elapsed_s: float, excluded: set[str]) -> PlannerState:
        """The planner core's state from the newest messages."""
        cands = tuple(
            Candidate(c.id, c.class_name, (float(c.position.x), float(c.position.y)),
                      tuple(float(b) for b in c.orientation_belief)
                      if float(np.sum(c.orientation_belief)) > 0 else None,
                      evidence_factor(float(c.p_real), float(c.p_real_prior)))
            for c in self.open_candidates(excluded)
        )
        regions = []
        for r in self.regions.regions if self.regions else []:
            if f"R{r.id}" in excluded or not r.entry_points:
                continue
            entries = tuple((float(p.x), float(p.y)) for p in r.entry_points)
            centre = (float(r.centroid.x), float(r.centroid.y))
            regions.append(Region(f"R{r.id}", float(r.area_m2), entries,
                                  entry_in_view=self.centre_in_view(entries, centre)))
        looks, unlooked_m2 = self.unlooked()
        regions += [Region(u.id, u.area_m2, u.entry_points_m, map_value=False,
                           entry_in_view=self.centre_in_view(u.entry_points_m, u.centroid_m))
                    for u in looks if u.id not in excluded]
        area = float(self.regions.unknown_area_m2) if self.regions else 0.0
        return PlannerState(robot_xy, goal_xy, elapsed_s, cands, tuple(regions),
                            area if area > 0 else None, dict(self.classes),
                            self.found_by_class(), unlooked_m2)

    def found_by_class(self) -> dict[str, int]:
        """Objects found per class: candidates and verified ones, given up or not (a rejected
        candidate is not the object, so the object may still be in an unknown region)."""
        found: dict[str, int] = {name: 0 for name in self.classes}
        for c in self.candidates.candidates if self.candidates else []:
            if c.class_name in found and c.state in (CANDIDATE_STATE, VERIFIED_STATE):
                found[c.class_name] += 1
        return found

    def region_centroid(self, region_id: str) -> tuple[float, float] | None:
        for u in self.unlooked()[0]:
            if u.id == region_id:
                return u.centroid_m
        for r in self.regions.regions if self.regions else []:
            if f"R{r.id}" == region_id:
                return (float(r.centroid.x), float(r.centroid.y))
        return None

    def candidate(self, cid: str) -> Any | None:
        for c in self.candidates.candidates if self.candidates else []:
            if c.id == cid:
                return c
        return None


def simplify_path(path: np.ndarray, tol_m: float = 0.02) -> np.ndarray:
    """Drop the start cell and collinear grid waypoints (keep turns and the goal)."""
    if len(path) <= 2:
        return path[1:] if len(path) == 2 else path
    keep = [0]
    for i in range(1, len(path) - 1):
        a, b, c = path[keep[-1]], path[i], path[i + 1]
        ab, ac = b - a, c - a
        cross = abs(ab[0] * ac[1] - ab[1] * ac[0]) / max(np.linalg.norm(ac), 1e-9)
        if cross > tol_m:
            keep.append(i)
    keep.append(len(path) - 1)
    return path[keep[1:]]


def pull_taut(start_xy: Sequence[float], path: np.ndarray, traversable: np.ndarray,
              geometry: Any) -> np.ndarray:
    """Waypoints from ``start_xy`` along ``path`` (corner points, start excluded) with as few
    turns as the cells allow: from each kept point, the next is the farthest point of the
    path, taken every cell along its segments (not only at its corners), whose straight
    segment stays on ``traversable`` cells (sampled every quarter cell). The first samples
    near the start may be off them (the robot may stand where the grid snapped it from). A
    last segment shorter than a cell's diagonal is dropped: the path's end is only known to
    a cell, and reaching it would cost two turns in place for a few centimetres."""
    res_m = float(geometry.resolution_m)
    start = np.asarray(start_xy, dtype=float).reshape(2)
    corners = np.asarray(path, dtype=float).reshape(-1, 2)
    if not len(corners):
        return corners
    dense = _densify(np.vstack([start[None, :], corners]), res_m)[1:]
    out, anchor, i = [], start, 0
    while i < len(dense):
        ok = _clear_from(anchor, dense[i:], traversable, geometry, 0.25 * res_m,
                         1.5 * res_m if not out else 0.0)
        j = i + (int(np.flatnonzero(ok)[-1]) if ok.any() else 0)
        out.append(dense[j])
        anchor, i = dense[j], j + 1
    pts = np.asarray(out)
    if len(pts) >= 2 and math.dist(pts[-1], pts[-2]) < math.sqrt(2.0) * res_m:
        pts = pts[:-1]
    return pts


def _seg_counts(pts: np.ndarray, step_m: float) -> np.ndarray:
    """Samples per segment of a polyline when it is taken every ``step_m``."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    return np.maximum(np.ceil(seg / step_m).astype(int), 1)


def _densify(pts: np.ndarray, step_m: float) -> np.ndarray:
    """The polyline ``pts`` taken at most ``step_m`` apart, its vertices included."""
    counts = _seg_counts(pts, step_m)
    out = [pts[:1]]
    for a, b, n in zip(pts[:-1], pts[1:], counts, strict=True):
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a[None, :] + (b - a)[None, :] * t)
    return np.vstack(out)


COARSE_SAMPLE_STRIDE = 16
""":func:`_clear_from` first tests every this many of a segment's samples (the same points):
a segment that fails there fails, so most segments of a path around an obstacle are
rejected on a sixteenth of their samples and only the rest are tested on all of them."""


def _clear_from(a: np.ndarray, targets: np.ndarray, traversable: np.ndarray, geometry: Any,
                step_m: float, skip_m: float) -> np.ndarray:
    """Bool (K,): is the straight segment from ``a`` to each target on traversable cells
    (samples within ``skip_m`` of ``a`` not tested)? Each segment is sampled at the same
    ``n + 1`` fractions of its length, ``step_m`` apart on the longest; the verdicts are
    those of testing every sample, found testing every ``COARSE_SAMPLE_STRIDE``-th first."""
    d = np.linalg.norm(targets - a[None, :], axis=1)
    n = max(int(np.ceil(d.max() / step_m)), 1) if len(d) else 1
    t = np.linspace(0.0, 1.0, n + 1)
    ok = _samples_clear(a, targets, d, t[::COARSE_SAMPLE_STRIDE], traversable, geometry,
                        skip_m)
    if ok.any():
        ok[ok] = _samples_clear(a, targets[ok], d[ok], t, traversable, geometry, skip_m)
    return ok


def _samples_clear(a: np.ndarray, targets: np.ndarray, d: np.ndarray, t: np.ndarray,
                   traversable: np.ndarray, geometry: Any, skip_m: float) -> np.ndarray:
    """Bool (K,): every sample ``a + (target - a) * t`` on a traversable cell, or within
    ``skip_m`` of ``a``."""
    pts = a[None, None, :] + (targets - a[None, :])[:, None, :] * t[None, :, None]
    ix, iy, inside = geometry.world_to_cell(pts.reshape(-1, 2))
    good = inside.copy()
    good[inside] = traversable[iy[inside], ix[inside]]
    good = good.reshape(len(targets), t.size)
    good |= (d[:, None] * t[None, :]) <= skip_m
    return good.all(axis=1)


def bearing(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Heading from a to b."""
    return math.atan2(b[1] - a[1], b[0] - a[0])
