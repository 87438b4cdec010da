# SPDX-License-Identifier: Apache-2.0
"""Vectorised numpy geometry for scene validation and spawning.

Distances from robot positions to static primitives, neighbour search on a hash grid, greedy spacing
(random sequential placement) and hexagonal lattices. Everything is in meters, Z-up, world frame;
quaternions are (x, y, z, w) like Warp.
"""

from __future__ import annotations

import numpy as np

# Heights [m] at which a robot's vertical extent is probed: the Go2 reaches from its feet to its head
# (~0.42 m at the stance base height of 0.295 m), so a point on the ground column is sampled five times.
ROBOT_BAND_HEIGHTS = np.linspace(0.02, 0.42, 5)


def quat_to_matrix(quats: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Args:
        quats: [..., 4] (x, y, z, w).

    Returns:
        [..., 3, 3] rotation matrices (column convention: world = R @ local).
    """
    q = np.asarray(quats, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(rot, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` [rad] about +Z."""
    return (0.0, 0.0, float(np.sin(0.5 * yaw)), float(np.cos(0.5 * yaw)))


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def box_signed_distance(points: np.ndarray, centers: np.ndarray, rots: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance from points to oriented boxes (negative inside).

    Args:
        points: [P, 3] [m].
        centers: [B, 3] [m].
        rots: [B, 3, 3] box-to-world rotations.
        half: [B, 3] half extents [m].

    Returns:
        [P, B] signed distances [m].
    """
    rel = points[:, None, :] - centers[None, :, :]
    local = np.abs(np.einsum("pbi,bij->pbj", rel, rots)) - half[None]  # R^T rel, per box
    outside = np.linalg.norm(np.maximum(local, 0.0), axis=-1)
    inside = np.minimum(local.max(axis=-1), 0.0)
    return outside + inside


def cylinder_signed_distance(
    points: np.ndarray, centers: np.ndarray, rots: np.ndarray, radius: np.ndarray, half_height: np.ndarray
) -> np.ndarray:
    """Signed distance from points to capped cylinders whose axis is the local Z axis (negative inside).

    Args:
        points: [P, 3] [m].
        centers: [C, 3] [m].
        rots: [C, 3, 3] cylinder-to-world rotations.
        radius: [C] [m].
        half_height: [C] half length along the axis [m].

    Returns:
        [P, C] signed distances [m].
    """
    rel = points[:, None, :] - centers[None, :, :]
    local = np.einsum("pci,cij->pcj", rel, rots)
    d_radial = np.hypot(local[..., 0], local[..., 1]) - radius[None]
    d_axial = np.abs(local[..., 2]) - half_height[None]
    outside = np.hypot(np.maximum(d_radial, 0.0), np.maximum(d_axial, 0.0))
    inside = np.minimum(np.maximum(d_radial, d_axial), 0.0)
    return outside + inside


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance [P, T] from points [P, 3] to segments a-b [T, 3]."""
    ab = b - a
    ap = points[:, None, :] - a[None]
    denom = np.maximum(np.einsum("ti,ti->t", ab, ab), 1e-18)
    t = np.clip(np.einsum("pti,ti->pt", ap, ab) / denom, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[None], axis=-1)


def triangle_distance(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Unsigned distance from each point to the nearest of a set of triangles.

    Args:
        points: [P, 3] [m].
        tris: [T, 3, 3] triangle corners [m].

    Returns:
        [P] distances [m].
    """
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    normal = np.cross(b - a, c - a)
    norm = np.linalg.norm(normal, axis=-1)
    n_hat = normal / np.maximum(norm, 1e-18)[:, None]
    ap = points[:, None, :] - a[None]
    height = np.einsum("pti,ti->pt", ap, n_hat)
    proj = points[:, None, :] - height[..., None] * n_hat[None]
    inside = np.broadcast_to(norm[None] > 1e-12, height.shape).copy()
    for p0, p1 in ((a, b), (b, c), (c, a)):
        side = np.einsum("pti,ti->pt", np.cross(p1 - p0, proj - p0[None]), normal)
        inside &= side >= 0.0
    edges = np.minimum(np.minimum(_segment_distance(points, a, b), _segment_distance(points, b, c)),
                       _segment_distance(points, c, a))
    return np.where(inside, np.abs(height), edges).min(axis=1)


def winding_number(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Generalised winding number of a triangle soup around each point (|w| ~ 1 inside a closed mesh).

    Args:
        points: [P, 3] [m].
        tris: [T, 3, 3] triangle corners [m].

    Returns:
        [P] absolute winding numbers (orientation of the mesh does not matter).
    """
    a = tris[None, :, 0] - points[:, None]
    b = tris[None, :, 1] - points[:, None]
    c = tris[None, :, 2] - points[:, None]
    la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
    num = np.einsum("pti,pti->pt", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("pti,pti->pt", a, b) * lc + np.einsum("pti,pti->pt", b, c) * la
    den += np.einsum("pti,pti->pt", c, a) * lb
    return np.abs(2.0 * np.arctan2(num, den).sum(axis=1) / (4.0 * np.pi))


def pairs_within(a: np.ndarray, b: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs (i, j) with ``|a[i] - b[j]| < radius`` in the plane, via a hash grid.

    Args:
        a: [N, 2] [m].
        b: [M, 2] [m].
        radius: search radius [m].

    Returns:
        (i, j): int64 index arrays of equal length.
    """
    empty = np.zeros(0, dtype=np.int64)
    if len(a) == 0 or len(b) == 0:
        return empty, empty
    cell_a = np.floor(a / radius).astype(np.int64)
    cell_b = np.floor(b / radius).astype(np.int64)
    lo = np.minimum(cell_a.min(axis=0), cell_b.min(axis=0)) - 1
    width = max(cell_a[:, 0].max(), cell_b[:, 0].max()) - lo[0] + 2

    def key(cells: np.ndarray) -> np.ndarray:
        return (cells[:, 0] - lo[0]) + width * (cells[:, 1] - lo[1])

    order = np.argsort(key(cell_b), kind="stable")
    sorted_keys = key(cell_b)[order]
    out_i, out_j = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            query = key(cell_a + np.array([dx, dy]))
            first = np.searchsorted(sorted_keys, query, side="left")
            count = np.searchsorted(sorted_keys, query, side="right") - first
            total = int(count.sum())
            if total == 0:
                continue
            ii = np.repeat(np.arange(len(a)), count)
            within = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
            jj = order[np.repeat(first, count) + within]
            close = np.einsum("ij,ij->i", a[ii] - b[jj], a[ii] - b[jj]) < radius * radius
            out_i.append(ii[close])
            out_j.append(jj[close])
    if not out_i:
        return empty, empty
    return np.concatenate(out_i), np.concatenate(out_j)


def greedy_spaced(points: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of the points that sequential placement in index order keeps at ``spacing`` apart.

    Equivalent to visiting the points in order and keeping each one that is at least ``spacing`` from every
    point kept so far (random sequential adsorption when the points are random), computed in a few vectorised
    rounds: a point is kept once no live point of lower index conflicts with it.

    Args:
        points: [N, 2] candidate positions [m], in priority order.
        spacing: minimum distance between kept points [m].

    Returns:
        Sorted int64 indices of the kept points.
    """
    i, j = pairs_within(points, points, spacing)
    lower = i < j
    i, j = i[lower], j[lower]
    alive = np.ones(len(points), dtype=bool)
    kept = np.zeros(len(points), dtype=bool)
    while alive.any():
        both = alive[i] & alive[j]
        blocked = np.zeros(len(points), dtype=bool)
        blocked[j[both]] = True
        new = alive & ~blocked
        kept |= new
        alive &= ~new
        alive[j[new[i]]] = False
        alive[i[new[j]]] = False
    return np.flatnonzero(kept)


def hex_lattice(lo: np.ndarray, hi: np.ndarray, spacing: float, angle: float, offset: np.ndarray) -> np.ndarray:
    """Points of a hexagonal lattice with nearest-neighbour distance ``spacing`` inside an axis-aligned box.

    Args:
        lo: [2] box minimum [m].
        hi: [2] box maximum [m].
        spacing: lattice constant [m].
        angle: lattice rotation [rad].
        offset: [2] lattice shift [m] before the rotation.

    Returns:
        [K, 2] lattice points inside the box [m].
    """
    center = 0.5 * (np.asarray(lo) + np.asarray(hi))
    reach = 0.5 * float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))) + spacing
    n_cols = int(np.ceil(reach / spacing)) + 1
    n_rows = int(np.ceil(reach / (spacing * np.sqrt(3.0) / 2.0))) + 1
    cols, rows = np.meshgrid(np.arange(-n_cols, n_cols + 1), np.arange(-n_rows, n_rows + 1))
    local_x = spacing * (cols + 0.5 * (rows % 2)) + offset[0]
    local_y = spacing * np.sqrt(3.0) / 2.0 * rows + offset[1]
    c, s = np.cos(angle), np.sin(angle)
    pts = np.stack([c * local_x - s * local_y, s * local_x + c * local_y], axis=-1).reshape(-1, 2) + center
    keep = np.all((pts >= lo) & (pts <= hi), axis=1)
    return pts[keep]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain).

    Args:
        points: [K, 2].

    Returns:
        [H, 2] hull vertices.
    """
    pts = sorted(set(map(tuple, np.round(np.asarray(points, dtype=np.float64), 12))))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])
