"""Observation groups (Sec. IV-A).

Each unknown region is a group. Object candidates are grouped so that a set is one group iff
some point lies within the maximum recognisable range of every member: the disks
D(x_i, r_i) have a common point. (Pairwise overlap, i.e. |x_i - x_j| <= r_i + r_j, is not
enough for three or more.) The test is exact: if the intersection of disks is non-empty its
lowest point is either the bottom point of one disk or an intersection point of two circles,
so it is enough to check those O(n^2) candidates. The witness returned is the one closest
to the members' centroid (a natural place for a shared viewpoint).

Clustering is agglomerative and deterministic: start from singletons, repeatedly merge the
pair of clusters whose union is feasible with the smallest complete-linkage distance (largest
member-to-member distance), ties by the smallest member index, until no feasible merge is left.
"""

from __future__ import annotations

import numpy as np

_TOL = 1e-9


def _circle_intersections(c1, r1, c2, r2) -> list[np.ndarray]:
    d = float(np.hypot(*(c2 - c1)))
    if d < 1e-12 or d > r1 + r2 + _TOL or d < abs(r1 - r2) - _TOL:
        return []
    a = (r1 * r1 - r2 * r2 + d * d) / (2 * d)
    h = np.sqrt(max(r1 * r1 - a * a, 0.0))
    mid = c1 + a * (c2 - c1) / d
    perp = np.array([-(c2 - c1)[1], (c2 - c1)[0]]) / d
    return [mid + h * perp, mid - h * perp]


def common_point(centres: np.ndarray, radii: np.ndarray) -> np.ndarray | None:
    """A point within radii[i] of every centres[i], or None if the disks share no point."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    r = np.asarray(radii, dtype=float).reshape(-1)
    if c.shape[0] == 0:
        return None
    if c.shape[0] == 1:
        return c[0].copy()
    cands = [c[i] + np.array([0.0, -r[i]]) for i in range(len(c))]
    cands += [c[i] for i in range(len(c))]
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            cands += _circle_intersections(c[i], r[i], c[j], r[j])
    pts = np.array(cands)
    inside = np.all(np.linalg.norm(pts[:, None, :] - c[None], axis=-1) <= r[None] + 1e-7,
                    axis=1)
    if not np.any(inside):
        return None
    good = pts[inside]
    centroid = c.mean(axis=0)
    return good[int(np.argmin(np.linalg.norm(good - centroid, axis=1)))]


def cluster_candidates(positions: np.ndarray, radii: np.ndarray) -> list[list[int]]:
    """Partition candidate indices into groups (see the module docstring)."""
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    rad = np.asarray(radii, dtype=float).reshape(-1)
    clusters = [[i] for i in range(pos.shape[0])]
    if len(clusters) <= 1:
        return clusters
    # Python floats for the pair loop below (the same numbers; no numpy call per pair)
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1).tolist()
    rad_l = rad.tolist()
    feasible_cache: dict[tuple[int, ...], bool] = {}

    def feasible(members: list[int]) -> bool:
        key = tuple(sorted(members))
        if key not in feasible_cache:
            feasible_cache[key] = common_point(pos[list(key)], rad[list(key)]) is not None
        return feasible_cache[key]

    while True:
        best = None
        for a in range(len(clusters)):
            for b in range(a + 1, len(clusters)):
                link = max(dist[i][j] for i in clusters[a] for j in clusters[b])
                if link > (max(rad_l[i] for i in clusters[a])
                           + max(rad_l[j] for j in clusters[b])) + _TOL:
                    continue
                merged = clusters[a] + clusters[b]
                if not feasible(merged):
                    continue
                key = (link, min(merged))
                if best is None or key < best[0]:
                    best = (key, a, b)
        if best is None:
            return [sorted(c) for c in sorted(clusters, key=min)]
        _, a, b = best
        clusters[a] = clusters[a] + clusters[b]
        del clusters[b]
