"""Which face of a box object faces a camera, at what distance and relative angle.

Faces follow ``sim.textures``: index 0..5 = ``+x, -x, +y, -y, +z, -z`` of the object's own
frame; the object frame is the box centre rotated by ``yaw_rad`` about the map z axis.
The relative angle of a face is the angle between its outward normal and the direction from
the face centre to the camera; for a side face it equals acos(cos(yaw_rel) * cos(elevation)).
A face with angle >= 90 deg is not visible.
"""

from __future__ import annotations

import numpy as np

N_FACES = 6
N_BINS = 8
BIN_WIDTH_RAD = 2.0 * np.pi / N_BINS


def bin_of_yaw(yaw_rad: float | np.ndarray) -> np.ndarray:
    """Orientation bin (0..7) of an object yaw; bin k is centred on k * 45 deg."""
    return np.mod(np.round(np.asarray(yaw_rad) / BIN_WIDTH_RAD), N_BINS).astype(int)


def bin_yaws_rad(n_sub: int = 1) -> np.ndarray:
    """Yaw samples of each bin, shape (8, n_sub): n_sub evenly spaced inside the 45 deg bin
    (one sample = the bin centre). Used to average likelihoods over a bin's width."""
    if n_sub <= 1:
        offsets = np.zeros(1)
    else:
        offsets = (np.arange(n_sub) + 0.5) / n_sub * BIN_WIDTH_RAD - 0.5 * BIN_WIDTH_RAD
    return np.arange(N_BINS)[:, None] * BIN_WIDTH_RAD + offsets[None, :]


def face_normals_and_centres(
    centre_m: np.ndarray, yaw_rad: np.ndarray, size_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals and face centres of a box, each shape (*yaw.shape, 6, 3)."""
    yaw = np.asarray(yaw_rad, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    z = np.zeros_like(yaw)
    o = np.ones_like(yaw)
    ex = np.stack([c, s, z], axis=-1)
    ey = np.stack([-s, c, z], axis=-1)
    ez = np.stack([z, z, o], axis=-1)
    normals = np.stack([ex, -ex, ey, -ey, ez, -ez], axis=-2)
    half = 0.5 * np.asarray(size_m, dtype=float)
    offsets = np.array([half[0], half[0], half[1], half[1], half[2], half[2]])
    centres = np.asarray(centre_m, dtype=float) + normals * offsets[:, None]
    return normals, centres


def face_view_geometry(
    cam_m: np.ndarray, centre_m: np.ndarray, yaw_rad: np.ndarray, size_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) from each camera to each face centre and each face's relative angle (rad).

    cam_m: (K, 3) camera centres; centre_m: (3,) box centre; yaw_rad: any shape Y.
    Returns two arrays of shape (K, *Y, 6).
    """
    cam = np.asarray(cam_m, dtype=float).reshape(-1, 3)
    normals, centres = face_normals_and_centres(centre_m, yaw_rad, size_m)
    extra = (1,) * normals.ndim
    v = cam.reshape((cam.shape[0],) + extra[:-2] + (1, 3)) - centres[None]
    # the sums over x, y, z written out, left to right as numpy's reductions over an axis of
    # 3 add them (the same floats, tested), without a reduction's per-element walk
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    dist = np.sqrt((vx * vx + vy * vy) + vz * vz)
    nx, ny, nz = normals[None, ..., 0], normals[None, ..., 1], normals[None, ..., 2]
    cosang = ((vx * nx + vy * ny) + vz * nz) / np.maximum(dist, 1e-9)
    angle = np.arccos(np.clip(cosang, -1.0, 1.0))
    return dist, angle


def look_at_rotations(eye_m: np.ndarray, target_m: np.ndarray, tilt_rad: float) -> np.ndarray:
    """Optical-frame rotations (K, 3, 3) (columns right, down, forward) of cameras at
    ``eye_m`` (K, 3) panned horizontally towards ``target_m`` (3,) with a fixed tilt
    (negative = down), as the head camera turns towards a candidate."""
    eye = np.asarray(eye_m, dtype=float).reshape(-1, 3)
    d = np.asarray(target_m, dtype=float).reshape(1, 3)[:, :2] - eye[:, :2]
    heading = np.arctan2(d[:, 1], d[:, 0])
    ch, sh = np.cos(heading), np.sin(heading)
    ct, st = np.cos(tilt_rad), np.sin(tilt_rad)
    fwd = np.stack([ch * ct, sh * ct, np.full_like(ch, st)], axis=1)
    right = np.stack([sh, -ch, np.zeros_like(ch)], axis=1)
    down = np.cross(fwd, right)
    return np.stack([right, down, fwd], axis=2)


def _face_samples(n: int) -> np.ndarray:
    """(n*n, 2) cell-centred sample coordinates in [-1, 1]^2 on a face."""
    g = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    a, b = np.meshgrid(g, g)
    return np.stack([a.ravel(), b.ravel()], axis=1)


def face_visible_fraction(
    eye_m: np.ndarray,
    rot_map_cam: np.ndarray,
    fx_px: float,
    fy_px: float,
    cx_px: float,
    cy_px: float,
    width_px: int,
    height_px: int,
    centre_m: np.ndarray,
    yaw_rad: np.ndarray,
    size_m: np.ndarray,
    n: int = 4,
) -> np.ndarray:
    """Fraction of each face (by n x n samples) that projects inside the image, shape
    (K, *Y, 6); faces turned away are not excluded here (their angle says so)."""
    eye = np.asarray(eye_m, dtype=float).reshape(-1, 3)
    rot = np.asarray(rot_map_cam, dtype=float).reshape(-1, 3, 3)
    yaw = np.asarray(yaw_rad, dtype=float)
    planes_cam = np.array([  # inside the image <=> n . p_cam >= 0 for the 5 planes
        [fx_px, 0.0, cx_px + 0.5],  # u >= -0.5
        [-fx_px, 0.0, width_px - 0.5 - cx_px],  # u <= W - 0.5
        [0.0, fy_px, cy_px + 0.5],  # v >= -0.5
        [0.0, -fy_px, height_px - 0.5 - cy_px],  # v <= H - 0.5
        [0.0, 0.0, 1.0],  # in front
    ]).T  # (3, 5)
    planes_map = np.matmul(rot, planes_cam)  # (K, 3, 5)
    # cameras that see the object's whole bounding sphere: every face fully in view
    radius = 0.5 * float(np.linalg.norm(size_m))
    unit = planes_map / np.linalg.norm(planes_map, axis=1, keepdims=True)
    sd = np.einsum("ki,kij->kj", np.asarray(centre_m, float)[None] - eye, unit)
    full = np.all(sd >= radius, axis=1)
    out = np.ones((eye.shape[0],) + yaw.shape + (N_FACES,))
    near = ~full
    if np.any(near):
        out[near] = _sampled_fraction(eye[near], planes_map[near], centre_m, yaw, size_m, n)
    return out


def _sampled_fraction(eye: np.ndarray, planes_map: np.ndarray, centre_m: np.ndarray,
                      yaw: np.ndarray, size_m: np.ndarray, n: int) -> np.ndarray:
    """face_visible_fraction by n x n samples per face, (K, *Y, 6)."""
    normals, centres = face_normals_and_centres(centre_m, yaw, size_m)  # (*Y, 6, 3)
    half = 0.5 * np.asarray(size_m, dtype=float)
    # two in-face tangent axes per face: (normal x z) or x for the top/bottom
    ez = np.array([0.0, 0.0, 1.0])
    t1 = np.cross(normals, ez)
    t1_norm = np.linalg.norm(t1, axis=-1, keepdims=True)
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    ex = np.concatenate([c, s, np.zeros_like(c)], axis=-1)[..., None, :]
    t1 = np.where(t1_norm > 0.5, t1 / np.maximum(t1_norm, 1e-9), ex)
    t2 = np.cross(normals, t1)
    ext = np.array([[half[1], half[2]], [half[1], half[2]], [half[0], half[2]],
                    [half[0], half[2]], [half[0], half[1]], [half[0], half[1]]])
    smp = _face_samples(n)  # (S, 2)
    pts = (centres[..., None, :]
           + t1[..., None, :] * (smp[:, 0] * ext[:, None, 0])[..., None]
           + t2[..., None, :] * (smp[:, 1] * ext[:, None, 1])[..., None])  # (*Y, 6, S, 3)
    k = eye.shape[0]
    y_nd = yaw.ndim
    eye_b = eye.reshape((k,) + (1,) * (y_nd + 2) + (3,))
    rel = pts[None] - eye_b  # (K, *Y, 6, S, 3)
    side = np.matmul(rel.reshape(k, -1, 3), planes_map) >= 0.0  # (K, N, 5)
    # in all five half-spaces: four element-wise ands of the plane columns (np.all over a last
    # axis of 5 walks it element by element: 4x the time, measured at 24 x 3840 samples)
    inside = side[..., 0] & side[..., 1] & side[..., 2] & side[..., 3] & side[..., 4]
    return inside.reshape(rel.shape[:-1]).mean(axis=-1)


#: Map azimuth of each side face's outward normal relative to the object's yaw.
SIDE_FACE_AZIMUTH_RAD = (0.0, np.pi, np.pi / 2, -np.pi / 2)


def face_dims_m(size_m: np.ndarray, face: int) -> tuple[float, float]:
    """(width, height) of a face as its texture is drawn (image right, image down)."""
    sx, sy, sz = (float(v) for v in size_m)
    return ((sy, sz), (sy, sz), (sx, sz), (sx, sz), (sx, sy), (sx, sy))[face]
