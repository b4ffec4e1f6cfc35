"""Colour-histogram object candidates in one image: blobs -> bearing and map position.

Per class: back-project the class's H-S histogram, threshold, open/close, connected
components >= ``min_area_px``, each cut into its depth layers (two same-coloured boxes, one
behind the other, touch in the image: ``_depth_cuts``); same-class blobs whose 3D points
lie within one object size are merged (a face split by white/black specks is one object),
and so are small edge fragments next to a large blob. A blob's position is the median of
its back-projected depth pixels (the visible surface), pushed ``push_m`` (about half the
object's depth) further along the viewing ray, then transformed to the map frame with the
camera pose. The share of the blob's outline that has something nearer in front
(``occluded_frac``) flags candidates partly hidden by another object.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .camera import CameraPose, Intrinsics
from .colour import ColourConfig, ColourModels
from .verification import Candidate

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectionConfig:
    """Detector parameters beyond the colour model's."""

    colour: ColourConfig = field(default_factory=ColourConfig)
    merge_factor: float = 0.75  # merge same-class blobs closer than this x max object size
    fragment_frac: float = 0.05  # a blob this much smaller than a same-class blob ...
    fragment_gap_px: int = 6  # ... whose bbox is this close to it is part of it (edge
    # fragments have mixed depth: object colour, depth of the table behind)
    min_depth_px: int = 5  # blob pixels with valid depth needed to localise it
    max_range_m: float = 9.0  # blobs whose surface is farther are ignored
    border_px: int = 2  # a bbox this close to the image edge "touches the border"
    ring_px: int = 4  # outline ring width for the occlusion test ...
    occluder_margin_m: float = 0.25  # ... a ring pixel this much nearer (+5 % of depth) is
    # an occluder (the table top in front of a box is < 0.15 m nearer)


@dataclass(frozen=True)
class Detection:
    """One colour candidate in one image."""

    class_name: str
    bbox_px: tuple[int, int, int, int]  # x, y, w, h
    centroid_px: tuple[float, float]  # u, v
    area_px: int
    bearing_rad: float  # map-frame azimuth of the ray through the blob's median 3D point
    elevation_rad: float  # elevation of that ray (positive up)
    surface_range_m: float  # camera -> median visible surface point
    surface_depth_m: float  # that point's depth along the optical axis
    range_m: float  # camera -> estimated object centre
    position_m: np.ndarray  # (3,) estimated object centre, map frame
    ray_map: np.ndarray  # (3,) unit viewing ray in the map frame
    touches_border: bool
    occluded_frac: float = 0.0  # share of the blob's outline with something nearer in front


def _blob_points(labels: np.ndarray, stats: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray,
                                                                                   np.ndarray]:
    """Pixel rows and columns of the union of components ``idx``."""
    rows, cols = [], []
    for i in idx:
        x, y, w, h = (int(v) for v in stats[i, :4])
        r, c = np.nonzero(labels[y:y + h, x:x + w] == i)
        rows.append(r + y)
        cols.append(c + x)
    return np.concatenate(rows), np.concatenate(cols)


def _depth_cuts(z_m: np.ndarray, gap_m: float, min_px: int) -> np.ndarray:
    """Depths at which one colour blob is cut into layers: the midpoints of the gaps wider
    than ``gap_m`` between its sorted valid depths that leave at least ``min_px`` pixels on
    either side (two same-coloured boxes, one behind the other, touch in the image; the
    depth noise of one surface never opens such a gap among that many pixels)."""
    z = np.sort(z_m[np.isfinite(z_m)])
    if z.size < 2 * min_px:
        return np.zeros(0)
    inner = z[min_px - 1:z.size - min_px + 1]  # gaps with min_px pixels on both sides
    gaps = np.diff(inner)
    at = np.nonzero(gaps > gap_m)[0]
    return (inner[at] + inner[at + 1]) / 2.0


def _split_by_depth(labels: np.ndarray, stats: np.ndarray, keep: list[int],
                    depth_m: np.ndarray, gap_m: float, min_px: int
                    ) -> tuple[np.ndarray, np.ndarray, list[int], int]:
    """Labels, stats and kept components after cutting every kept component into its depth
    layers (``_depth_cuts``), each layer into its connected pieces of at least ``min_px``
    pixels; pixels without depth and smaller pieces of a cut component are left out (the
    far box seen on both sides of the near one is two pieces, merged again in 3D). Also
    returns how many components were cut."""
    cut_any = 0
    new_stats = [stats]
    next_id = len(stats)
    out_keep: list[int] = []
    for i in keep:
        r, col = _blob_points(labels, stats, np.array([i]))
        z = depth_m[r, col]
        cuts = _depth_cuts(z, gap_m, min_px)
        if not cuts.size:
            out_keep.append(i)
            continue
        if not cut_any:
            labels = labels.copy()
        cut_any += 1
        layer = np.where(np.isfinite(z), np.searchsorted(cuts, z), -1)
        labels[r, col] = 0
        x0, y0 = int(stats[i, 0]), int(stats[i, 1])
        local = np.zeros((int(stats[i, 3]), int(stats[i, 2])), np.uint8)
        for k in range(len(cuts) + 1):
            local[:] = 0
            local[r[layer == k] - y0, col[layer == k] - x0] = 1
            n_sub, sub, sub_stats, _ = cv2.connectedComponentsWithStats(local, connectivity=8)
            for j in range(1, n_sub):  # the layer's pieces; stray pixels are left out
                if sub_stats[j, cv2.CC_STAT_AREA] < min_px:
                    continue
                labels[y0:y0 + local.shape[0], x0:x0 + local.shape[1]][sub == j] = next_id
                st = sub_stats[j].astype(stats.dtype)
                st[0] += x0
                st[1] += y0
                new_stats.append(st[None])
                out_keep.append(next_id)
                next_id += 1
    return labels, np.concatenate(new_stats), out_keep, cut_any


def _fragment_adjacency(stats: np.ndarray, frac: float, gap_px: int) -> np.ndarray:
    """(n, n) bool: component j is a small fragment next to (bbox gap <= gap_px) a component
    i at least 1/frac times larger, or vice versa."""
    x, y, w, h, area = (stats[:, k].astype(float) for k in range(5))
    gap_x = np.maximum(x[:, None] - (x + w)[None], x[None] - (x + w)[:, None])
    gap_y = np.maximum(y[:, None] - (y + h)[None], y[None] - (y + h)[:, None])
    near = (gap_x <= gap_px) & (gap_y <= gap_px)
    small = (area[None] <= frac * area[:, None]) | (area[:, None] <= frac * area[None])
    return near & small


def _occluded_fraction(rows: np.ndarray, cols: np.ndarray, bbox: tuple[int, int, int, int],
                       depth_m: np.ndarray, z_m: float, c: DetectionConfig) -> float:
    """Share of the blob's outline ring (valid depth) that is nearer than the blob by more
    than the margin: something in front hides part of the candidate."""
    x0, y0, bw, bh = bbox
    g = c.ring_px + 1
    h_img, w_img = depth_m.shape
    xa, ya = max(0, x0 - g), max(0, y0 - g)
    xb, yb = min(w_img, x0 + bw + g), min(h_img, y0 + bh + g)
    blob = np.zeros((yb - ya, xb - xa), np.uint8)
    blob[rows - ya, cols - xa] = 1
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * c.ring_px + 1,) * 2)
    ring = (cv2.dilate(blob, k) > 0) & (blob == 0)
    z = depth_m[ya:yb, xa:xb][ring]
    z = z[np.isfinite(z)]
    if z.size == 0:
        return 0.0
    return float(np.mean(z < z_m - c.occluder_margin_m - 0.05 * z_m))


def _surface_point(rows: np.ndarray, cols: np.ndarray, depth_m: np.ndarray, intr: Intrinsics,
                   min_px: int) -> tuple[np.ndarray | None, int]:
    """Median camera-frame 3D point of the pixels with valid depth (None if too few)."""
    z = depth_m[rows, cols]
    ok = np.isfinite(z)
    n = int(ok.sum())
    if n < min_px:
        return None, n
    pts = intr.rays_cam(cols[ok], rows[ok]) * z[ok, None]
    return np.median(pts, axis=0), n


def face_side_m(size_m: np.ndarray) -> float:
    """Typical side-face size (sqrt of the mean side-face area) of a box of ``size_m``."""
    sx, sy, sz = (float(v) for v in size_m)
    return float(np.sqrt(0.5 * (sx * sz + sy * sz)))


def verification_candidate(det: Detection, depth_m: np.ndarray, intr: Intrinsics,
                           size_m: np.ndarray) -> Candidate:
    """What SIFT verification needs to know about a detection (see ``verification``)."""
    return Candidate(det.bbox_px, depth_m, det.surface_depth_m, intr.fx_px, face_side_m(size_m))


def detect(
    image_rgb: np.ndarray,
    depth_m: np.ndarray,
    intr: Intrinsics,
    pose: CameraPose,
    colours: ColourModels,
    push_m: Mapping[str, float],
    cfg: DetectionConfig | None = None,
    max_size_m: Mapping[str, float] | None = None,
) -> tuple[list[Detection], Counter]:
    """Colour candidates of every class in one registered RGB-D image.

    ``image_rgb`` HxWx3 uint8 RGB and ``depth_m`` HxW float32 metres (NaN = no depth) must be
    validated already (see ``images``). ``push_m[class]``: distance from the visible surface
    to the object centre along the ray; ``max_size_m[class]``: largest object extent (merge
    radius). Returns the detections (class order, then image order) and counters of what was
    skipped ("no_depth", "too_far", "merged").
    """
    c = cfg or DetectionConfig()
    counts: Counter = Counter()
    dets: list[Detection] = []
    h_img, w_img = image_rgb.shape[:2]
    for name, mask in colours.class_masks(image_rgb).items():
        n_lab, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        keep = [i for i in range(1, n_lab) if stats[i, cv2.CC_STAT_AREA] >= c.colour.min_area_px]
        if not keep:
            continue
        radius = c.merge_factor * float((max_size_m or {}).get(name, 0.4))
        # one blob holding two boxes at different depths is two candidates
        labels, stats, keep, n_cut = _split_by_depth(labels, stats, keep, depth_m, radius,
                                                     c.colour.min_area_px)
        counts["split"] += n_cut
        # localise each component, then merge same-object components in 3D
        pts, comps = [], []
        for i in keep:
            r, col = _blob_points(labels, stats, np.array([i]))
            p, n = _surface_point(r, col, depth_m, intr, c.min_depth_px)
            if p is None:
                counts["no_depth"] += 1
                continue
            pts.append(p)
            comps.append(i)
        if not comps:
            continue
        pts_a = np.array(pts)
        adj = np.linalg.norm(pts_a[:, None] - pts_a[None], axis=-1) < radius
        adj |= _fragment_adjacency(stats[comps], c.fragment_frac, c.fragment_gap_px)
        n_grp, grp = connected_components(csr_matrix(adj), directed=False)
        counts["merged"] += len(comps) - n_grp
        for g in range(n_grp):
            idx = np.array(comps)[grp == g]
            r, col = _blob_points(labels, stats, idx)
            p_cam, _ = _surface_point(r, col, depth_m, intr, c.min_depth_px)
            surf_range = float(np.linalg.norm(p_cam))
            if surf_range > c.max_range_m:
                counts["too_far"] += 1
                continue
            ray_cam = p_cam / surf_range
            centre_cam = p_cam + ray_cam * float(push_m.get(name, 0.0))
            ray_map = pose.R_map_cam @ ray_cam
            x0, y0 = int(col.min()), int(r.min())
            bw, bh = int(col.max()) - x0 + 1, int(r.max()) - y0 + 1
            b = c.border_px
            dets.append(
                Detection(
                    class_name=name,
                    bbox_px=(x0, y0, bw, bh),
                    centroid_px=(float(col.mean()), float(r.mean())),
                    area_px=int(r.size),
                    bearing_rad=float(np.arctan2(ray_map[1], ray_map[0])),
                    elevation_rad=float(np.arcsin(np.clip(ray_map[2], -1.0, 1.0))),
                    surface_range_m=surf_range,
                    surface_depth_m=float(p_cam[2]),
                    range_m=float(np.linalg.norm(centre_cam)),
                    position_m=pose.to_map(centre_cam),
                    ray_map=ray_map,
                    touches_border=bool(x0 < b or y0 < b or x0 + bw > w_img - b
                                        or y0 + bh > h_img - b),
                    occluded_frac=_occluded_fraction(r, col, (x0, y0, bw, bh), depth_m,
                                                     float(p_cam[2]), c),
                )
            )
    if counts["no_depth"]:
        log.warning("skipped %d colour blob(s) without valid depth", counts["no_depth"])
    return dets, counts
