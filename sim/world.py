"""A Scenario built in its own PyBullet DIRECT client, plus its ground truth.

:class:`World` owns one physics client (explicit ``physicsClientId`` on every call) and the
bodies of the room: floor, outline walls with the door gap, partitions, furniture, and the
target objects and distractors as textured boxes with a different texture on every face
(a 24-vertex ``GEOM_MESH`` with UVs into a 3x2 atlas from :mod:`sim.textures`, a ``GEOM_BOX``
collision shape, ``loadTexture`` + ``changeVisualShape(rgbaColor=white)``).

Collision groups: every world body is in the default groups (1 dynamic / 2 static); the robot
puts itself in :data:`ROBOT_COLLISION_GROUP` and sensors cast rays with
:data:`SENSOR_RAY_MASK`, so the robot's own body is never hit.

Ground truth: :meth:`World.ground_truth_occupancy` (grid conventions in
:class:`OccupancyGrid`), :meth:`World.object_poses`, :attr:`World.room_polygon_m`.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from sim import geometry as geo
from sim.scenario import Scenario
from sim.textures import face_textures, texture_atlas

ROBOT_COLLISION_GROUP = 0x8
"""Collision group of the robot's links (sensors' rays do not see it)."""

SENSOR_RAY_MASK = 0x7
"""Collision mask for sensor rays: static (2) and dynamic (1) world bodies, not the robot."""

WALL_RGBA = (0.86, 0.86, 0.84, 1.0)
PARTITION_RGBA = (0.78, 0.78, 0.76, 1.0)
FLOOR_RGBA = (0.55, 0.55, 0.56, 1.0)
FURNITURE_RGBA = (0.62, 0.60, 0.58, 1.0)
"""Neutral, low-saturation colours: nothing but the objects passes the S>=60 colour mask."""

OCC_FREE, OCC_OCCUPIED, OCC_OUTSIDE = 0, 100, -1
"""Cell values of the ground-truth grid (ROS OccupancyGrid-like)."""


@dataclass(frozen=True)
class OccupancyGrid:
    """A ground-truth grid at one height.

    ``data[i, j]`` is the cell whose centre is ``origin_m + ((j + 0.5) * res, (i + 0.5) * res)``
    (row i along +y, column j along +x, ROS OccupancyGrid order): ``OCC_FREE`` (0) inside the
    room and free, ``OCC_OCCUPIED`` (100) where a wall, piece of furniture or box cuts the
    plane at ``height_m``, ``OCC_OUTSIDE`` (-1) outside the room outline (also the door gap
    and outline walls). The grid covers the outline's bounding box grown by one wall
    thickness; ``origin_m`` is its lower-left corner.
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
    """A box obstacle's footprint and vertical extent (for ground truth and path checks)."""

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


def _quat_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(yaw_rad / 2.0)), float(np.cos(yaw_rad / 2.0)))


class World:
    """A scenario built in a fresh PyBullet DIRECT client. Close it (or use ``with``)."""

    def __init__(self, scenario: Scenario, *, texture_px: int = 256) -> None:
        """Connect a DIRECT client and build every body of ``scenario``."""
        self.scenario = scenario
        self.texture_px = int(texture_px)
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not open a PyBullet DIRECT client")
        self._tmpdir = Path(tempfile.mkdtemp(prefix="eis_sim_tex_"))
        self.obstacles: list[Obstacle] = []
        self.objects: list[ObjectPose] = []
        self.static_body_ids: list[int] = []
        try:
            self._build()
        except Exception:
            self.close()
            raise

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
        faces = face_textures(class_name, self.texture_px, texture_seed=texture_seed)
        atlas = texture_atlas(faces)
        tex_path = self._tmpdir / f"{name}.png"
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

    def _build(self) -> None:
        s = self.scenario
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0, 0, 0, physicsClientId=cid)  # everything is kinematic
        outline = np.asarray(s.room.outline_m, dtype=float)
        lo, hi = outline.min(axis=0) - 3.0, outline.max(axis=0) + 3.0
        floor_size = (float(hi[0] - lo[0]), float(hi[1] - lo[1]), 0.1)
        floor_centre = (float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2))
        self.floor_id = self._box_body(floor_centre, -0.1, floor_size, 0.0, FLOOR_RGBA, "floor")
        self.obstacles.pop()  # the floor is not an obstacle
        n_outline = len(s.wall_segments()) - len(s.walls)
        for k, w in enumerate(s.wall_segments()):
            is_outline = k < n_outline
            self._wall_body(w.from_m, w.to_m, w.thickness_m, w.height_m,
                            WALL_RGBA if is_outline else PARTITION_RGBA,
                            f"outline{k}" if is_outline else f"walls[{k - n_outline}]")
        for k, f in enumerate(s.furniture):
            self._box_body(f.center_m, 0.0, f.size_m, f.yaw_rad, FURNITURE_RGBA,
                           f"furniture[{k}]")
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

    # -- ground truth ---------------------------------------------------------------------

    @property
    def room_polygon_m(self) -> tuple[tuple[float, float], ...]:
        """The room's inner outline (CCW), map frame."""
        return self.scenario.room.outline_m

    def object_poses(self, *, targets_only: bool = False) -> list[ObjectPose]:
        """Ground-truth poses of the boxes (targets first, then distractors)."""
        return [o for o in self.objects if o.is_target or not targets_only]

    def obstacles_at(self, height_m: float) -> list[Obstacle]:
        """Obstacles whose vertical extent contains ``height_m``."""
        return [o for o in self.obstacles if o.z_min_m <= height_m <= o.z_max_m]

    def ground_truth_occupancy(
        self, resolution_m: float = 0.05, height_m: float | None = None
    ) -> OccupancyGrid:
        """Free/occupied grid of the room at the LRF height (default: the scenario's LRF)."""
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
            occ |= geo.points_in_polygon(pts, [tuple(c) for c in o.corners_m])
        data = np.where(inside, np.where(occ, OCC_OCCUPIED, OCC_FREE), OCC_OUTSIDE)
        return OccupancyGrid(data.reshape(rows, cols).astype(np.int8), grid.origin_m,
                             grid.resolution_m, h)
