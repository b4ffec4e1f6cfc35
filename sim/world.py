"""A Scenario built in its own PyBullet DIRECT client, plus its ground truth.

:class:`World` owns one physics client (explicit ``physicsClientId`` on every call) and the
bodies of the room: floor, outline walls with the door gap, partitions, furniture, and the
target objects and distractors as textured boxes with a different texture on every face
(a 24-vertex ``GEOM_MESH`` with UVs into a 3x2 atlas from :mod:`sim.textures`, a ``GEOM_BOX``
collision shape, ``loadTexture`` + ``changeVisualShape(rgbaColor=white)``).

Furniture of kind ``"table"`` is a top slab on four legs (:func:`table_parts`, one body with a
compound collision and visual shape), so the LRF plane at 0.3 m passes between the legs; every
other kind is a solid box. The obstacle list mirrors the solids: a table contributes its top
(the full footprint, ``z`` from ``height - TABLE_TOP_THICKNESS_M`` to ``height``, named
``furniture[k]``) and its legs (``furniture[k].leg<i>``, ``z`` from 0 to the underside of the
top). :meth:`World.obstacles_at` and the ground truth at the LRF height therefore show the
legs only, while the robot's path checks (every obstacle below the robot's height) still keep
its body out of the table's whole footprint.

Collision groups: every world body is in the default groups (1 dynamic / 2 static); the robot
puts itself in :data:`ROBOT_COLLISION_GROUP` and sensors cast rays with
:data:`SENSOR_RAY_MASK`, so the robot's own body is never hit.

Ground truth: :meth:`World.ground_truth_occupancy` (grid conventions in
:class:`OccupancyGrid`), :meth:`World.object_poses`, :attr:`World.room_polygon_m`.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from services.mission.load import class_faces
from sim import geometry as geo
from sim.scenario import Scenario
from sim.textures import class_colour, face_textures, texture_atlas

_LOG = logging.getLogger(__name__)

ROBOT_COLLISION_GROUP = 0x8
"""Collision group of the robot's links (sensors' rays do not see it)."""

SENSOR_RAY_MASK = 0x7
"""Collision mask for sensor rays: static (2) and dynamic (1) world bodies, not the robot."""

WALL_RGBA = (0.86, 0.86, 0.84, 1.0)
PARTITION_RGBA = (0.78, 0.78, 0.76, 1.0)
FLOOR_RGBA = (0.55, 0.55, 0.56, 1.0)
FURNITURE_RGBA = (0.62, 0.60, 0.58, 1.0)
"""Neutral, low-saturation colours: nothing but the objects passes the S>=60 colour mask."""

TABLE_TOP_THICKNESS_M = 0.04
TABLE_LEG_SIDE_M = 0.05
TABLE_LEG_INSET_M = 0.03
"""Table model: a top slab this thick at the top of ``size_m[2]``, on four square legs of this
side whose outer faces are inset this much from the table's edges."""

OCC_FREE, OCC_OCCUPIED, OCC_OUTSIDE = 0, 100, -1
"""Cell values of the ground-truth grid (ROS OccupancyGrid-like)."""


@dataclass(frozen=True)
class OccupancyGrid:
    """A ground-truth grid at one height.

    ``data[i, j]`` is the cell whose centre is ``origin_m + ((j + 0.5) * res, (i + 0.5) * res)``
    (row i along +y, column j along +x, ROS OccupancyGrid order): ``OCC_FREE`` (0) inside the
    room and free, ``OCC_OCCUPIED`` (100) where a wall, piece of furniture (for a table: a leg
    or the top) or box cutting the plane at ``height_m`` overlaps the cell, ``OCC_OUTSIDE``
    (-1) where the cell centre is outside the room outline (also the door gap and outline
    walls). The grid covers the outline's bounding box grown by one wall thickness;
    ``origin_m`` is its lower-left corner.
    """

    data: np.ndarray
    origin_m: tuple[float, float]
    resolution_m: float
    height_m: float

    def cell_of(self, xy_m: tuple[float, float]) -> tuple[int, int]:
        """(row, col) of the cell containing a map point (may be out of bounds)."""
        j = int(np.floor((xy_m[0] - self.origin_m[0]) / self.resolution_m))
        i = int(np.floor((xy_m[1] - self.origin_m[1]) / self.resolution_m))
        return i, j

    def values_at(self, xs_m: np.ndarray, ys_m: np.ndarray) -> np.ndarray:
        """Cell values at map points (``OCC_OUTSIDE`` off the grid): resamples the truth
        onto another grid given that grid's cell centres."""
        j = np.floor((np.asarray(xs_m) - self.origin_m[0]) / self.resolution_m + 1e-6)
        i = np.floor((np.asarray(ys_m) - self.origin_m[1]) / self.resolution_m + 1e-6)
        i, j = i.astype(int), j.astype(int)
        ok = (i >= 0) & (i < self.data.shape[0]) & (j >= 0) & (j < self.data.shape[1])
        vals = np.full(np.shape(xs_m), OCC_OUTSIDE, dtype=np.int16)
        vals[ok] = self.data[i[ok], j[ok]]
        return vals

    def centres_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Arrays (X, Y) of cell-centre coordinates, each shaped like ``data``."""
        rows, cols = self.data.shape
        xs = self.origin_m[0] + (np.arange(cols) + 0.5) * self.resolution_m
        ys = self.origin_m[1] + (np.arange(rows) + 0.5) * self.resolution_m
        return np.meshgrid(xs, ys)


@dataclass(frozen=True)
class ObjectPose:
    """Ground truth of one box: centre position (x, y, z), yaw, size, body id."""

    id: str
    class_name: str
    is_target: bool
    texture_seed: int | None
    center_m: tuple[float, float, float]
    yaw_rad: float
    size_m: tuple[float, float, float]
    body_id: int


@dataclass(frozen=True)
class Obstacle:
    """A box obstacle's footprint and vertical extent (for ground truth and path checks).

    A table gives five: its top ``furniture[k]`` (the whole footprint, high up) and its legs
    ``furniture[k].leg0..3`` (from the floor to the top's underside).
    """

    name: str
    corners_m: np.ndarray  # (4, 2) CCW footprint
    z_min_m: float
    z_max_m: float


# Face frames: (outward normal, image-right axis, image-down axis), face order +x,-x,+y,-y,+z,-z.
_FACE_AXES = (
    ((1, 0, 0), (0, 1, 0), (0, 0, -1)),
    ((-1, 0, 0), (0, -1, 0), (0, 0, -1)),
    ((0, 1, 0), (-1, 0, 0), (0, 0, -1)),
    ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
    ((0, 0, 1), (1, 0, 0), (0, -1, 0)),
    ((0, 0, -1), (-1, 0, 0), (0, -1, 0)),
)


def box_mesh(size_m: tuple[float, float, float], atlas_px: tuple[int, int], face_px: int) -> dict:
    """Vertices, indices, UVs and normals of a box with one atlas tile per face.

    Tile i sits at column i % 3, row i // 3 of the atlas (see
    :func:`sim.textures.texture_atlas`). UVs are inset by half a texel so that nearest
    sampling never bleeds into a neighbouring tile.
    """
    half = np.asarray(size_m, dtype=float) / 2.0
    atlas_w, atlas_h = atlas_px
    verts, uvs, normals, idx = [], [], [], []
    for i, (n, r, d) in enumerate(_FACE_AXES):
        n, r, d = (np.asarray(v, dtype=float) for v in (n, r, d))
        centre = n * half
        hr, hd = float(np.abs(r) @ half), float(np.abs(d) @ half)
        col, row = i % 3, i // 3
        base = len(verts)
        # corners in image order: top-left, top-right, bottom-right, bottom-left
        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            verts.append(centre + su * hr * r + sv * hd * d)
            px = col * face_px + (0.5 if su < 0 else face_px - 0.5)
            py = row * face_px + (0.5 if sv < 0 else face_px - 0.5)
            uvs.append((px / atlas_w, 1.0 - py / atlas_h))  # OpenGL: v = 0 at the bottom
            normals.append(n)
        # CCW seen from outside: TL, BL, BR and TL, BR, TR
        idx += [base, base + 3, base + 2, base, base + 2, base + 1]
    return {
        "vertices": [list(map(float, v)) for v in verts],
        "indices": idx,
        "uvs": [list(map(float, uv)) for uv in uvs],
        "normals": [list(map(float, v)) for v in normals],
    }


FLOOR_TILE_M = 1.0
"""Largest floor tile drawn. TinyRenderer rasterises a triangle over its whole screen
bounding box and clips triangles that cross the near plane; the floor, 3 m wider than the
room on every side, as one box face was 40 % of a 640x480 frame's time. In tiles of 1 m, and
made last (see ``_build``), the same frames render 1.2x faster, pixel for pixel the same
(``python benchmarks/sim.py`` prints both); smaller tiles cost more triangles than they
save."""


def floor_tiles(size_m: tuple[float, float], tile_m: float) -> dict:
    """Vertices, indices, UVs and normals of a horizontal rectangle centred at the origin,
    facing up, cut into a grid of tiles of at most ``tile_m`` a side."""
    nx, ny = (max(1, int(np.ceil(s / tile_m - 1e-9))) for s in size_m)
    xs = np.linspace(-size_m[0] / 2.0, size_m[0] / 2.0, nx + 1)
    ys = np.linspace(-size_m[1] / 2.0, size_m[1] / 2.0, ny + 1)
    verts = [[float(x), float(y), 0.0] for y in ys for x in xs]
    idx: list[int] = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            c = a + nx + 1
            idx += [a, a + 1, c + 1, a, c + 1, c]  # counter-clockwise seen from above
    return {"vertices": verts, "indices": idx, "uvs": [[0.5, 0.5]] * len(verts),
            "normals": [[0.0, 0.0, 1.0]] * len(verts)}


@dataclass(frozen=True)
class BoxPart:
    """One box of a compound body, in the body's frame (x, y at the footprint centre, z = 0
    on the floor): its centre, full size and a name suffix ("" for the main part)."""

    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    suffix: str


def table_parts(size_m: tuple[float, float, float]) -> list[BoxPart] | None:
    """The top slab and four legs of a table of outer size ``size_m``, or None if it is too
    small for legs (a side not wider than two insets + two legs, or not taller than the top).

    The top spans the whole footprint from ``size_m[2] - TABLE_TOP_THICKNESS_M`` to
    ``size_m[2]``; the legs stand from the floor to the top's underside.
    """
    sx, sy, h = (float(v) for v in size_m)
    margin_m = 2.0 * (TABLE_LEG_INSET_M + TABLE_LEG_SIDE_M)
    if not all(np.isfinite((sx, sy, h))) or min(sx, sy) <= margin_m or h <= TABLE_TOP_THICKNESS_M:
        return None
    top_z0 = h - TABLE_TOP_THICKNESS_M
    parts = [BoxPart((0.0, 0.0, top_z0 + TABLE_TOP_THICKNESS_M / 2.0),
                     (sx, sy, TABLE_TOP_THICKNESS_M), "")]
    off_x = sx / 2.0 - TABLE_LEG_INSET_M - TABLE_LEG_SIDE_M / 2.0
    off_y = sy / 2.0 - TABLE_LEG_INSET_M - TABLE_LEG_SIDE_M / 2.0
    corners = ((-1, -1), (1, -1), (1, 1), (-1, 1))  # CCW from the (-x, -y) corner
    for i, (ux, uy) in enumerate(corners):
        parts.append(BoxPart((ux * off_x, uy * off_y, top_z0 / 2.0),
                             (TABLE_LEG_SIDE_M, TABLE_LEG_SIDE_M, top_z0), f".leg{i}"))
    return parts


_OVERLAP_EPS_M = 1e-6
"""Overlaps thinner than this do not count: a wall face on a cell edge leaves the cell free."""


def cells_overlapping_convex(centres_m: np.ndarray, half_cell_m: float,
                             corners_m: np.ndarray) -> np.ndarray:
    """Which axis-aligned square cells (centres (N, 2), half side) overlap a convex polygon.

    Separating-axis test on the x, y axes and the polygon's edge normals; a cell counts when
    the overlap is more than ``_OVERLAP_EPS_M`` deep on every axis. Unlike sampling cell
    centres, this never loses an obstacle thinner than a cell (a 5 cm table leg at 10 cm).
    """
    poly = np.asarray(corners_m, dtype=float)
    pts = np.asarray(centres_m, dtype=float)
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    lengths = np.linalg.norm(normals, axis=1)
    axes = np.vstack([np.eye(2), normals[lengths > 1e-12] / lengths[lengths > 1e-12, None]])
    hit = np.ones(len(pts), dtype=bool)
    for n in axes:
        proj = poly @ n
        c = pts @ n
        rad = half_cell_m * (abs(n[0]) + abs(n[1]))
        hit &= (c + rad > proj.min() + _OVERLAP_EPS_M) & (c - rad < proj.max() - _OVERLAP_EPS_M)
    return hit


def _quat_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(yaw_rad / 2.0)), float(np.cos(yaw_rad / 2.0)))


class World:
    """A scenario built in a fresh PyBullet DIRECT client. Close it (or use ``with``)."""

    def __init__(self, scenario: Scenario, *, texture_px: int = 256,
                 textures: Mapping[str, Sequence[np.ndarray]] | None = None) -> None:
        """Connect a DIRECT client and build every body of ``scenario``; target objects wear
        their catalog's reference images, or ``textures[class]`` (six RGB faces) if given."""
        self.scenario = scenario
        self.texture_px = int(texture_px)
        self._textures = dict(textures or {})
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not open a PyBullet DIRECT client")
        self._tmpdir = Path(tempfile.mkdtemp(prefix="eis_sim_tex_"))
        self.obstacles: list[Obstacle] = []
        self.objects: list[ObjectPose] = []
        self.static_body_ids: list[int] = []
        self.solid_tables: list[str] = []  # tables too small for legs, built as solid boxes
        try:
            self._build()
        except Exception:
            self.close()
            raise
        # PyBullet holds every texture in memory once loaded: remove the files now, so a
        # process killed later (kill -9, a bench run's timeout) leaves nothing in /tmp
        shutil.rmtree(self._tmpdir, ignore_errors=True)

    # -- lifecycle ------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the client and remove the texture files. Safe to call twice."""
        if getattr(self, "client", -1) >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1
        shutil.rmtree(getattr(self, "_tmpdir", ""), ignore_errors=True)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- building -------------------------------------------------------------------------

    def _box_body(
        self,
        center_xy: tuple[float, float],
        z_min_m: float,
        size_m: tuple[float, float, float],
        yaw_rad: float,
        rgba: tuple[float, float, float, float],
        name: str,
    ) -> int:
        half = [s / 2.0 for s in size_m]
        cid = self.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba,
                                  physicsClientId=cid)
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[center_xy[0], center_xy[1], z_min_m + half[2]],
            baseOrientation=_quat_yaw(yaw_rad),
            physicsClientId=cid,
        )
        self.static_body_ids.append(body)
        self.obstacles.append(
            Obstacle(name, geo.rect_corners(center_xy, size_m[:2], yaw_rad), z_min_m,
                     z_min_m + size_m[2])
        )
        return body

    def _floor_body(self, lo_m: np.ndarray, hi_m: np.ndarray) -> int:
        """The floor: a 0.1 m box below z = 0 for collision; drawn as its top face only, in
        tiles of at most :data:`FLOOR_TILE_M` (:func:`floor_tiles`). The floor is not an
        obstacle."""
        cid = self.client
        half = [float(hi_m[0] - lo_m[0]) / 2.0, float(hi_m[1] - lo_m[1]) / 2.0, 0.05]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_MESH, rgbaColor=FLOOR_RGBA, physicsClientId=cid,
                                  visualFramePosition=[0.0, 0.0, half[2]],
                                  **floor_tiles((2 * half[0], 2 * half[1]), FLOOR_TILE_M))
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[float(lo_m[0] + hi_m[0]) / 2.0, float(lo_m[1] + hi_m[1]) / 2.0,
                          -half[2]],
            physicsClientId=cid,
        )
        self.static_body_ids.append(body)
        return body

    def _compound_body(
        self,
        center_xy: tuple[float, float],
        parts: list[BoxPart],
        yaw_rad: float,
        rgba: tuple[float, float, float, float],
        name: str,
    ) -> int:
        """One static body made of box parts (collision and visual), and one obstacle each."""
        cid = self.client
        halves = [[s / 2.0 for s in pt.size_m] for pt in parts]
        frames = [list(pt.center_m) for pt in parts]
        col = p.createCollisionShapeArray(shapeTypes=[p.GEOM_BOX] * len(parts),
                                          halfExtents=halves, collisionFramePositions=frames,
                                          physicsClientId=cid)
        vis = p.createVisualShapeArray(shapeTypes=[p.GEOM_BOX] * len(parts), halfExtents=halves,
                                       visualFramePositions=frames,
                                       rgbaColors=[list(rgba)] * len(parts), physicsClientId=cid)
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[center_xy[0], center_xy[1], 0.0],
            baseOrientation=_quat_yaw(yaw_rad),
            physicsClientId=cid,
        )
        self.static_body_ids.append(body)
        c, s_ = np.cos(yaw_rad), np.sin(yaw_rad)
        for pt in parts:
            x, y, z = pt.center_m
            xy = (center_xy[0] + c * x - s_ * y, center_xy[1] + s_ * x + c * y)
            half_z = pt.size_m[2] / 2.0
            self.obstacles.append(Obstacle(name + pt.suffix,
                                           geo.rect_corners(xy, pt.size_m[:2], yaw_rad),
                                           z - half_z, z + half_z))
        return body

    def _furniture_body(self, k: int) -> int:
        """A table as a top on four legs (see :func:`table_parts`), anything else a box."""
        f = self.scenario.furniture[k]
        name = f"furniture[{k}]"
        if f.kind == "table":
            parts = table_parts(f.size_m)
            if parts is not None:
                return self._compound_body(f.center_m, parts, f.yaw_rad, FURNITURE_RGBA, name)
            self.solid_tables.append(name)
            _LOG.warning("%s: table %s too small for legs, built as a solid box (%d so far)",
                         name, f.size_m, len(self.solid_tables))
        return self._box_body(f.center_m, 0.0, f.size_m, f.yaw_rad, FURNITURE_RGBA, name)

    def _wall_body(self, a: tuple[float, float], b: tuple[float, float], thickness_m: float,
                   height_m: float, rgba: tuple[float, float, float, float], name: str) -> int:
        a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        length = float(np.linalg.norm(b_ - a_))
        yaw = float(np.arctan2(*(b_ - a_)[::-1]))
        centre = (a_ + b_) / 2.0
        return self._box_body((float(centre[0]), float(centre[1])), 0.0,
                              (length, thickness_m, height_m), yaw, rgba, name)

    def _textured_box(self, pose_xy: tuple[float, float], z_m: float,
                      size_m: tuple[float, float, float], yaw_rad: float, class_name: str,
                      texture_seed: int | None, name: str) -> int:
        cid = self.client
        atlas = texture_atlas(self._faces(class_name, texture_seed))
        # BMP, not PNG: lossless both, but no compression to write and read back (the world
        # builds in 23 ms instead of 68: robot_io's start waits for it)
        tex_path = self._tmpdir / f"{name}.bmp"
        cv2.imwrite(str(tex_path), atlas[:, :, ::-1])
        mesh = box_mesh(size_m, (atlas.shape[1], atlas.shape[0]), self.texture_px)
        vis = p.createVisualShape(
            p.GEOM_MESH,
            vertices=mesh["vertices"],
            indices=mesh["indices"],
            uvs=mesh["uvs"],
            normals=mesh["normals"],
            physicsClientId=cid,
        )
        half = [s / 2.0 for s in size_m]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[pose_xy[0], pose_xy[1], z_m + half[2]],
            baseOrientation=_quat_yaw(yaw_rad),
            physicsClientId=cid,
        )
        tex = p.loadTexture(str(tex_path), physicsClientId=cid)
        p.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1],
                            physicsClientId=cid)
        self.obstacles.append(
            Obstacle(name, geo.rect_corners(pose_xy, size_m[:2], yaw_rad), z_m, z_m + size_m[2])
        )
        return body

    def _faces(self, class_name: str, texture_seed: int | None) -> list[np.ndarray]:
        """The six face images of a box, ``texture_px`` square: a target object wears its
        class's reference images from the mission's catalog (the photos the robot is told,
        stretched over each face), a distractor a procedural texture of that class's colour."""
        references = list(self._textures[class_name]) if class_name in self._textures \
            else class_faces(self.scenario.classes[class_name])
        if texture_seed is not None:
            return face_textures(class_name, self.texture_px, texture_seed=texture_seed,
                                 colour=class_colour(class_name, references))
        n = self.texture_px
        return [f if f.shape[:2] == (n, n) else
                cv2.resize(f, (n, n), interpolation=cv2.INTER_AREA if f.shape[0] > n
                           else cv2.INTER_CUBIC) for f in references]

    def _build(self) -> None:
        s = self.scenario
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0, 0, 0, physicsClientId=cid)  # everything is kinematic
        outline = np.asarray(s.room.outline_m, dtype=float)
        n_outline = len(s.wall_segments()) - len(s.walls)
        for k, w in enumerate(s.wall_segments()):
            is_outline = k < n_outline
            self._wall_body(w.from_m, w.to_m, w.thickness_m, w.height_m,
                            WALL_RGBA if is_outline else PARTITION_RGBA,
                            f"outline{k}" if is_outline else f"walls[{k - n_outline}]")
        for k in range(len(s.furniture)):
            self._furniture_body(k)
        for o in s.objects:
            size = s.object_size_m(o.class_name)
            body = self._textured_box(o.position_m, o.z_m, size, o.yaw_rad, o.class_name, None,
                                      f"obj_{o.id}")
            self.objects.append(ObjectPose(o.id, o.class_name, True, None,
                                           (o.position_m[0], o.position_m[1], o.z_m + size[2] / 2),
                                           o.yaw_rad, size, body))
        for d in s.distractors:
            size = s.object_size_m(d.colour_of)
            body = self._textured_box(d.position_m, d.z_m, size, d.yaw_rad, d.colour_of,
                                      d.texture_seed, f"dis_{d.id}")
            self.objects.append(ObjectPose(d.id, d.colour_of, False, d.texture_seed,
                                           (d.position_m[0], d.position_m[1], d.z_m + size[2] / 2),
                                           d.yaw_rad, size, body))
        # the floor last: TinyRenderer draws bodies in the order they were made and shades a
        # pixel only if it is nearer than what is drawn there, so the floor behind furniture
        # and beyond the walls is never shaded (1.1x a frame, the same pixels)
        lo, hi = outline.min(axis=0) - 3.0, outline.max(axis=0) + 3.0
        self.floor_id = self._floor_body(lo, hi)

    # -- ground truth ---------------------------------------------------------------------

    @property
    def room_polygon_m(self) -> tuple[tuple[float, float], ...]:
        """The room's inner outline (CCW), map frame."""
        return self.scenario.room.outline_m

    def object_poses(self, *, targets_only: bool = False) -> list[ObjectPose]:
        """Ground-truth poses of the boxes (targets first, then distractors)."""
        return [o for o in self.objects if o.is_target or not targets_only]

    def obstacles_at(self, height_m: float) -> list[Obstacle]:
        """Obstacles whose vertical extent contains ``height_m`` (at the LRF height: a table's
        legs, not its top)."""
        return [o for o in self.obstacles if o.z_min_m <= height_m <= o.z_max_m]

    def ground_truth_occupancy(
        self, resolution_m: float = 0.05, height_m: float | None = None
    ) -> OccupancyGrid:
        """Free/occupied grid of the room at one height (default: the scenario's LRF).

        A cell inside the room is occupied when the cross-section at ``height_m`` of any
        obstacle overlaps it (:func:`cells_overlapping_convex`: a 5 cm table leg off the cell
        grid marks the 2 x 2 cells it touches, as an LRF map does). At the LRF height that is
        walls, partitions, solid furniture and table legs; the floor under a table top is free
        (the LRF sees it) although the robot cannot walk there (path checks use
        :attr:`obstacles`, which keep the table top's whole footprint). Cells whose centre is
        outside the room outline are ``OCC_OUTSIDE``.
        """
        if not np.isfinite(resolution_m) or resolution_m <= 0:
            raise ValueError(f"resolution_m must be finite and > 0, got {resolution_m}")
        h = self.scenario.sensors.lrf.height_m if height_m is None else float(height_m)
        if not np.isfinite(h):
            raise ValueError(f"height_m must be finite, got {height_m}")
        outline = np.asarray(self.room_polygon_m, dtype=float)
        t = self.scenario.room.wall_thickness_m
        lo = outline.min(axis=0) - t
        hi = outline.max(axis=0) + t
        cols = int(np.ceil((hi[0] - lo[0]) / resolution_m))
        rows = int(np.ceil((hi[1] - lo[1]) / resolution_m))
        grid = OccupancyGrid(np.full((rows, cols), OCC_OUTSIDE, np.int8),
                             (float(lo[0]), float(lo[1])), float(resolution_m), h)
        xs, ys = grid.centres_m()
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
        inside = geo.points_in_polygon(pts, self.room_polygon_m)
        occ = np.zeros(len(pts), dtype=bool)
        for o in self.obstacles_at(h):
            occ |= cells_overlapping_convex(pts, resolution_m / 2.0, o.corners_m)
        data = np.where(inside, np.where(occ, OCC_OCCUPIED, OCC_FREE), OCC_OUTSIDE)
        return OccupancyGrid(data.reshape(rows, cols).astype(np.int8), grid.origin_m,
                             grid.resolution_m, h)
