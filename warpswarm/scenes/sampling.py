# SPDX-License-Identifier: Apache-2.0
"""Spawning and validation behind :class:`warpswarm.scenes.schema.Scene` (vectorised numpy).

Random spawns use random sequential placement: many uniform candidates, those clear of geometry and of robots
already placed kept, then a greedy pass in random order that keeps candidates at SPAWN_SPACING (a few
vectorised rounds, see :func:`greedy_spaced`). Where that cannot reach the count (dense packings), a jittered
hexagonal lattice takes over, and finally the densest lattice found, which also defines a region's capacity.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from warpswarm.scenes.geometry import (
    ROBOT_BAND_HEIGHTS,
    box_signed_distance,
    cylinder_signed_distance,
    greedy_spaced,
    hex_lattice,
    pairs_within,
    quat_to_matrix,
    triangle_distance,
    winding_number,
)
from warpswarm.scenes.schema import (
    GOAL_INSET,
    SPAWN_CLEARANCE,
    SPAWN_SPACING,
    Box,
    Cylinder,
    Episode,
    MeshObstacle,
    PointSet,
    Rectangle,
    SceneError,
    SpawnRegion,
)

if TYPE_CHECKING:
    from warpswarm.scenes.schema import Area, Obstacle, Scene

_CHUNK = 1 << 21  # entries of a points x primitives distance matrix evaluated at once
_SPACING = SPAWN_SPACING * (1.0 + 1e-9)  # lattice constant that survives rounding


class ObstacleIndex:
    """Static obstacles as arrays for batched distance queries (built once per scene)."""

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.names = [o.name for o in obstacles]
        boxes = [(i, o) for i, o in enumerate(obstacles) if isinstance(o, Box)]
        cylinders = [(i, o) for i, o in enumerate(obstacles) if isinstance(o, Cylinder)]
        self.meshes = [(i, o.triangles) for i, o in enumerate(obstacles) if isinstance(o, MeshObstacle)]
        self.box_ids = np.array([i for i, _ in boxes], dtype=np.int64)
        self.box_centers = np.array([o.center for _, o in boxes]).reshape(-1, 3)
        self.box_rots = quat_to_matrix(np.array([o.quat for _, o in boxes]).reshape(-1, 4))
        self.box_half = np.array([o.half_extents for _, o in boxes]).reshape(-1, 3)
        self.cyl_ids = np.array([i for i, _ in cylinders], dtype=np.int64)
        self.cyl_centers = np.array([o.center for _, o in cylinders]).reshape(-1, 3)
        self.cyl_rots = quat_to_matrix(np.array([o.quat for _, o in cylinders]).reshape(-1, 4))
        self.cyl_radius = np.array([o.radius for _, o in cylinders])
        self.cyl_half = np.array([o.half_height for _, o in cylinders])
        lo = np.zeros((len(obstacles), 3))
        hi = np.zeros((len(obstacles), 3))
        reach = np.abs(self.box_rots) @ self.box_half[..., None] if boxes else np.zeros((0, 3, 1))
        lo[self.box_ids] = self.box_centers - reach[..., 0]
        hi[self.box_ids] = self.box_centers + reach[..., 0]
        if cylinders:
            axis = self.cyl_rots[:, :, 2]
            cyl_reach = (self.cyl_radius[:, None] * np.sqrt(np.clip(1.0 - axis ** 2, 0.0, 1.0))
                         + self.cyl_half[:, None] * np.abs(axis))
            lo[self.cyl_ids] = self.cyl_centers - cyl_reach
            hi[self.cyl_ids] = self.cyl_centers + cyl_reach
        for i, tris in self.meshes:
            lo[i] = tris.reshape(-1, 3).min(axis=0)
            hi[i] = tris.reshape(-1, 3).max(axis=0)
        self.aabb_lo, self.aabb_hi = lo, hi
        self.kinds: dict[int, tuple[str, int]] = {}
        for kind, ids in (("box", self.box_ids), ("cylinder", self.cyl_ids), ("mesh", [i for i, _ in self.meshes])):
            self.kinds.update({int(i): (kind, k) for k, i in enumerate(ids)})

    def clearance(self, xy: np.ndarray, cap: float) -> tuple[np.ndarray, np.ndarray]:
        """Distance from robot columns at ``xy`` [m, 2] to the nearest obstacle, capped at ``cap``.

        Returns:
            (distance [m] float64 [m], index of the nearest obstacle within ``cap`` or -1 [m]).
        """
        count = len(xy)
        dist = np.full(count, float(cap))
        nearest = np.full(count, -1, dtype=np.int64)
        if count == 0 or not self.names:
            return dist, nearest
        q_lo = np.append(xy.min(axis=0), ROBOT_BAND_HEIGHTS[0]) - cap
        q_hi = np.append(xy.max(axis=0), ROBOT_BAND_HEIGHTS[-1]) + cap
        relevant = np.all((self.aabb_hi >= q_lo) & (self.aabb_lo <= q_hi), axis=1)
        heights = len(ROBOT_BAND_HEIGHTS)

        def columns(points: np.ndarray) -> np.ndarray:
            z = np.broadcast_to(ROBOT_BAND_HEIGHTS, (len(points), heights))
            return np.concatenate([np.repeat(points, heights, axis=0), z.reshape(-1, 1)], axis=1)

        def merge(rows: np.ndarray, d: np.ndarray, index: int) -> None:
            better = d < dist[rows]
            dist[rows[better]] = d[better]
            nearest[rows[better]] = index

        # one obstacle at a time against the points inside its inflated bounds: scenes have tens to hundreds of
        # obstacles, each near few of the points, so this beats a dense points x obstacles matrix
        for index in np.flatnonzero(relevant):
            near = np.all((xy >= self.aabb_lo[index, :2] - cap) & (xy <= self.aabb_hi[index, :2] + cap), axis=1)
            rows = np.flatnonzero(near)
            if len(rows) == 0:
                continue
            kind, k = self.kinds[index]
            if kind == "box":
                d = box_signed_distance(columns(xy[rows]), self.box_centers[k:k + 1], self.box_rots[k:k + 1],
                                        self.box_half[k:k + 1])[:, 0]
            elif kind == "cylinder":
                d = cylinder_signed_distance(columns(xy[rows]), self.cyl_centers[k:k + 1], self.cyl_rots[k:k + 1],
                                             self.cyl_radius[k:k + 1], self.cyl_half[k:k + 1])[:, 0]
            else:
                tris = self.meshes[k][1]
                step = max(1, _CHUNK // (heights * len(tris) * 3))
                parts = []
                for start in range(0, len(rows), step):
                    pts = columns(xy[rows[start:start + step]])
                    part = triangle_distance(pts, tris)
                    part[winding_number(pts, tris) > 0.5] = 0.0
                    parts.append(part)
                d = np.concatenate(parts)
            merge(rows, np.maximum(d, 0.0).reshape(len(rows), heights).min(axis=1), int(index))
        return dist, nearest


# --------------------------------------------------------------------------------------------------------------
# validation


def _label(labels: Mapping[str, str], kind: str, name: str) -> str:
    words = {"obstacle": "obstacle", "spawn": "spawn region", "goal": "goal region"}[kind]
    extra = labels.get(f"{kind}:{name}")
    return f"{words} {name!r}" + (f" ({extra})" if extra else "")


def check_spawn_regions(scene: Scene, labels: Mapping[str, str]) -> None:
    """Every point of every spawn region SPAWN_CLEARANCE from geometry; point sets SPAWN_SPACING apart.

    Raises:
        SceneError: naming the spawn region, the obstacle and the offending point.
    """
    for spawn in scene.spawns:
        area = spawn.area
        step = max(0.1, math.sqrt(area.area / 100_000.0))
        probe = area.probe(step)
        d, idx = scene._geometry.clearance(probe, SPAWN_CLEARANCE + 0.01)
        bad = np.flatnonzero(d < SPAWN_CLEARANCE - 1e-9)
        if len(bad):
            k = bad[np.argmin(d[bad])]
            raise SceneError(
                f"scene {scene.name!r}: {_label(labels, 'spawn', spawn.name)} overlaps static geometry: "
                f"{_label(labels, 'obstacle', scene.obstacles[idx[k]].name)} is {d[k]:.3f} m from its point "
                f"({probe[k, 0]:.2f}, {probe[k, 1]:.2f}); spawns need {SPAWN_CLEARANCE} m clearance")
        if isinstance(area, PointSet):
            i, j = pairs_within(area.array, area.array, SPAWN_SPACING - 1e-9)
            close = i < j
            if close.any():
                a, b = i[close][0], j[close][0]
                raise SceneError(
                    f"scene {scene.name!r}: {_label(labels, 'spawn', spawn.name)} points {a} and {b} are "
                    f"{np.linalg.norm(area.array[a] - area.array[b]):.3f} m apart, spawns need {SPAWN_SPACING} m")


# --------------------------------------------------------------------------------------------------------------
# capacity and allocation


def _lattice_configs(area: Area) -> list[tuple[float, np.ndarray]]:
    base = area.yaw if isinstance(area, Rectangle) else 0.0
    row = _SPACING * math.sqrt(3.0) / 4.0
    offsets = [np.array(o) for o in ((0.0, 0.0), (0.5 * _SPACING, 0.0), (0.0, row), (0.5 * _SPACING, row))]
    return [(base + angle, off) for angle in (0.0, math.pi / 12, math.pi / 6, math.pi / 4) for off in offsets]


def _lattice(area: Area, spacing: float, angle: float, offset: np.ndarray) -> np.ndarray:
    lo, hi = area.aabb()
    pts = hex_lattice(lo, hi, spacing, angle, offset)
    return pts[area.contains(pts)]


def spawn_sites(scene: Scene, spawn: SpawnRegion) -> np.ndarray:
    """Densest deterministic set of spawn positions of a region: its clear points (point set) or the best of
    16 hexagonal lattices at SPAWN_SPACING, clear of geometry. ``len`` of it is the region's capacity.

    Returns:
        [K, 2] positions [m].
    """
    area = spawn.area
    if isinstance(area, PointSet):
        d, _ = scene._geometry.clearance(area.array, SPAWN_CLEARANCE + 0.01)
        return area.array[d >= SPAWN_CLEARANCE - 1e-9]
    lattices = [_lattice(area, _SPACING, angle, off) for angle, off in _lattice_configs(area)]
    d, _ = scene._geometry.clearance(np.concatenate(lattices), SPAWN_CLEARANCE + 0.01)
    clear = np.split(d >= SPAWN_CLEARANCE, np.cumsum([len(p) for p in lattices])[:-1])
    best = max(range(len(lattices)), key=lambda i: (int(clear[i].sum()), -i))
    return lattices[best][clear[best]]


def allocate(scene: Scene, n_robots: int) -> np.ndarray:
    """Robots per spawn region for ``n_robots`` (see :meth:`Scene.allocate`)."""
    n = int(n_robots)
    capacity = scene.spawn_capacity()
    caps = np.array([capacity[s.name] for s in scene.spawns], dtype=np.int64)
    listing = ", ".join(f"{s.name}: {c}" for s, c in zip(scene.spawns, caps))
    if n < 1:
        raise SceneError(f"scene {scene.name!r}: asked for {n} robots, need at least 1")
    if n > scene.max_robots:
        raise SceneError(f"scene {scene.name!r}: asked for {n} robots but maxRobots is {scene.max_robots}")
    if n > caps.sum():
        raise SceneError(f"scene {scene.name!r}: asked for {n} robots but its spawn regions hold only {caps.sum()} "
                         f"at {SPAWN_SPACING} m spacing ({listing})")
    counts = np.zeros(len(scene.spawns), dtype=np.int64)
    pinned = np.array([s.count is not None for s in scene.spawns])
    for i, spawn in enumerate(scene.spawns):
        if spawn.count is not None:
            if spawn.count > caps[i]:
                raise SceneError(f"scene {scene.name!r}: spawn region {spawn.name!r} pins {spawn.count} robots but "
                                 f"holds only {caps[i]} at {SPAWN_SPACING} m spacing")
            counts[i] = spawn.count
    rest = n - int(counts.sum())
    if rest < 0 or (rest > 0 and pinned.all()):
        raise SceneError(f"scene {scene.name!r}: spawn regions pin {int(counts.sum())} robots "
                         f"({', '.join(f'{s.name}: {s.count}' for s in scene.spawns if s.count is not None)}), "
                         f"asked for {n}")
    shares = np.array([s.share for s in scene.spawns])
    while rest > 0:
        active = ~pinned & (caps > counts)
        if not active.any():
            raise SceneError(f"scene {scene.name!r}: asked for {n} robots but the unpinned spawn regions are full "
                             f"at {SPAWN_SPACING} m spacing ({listing})")
        weight = np.where(active, shares, 0.0)
        quota = rest * weight / weight.sum()
        give = np.floor(quota).astype(np.int64)
        order = np.argsort(-(quota - give), kind="stable")
        order = order[active[order]]
        give[order[: rest - int(give.sum())]] += 1
        give = np.minimum(give, caps - counts)
        counts += give
        rest -= int(give.sum())
    return counts


# --------------------------------------------------------------------------------------------------------------
# spawning


def _free(points: np.ndarray, occupied: np.ndarray) -> np.ndarray:
    """Bool [P]: points at least SPAWN_SPACING from every occupied position."""
    ok = np.ones(len(points), dtype=bool)
    i, _ = pairs_within(points, occupied, SPAWN_SPACING)
    ok[i] = False
    return ok


def _clear(scene: Scene, points: np.ndarray, occupied: np.ndarray) -> np.ndarray:
    ok = _free(points, occupied)
    d, _ = scene._geometry.clearance(points[ok], SPAWN_CLEARANCE + 0.01)
    ok[np.flatnonzero(ok)[d < SPAWN_CLEARANCE]] = False
    return ok


def _spawn_points(scene: Scene, group: int, count: int, rng: np.random.Generator, occupied: np.ndarray,
                  preferred: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``count`` spawn positions in a region, SPAWN_SPACING apart and from ``occupied``; (xy [k, 2], slot [k])."""
    spawn = scene.spawns[group]
    area = spawn.area
    if isinstance(area, PointSet):
        pts = area.array
        order = np.arange(len(pts)) if spawn.pick == "first" else rng.permutation(len(pts))
        free = _clear(scene, pts, occupied)
        chosen = np.full(count, -1, dtype=np.int64)
        if preferred is not None:
            pref = np.asarray(preferred, dtype=np.int64)
            valid = (pref >= 0) & (pref < len(pts))
            keep = valid & free[np.clip(pref, 0, len(pts) - 1)]
            _, first = np.unique(pref, return_index=True)
            unique = np.zeros(count, dtype=bool)
            unique[first] = True
            keep &= unique
            chosen[keep] = pref[keep]
            free[pref[keep]] = False
        pool = order[free[order]]
        need = int((chosen < 0).sum())
        if len(pool) < need:
            raise SceneError(f"scene {scene.name!r}: spawn region {spawn.name!r} has {len(pool)} free points for "
                             f"{need} robots (the others are within {SPAWN_SPACING} m of robots)")
        chosen[chosen < 0] = pool[:need]
        return pts[chosen], chosen
    none = np.full(count, -1, dtype=np.int64)
    candidates = area.sample(max(64, 8 * count), rng)
    candidates = candidates[_clear(scene, candidates, occupied)]
    kept = greedy_spaced(candidates, SPAWN_SPACING)
    if len(kept) >= count:
        return candidates[kept[:count]], none
    for factor in (1.25, 1.1):
        spacing = SPAWN_SPACING * factor
        pts = _lattice(area, spacing, rng.uniform(0, math.pi / 3), rng.uniform(0, spacing, size=2))
        jitter = 0.5 * (spacing - _SPACING) * np.sqrt(rng.uniform(size=len(pts)))
        theta = rng.uniform(-math.pi, math.pi, size=len(pts))
        pts = pts + jitter[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
        pts = pts[area.contains(pts)]
        pts = pts[_clear(scene, pts, occupied)]
        if len(pts) >= count:
            return pts[rng.choice(len(pts), size=count, replace=False)], none
    sites = scene._spawn_sites[spawn.name]
    sites = sites[_free(sites, occupied)]
    if len(sites) >= count:
        return sites[rng.choice(len(sites), size=count, replace=False)], none
    raise SceneError(f"scene {scene.name!r}: spawn region {spawn.name!r} has room for {len(sites)} robots at "
                     f"{SPAWN_SPACING} m spacing next to the {len(occupied)} placed ones, need {count}")


def _goal_points(scene: Scene, group: int, slot: np.ndarray, spawn_xy: np.ndarray, rng: np.random.Generator):
    """Goal points, target directions and initial yaw of robots of one group."""
    spawn = scene.spawns[group]
    goal = scene.goals[scene.goal_index[group]]
    area = goal.area
    count = len(spawn_xy)
    if goal.goal_point == "nearest":
        goal_xy = area.nearest(spawn_xy, GOAL_INSET)
    elif goal.goal_point == "center":
        goal_xy = np.tile(area.center_point(), (count, 1))
    elif isinstance(area, PointSet):
        paired = isinstance(spawn.area, PointSet) and len(spawn.area.points) == len(area.points)
        goal_xy = area.array[slot] if paired else area.sample(count, rng)
    else:
        goal_xy = area.sample(count, rng)
        for _ in range(8):  # keep goal points out of obstacles where the region allows
            bad = scene.clearance(goal_xy, SPAWN_CLEARANCE) < SPAWN_CLEARANCE
            if not bad.any():
                break
            goal_xy[bad] = area.sample(int(bad.sum()), rng)
    delta = goal_xy - spawn_xy
    dist = np.linalg.norm(delta, axis=1, keepdims=True)
    toward = np.where(dist > 1e-9, delta / np.maximum(dist, 1e-9), np.array([1.0, 0.0]))
    if spawn.target == "fixed":
        direction = np.tile([math.cos(spawn.target_yaw), math.sin(spawn.target_yaw)], (count, 1))
    else:
        direction = toward
    fixed = np.full(count, spawn.target != "goal")
    if spawn.heading == "goal":
        yaw = np.arctan2(direction[:, 1], direction[:, 0])
    elif spawn.heading == "fixed":
        yaw = np.full(count, spawn.heading_yaw)
    else:
        yaw = rng.uniform(-math.pi, math.pi, size=count)
    return goal_xy, fixed, direction, yaw


def sample_episode(scene: Scene, n_robots: int, rng: np.random.Generator) -> Episode:
    """Initial conditions for ``n_robots`` (see :meth:`Scene.sample_episode`)."""
    counts = allocate(scene, n_robots)
    occupied = np.zeros((0, 2))
    xy_parts, slot_parts = [], []
    for group, count in enumerate(counts):
        if count == 0:
            continue
        xy, slot = _spawn_points(scene, group, int(count), rng, occupied)
        occupied = np.concatenate([occupied, xy])
        xy_parts.append(xy)
        slot_parts.append(slot)
    group = np.repeat(np.arange(len(counts)), counts)
    spawn_xy = np.concatenate(xy_parts)
    slot = np.concatenate(slot_parts)
    goal_xy = np.zeros_like(spawn_xy)
    target_dir = np.zeros_like(spawn_xy)
    target_fixed = np.zeros(len(group), dtype=bool)
    yaw = np.zeros(len(group))
    for g in np.unique(group):
        rows = group == g
        goal_xy[rows], target_fixed[rows], target_dir[rows], yaw[rows] = _goal_points(
            scene, int(g), slot[rows], spawn_xy[rows], rng)
    return Episode(spawn_xy=spawn_xy, spawn_yaw=yaw, goal_xy=goal_xy, group=group, slot=slot,
                   target_fixed=target_fixed, target_dir=target_dir)


def _least_crowded(scene: Scene, group: int, count: int, occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``count`` spawn points of a region chosen greedily, each the one farthest from every occupied (and already
    chosen) position, among the points clear of static obstacles; (xy [k, 2], slot [k])."""
    spawn = scene.spawns[group]
    pointset = isinstance(spawn.area, PointSet)
    pts = spawn.area.array if pointset else scene._spawn_sites[spawn.name]
    d, _ = scene._geometry.clearance(pts, SPAWN_CLEARANCE + 0.01)
    cand = np.flatnonzero(d >= SPAWN_CLEARANCE)
    if len(cand) == 0:
        cand = np.arange(len(pts))
    taken = [np.asarray(occupied, dtype=np.float64).reshape(-1, 2)]
    chosen = []
    for _ in range(count):
        others = np.concatenate(taken)
        if len(others):
            dist = np.linalg.norm(pts[cand][:, None, :] - others[None, :, :], axis=-1).min(axis=1)
        else:
            dist = np.zeros(len(cand))
        if len(cand) > len(chosen):
            dist[np.isin(cand, chosen)] = -1.0  # distinct points while there are any
        best = int(cand[int(np.argmax(dist))])
        chosen.append(best)
        taken.append(pts[best][None])
    chosen = np.asarray(chosen, dtype=np.int64)
    return pts[chosen].copy(), (chosen if pointset else np.full(count, -1, dtype=np.int64))


def resample(scene: Scene, episode: Episode, indices: np.ndarray, rng: np.random.Generator,
             occupied_xy: np.ndarray) -> Episode:
    """Per-robot reset (see :meth:`Scene.resample`)."""
    n = episode.n_robots
    idx = np.unique(np.asarray(indices, dtype=np.int64).reshape(-1))
    if len(idx) == 0:
        return episode
    if idx[0] < 0 or idx[-1] >= n:
        raise SceneError(f"resample indices must lie in [0, {n}), got {idx[0]}..{idx[-1]}")
    occupied = np.asarray(occupied_xy, dtype=np.float64).reshape(-1, 2)
    if len(occupied) == n:
        keep = np.ones(n, dtype=bool)
        keep[idx] = False
        occupied = occupied[keep]
    spawn_xy, yaw, goal_xy = episode.spawn_xy.copy(), episode.spawn_yaw.copy(), episode.goal_xy.copy()
    slot, target_fixed, target_dir = episode.slot.copy(), episode.target_fixed.copy(), episode.target_dir.copy()
    for g in np.unique(episode.group[idx]):
        rows = idx[episode.group[idx] == g]
        preferred = slot[rows] if isinstance(scene.spawns[g].area, PointSet) else None
        try:
            xy, new_slot = _spawn_points(scene, int(g), len(rows), rng, occupied, preferred)
        except SceneError:
            # a crowded region (robots still standing on its spawn points): place the reset robots on the points
            # farthest from everyone rather than fail the episode; the contact solver separates any overlap
            xy, new_slot = _least_crowded(scene, int(g), len(rows), occupied)
        occupied = np.concatenate([occupied, xy])
        spawn_xy[rows], slot[rows] = xy, new_slot
        goal_xy[rows], target_fixed[rows], target_dir[rows], yaw[rows] = _goal_points(
            scene, int(g), new_slot, xy, rng)
    return Episode(spawn_xy=spawn_xy, spawn_yaw=yaw, goal_xy=goal_xy, group=episode.group, slot=slot,
                   target_fixed=target_fixed, target_dir=target_dir)
