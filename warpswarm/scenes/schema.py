# SPDX-License-Identifier: Apache-2.0
"""Scene dataclasses: static obstacles, spawn and goal regions, and the scene that ties them together.

All quantities are in meters and radians, Z-up, world frame; quaternions are (x, y, z, w) like Warp.
The USD form of these classes is documented in ``scenes/README.md`` and read/written by
:mod:`warpswarm.scenes.usd`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from warpswarm.scenes.geometry import wrap_angle

SPAWN_SPACING = 0.7
"""Minimum distance between two spawned robots [m]."""
SPAWN_CLEARANCE = 0.35
"""Minimum distance from a spawned robot's base (x, y) column to static geometry [m] (Go2 half-length)."""
GOAL_INSET = 0.5
"""How far inside a goal region the ``nearest`` goal point lies [m] (at most half the region's size)."""

HeadingRule = Literal["goal", "fixed", "random"]
TargetRule = Literal["goal", "initial", "fixed"]
PickRule = Literal["first", "random"]
GoalPointRule = Literal["random", "nearest", "center"]

_HEADING_RULES = ("goal", "fixed", "random")
_TARGET_RULES = ("goal", "initial", "fixed")
_PICK_RULES = ("first", "random")
_GOAL_POINT_RULES = ("random", "nearest", "center")
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


class SceneError(ValueError):
    """An invalid scene: a missing region, overlapping geometry, too many robots, a malformed file."""


def _vec(value: Sequence[float], size: int, what: str) -> tuple[float, ...]:
    out = tuple(float(v) for v in value)
    if len(out) != size or not all(math.isfinite(v) for v in out):
        raise SceneError(f"{what} must be {size} finite numbers, got {value!r}")
    return out


def _check_name(name: str, what: str) -> None:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise SceneError(f"{what} name {name!r} is not a USD identifier path (letters, digits, '_', '/')")


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array)
    array.flags.writeable = False
    return array


# --------------------------------------------------------------------------------------------------------------
# Static obstacles


@dataclass(frozen=True, kw_only=True)
class Box:
    """Oriented box obstacle (USD: ``UsdGeom.Cube`` scaled by its xform)."""

    name: str
    """Prim name, relative to ``<root>/Obstacles``."""
    center: tuple[float, float, float]
    """Box center [m]."""
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """Box-to-world rotation (x, y, z, w); normalised, w >= 0."""
    half_extents: tuple[float, float, float]
    """Half sizes along the box axes [m], all > 0."""

    def __post_init__(self) -> None:
        _check_name(self.name, "obstacle")
        object.__setattr__(self, "center", _vec(self.center, 3, f"box {self.name!r} center"))
        object.__setattr__(self, "quat", _unit_quat(self.quat, f"box {self.name!r}"))
        half = _vec(self.half_extents, 3, f"box {self.name!r} half_extents")
        if min(half) <= 0:
            raise SceneError(f"box {self.name!r} half_extents must be > 0, got {half}")
        object.__setattr__(self, "half_extents", half)


@dataclass(frozen=True, kw_only=True)
class Cylinder:
    """Capped cylinder obstacle whose axis is its local Z axis (USD: ``UsdGeom.Cylinder``)."""

    name: str
    """Prim name, relative to ``<root>/Obstacles``."""
    center: tuple[float, float, float]
    """Cylinder center (middle of the axis) [m]."""
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """Cylinder-to-world rotation (x, y, z, w); identity stands the cylinder upright."""
    radius: float
    """Radius [m] > 0."""
    half_height: float
    """Half length along the axis [m] > 0."""

    def __post_init__(self) -> None:
        _check_name(self.name, "obstacle")
        object.__setattr__(self, "center", _vec(self.center, 3, f"cylinder {self.name!r} center"))
        object.__setattr__(self, "quat", _unit_quat(self.quat, f"cylinder {self.name!r}"))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "half_height", float(self.half_height))
        if not (self.radius > 0 and self.half_height > 0):
            raise SceneError(f"cylinder {self.name!r} needs radius and half_height > 0")


@dataclass(frozen=True, kw_only=True, eq=False)
class MeshObstacle:
    """Static triangle mesh obstacle (USD: ``UsdGeom.Mesh``), already in world coordinates."""

    name: str
    """Prim name, relative to ``<root>/Obstacles``."""
    vertices: np.ndarray
    """[V, 3] float64 vertex positions [m] (read-only)."""
    indices: np.ndarray
    """[T * 3] int64 triangle vertex indices (read-only)."""

    def __post_init__(self) -> None:
        _check_name(self.name, "obstacle")
        vertices = np.asarray(self.vertices, dtype=np.float64)
        indices = np.asarray(self.indices, dtype=np.int64).reshape(-1)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.isfinite(vertices).all():
            raise SceneError(f"mesh {self.name!r} vertices must be a finite [V, 3] array, got {vertices.shape}")
        if len(indices) == 0 or len(indices) % 3:
            raise SceneError(f"mesh {self.name!r} needs a non-empty multiple of 3 indices, got {len(indices)}")
        if indices.min() < 0 or indices.max() >= len(vertices):
            raise SceneError(f"mesh {self.name!r} indices out of range [0, {len(vertices)})")
        object.__setattr__(self, "vertices", _readonly(vertices))
        object.__setattr__(self, "indices", _readonly(indices))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MeshObstacle):
            return NotImplemented
        return (self.name == other.name and np.array_equal(self.vertices, other.vertices)
                and np.array_equal(self.indices, other.indices))

    @property
    def triangles(self) -> np.ndarray:
        """[T, 3, 3] triangle corners [m]."""
        return self.vertices[self.indices.reshape(-1, 3)]


Obstacle = Box | Cylinder | MeshObstacle


def _unit_quat(quat: Sequence[float], what: str) -> tuple[float, float, float, float]:
    q = np.array(_vec(quat, 4, f"{what} quat"))
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise SceneError(f"{what} quat must be non-zero")
    q /= norm
    if q[3] < 0:
        q = -q
    return tuple(float(v) for v in q)


# --------------------------------------------------------------------------------------------------------------
# Planar areas (spawn and goal region shapes)


@dataclass(frozen=True, kw_only=True)
class Rectangle:
    """Rectangle in the ground plane, rotated by ``yaw`` about its center."""

    center: tuple[float, float]
    """Center (x, y) [m]."""
    half_size: tuple[float, float]
    """Half sizes along the rectangle's local x and y axes [m], >= 0 (0 makes a line or a point)."""
    yaw: float = 0.0
    """Rotation about +Z [rad], wrapped to [-pi, pi)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec(self.center, 2, "rectangle center"))
        half = _vec(self.half_size, 2, "rectangle half_size")
        if min(half) < 0:
            raise SceneError(f"rectangle half_size must be >= 0, got {half}")
        object.__setattr__(self, "half_size", half)
        object.__setattr__(self, "yaw", float(wrap_angle(float(self.yaw))))

    def _axes(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """[m, 2] world points in the rectangle frame [m]."""
        return (np.asarray(xy, dtype=np.float64) - self.center) @ self._axes()

    def to_world(self, uv: np.ndarray) -> np.ndarray:
        """[m, 2] rectangle-frame points in the world frame [m]."""
        return np.asarray(uv, dtype=np.float64) @ self._axes().T + self.center

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Bool [m]: points inside or on the boundary."""
        uv = np.abs(self.to_local(xy))
        eps = 1e-9
        return (uv[:, 0] <= self.half_size[0] + eps) & (uv[:, 1] <= self.half_size[1] + eps)

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """[count, 2] uniform random points [m]."""
        return self.to_world(rng.uniform(-1.0, 1.0, size=(count, 2)) * self.half_size)

    def probe(self, step: float) -> np.ndarray:
        """[k, 2] grid covering the rectangle, boundary included, at most ``step`` apart [m]."""
        us = np.linspace(-self.half_size[0], self.half_size[0], max(2, math.ceil(2 * self.half_size[0] / step) + 1))
        vs = np.linspace(-self.half_size[1], self.half_size[1], max(2, math.ceil(2 * self.half_size[1] / step) + 1))
        u, v = np.meshgrid(us, vs)
        return self.to_world(np.stack([u.ravel(), v.ravel()], axis=1))

    def nearest(self, xy: np.ndarray, inset: float) -> np.ndarray:
        """[m, 2] closest points of the rectangle shrunk by ``inset`` (at most half its size) [m]."""
        margin = np.minimum(inset, 0.5 * np.array(self.half_size))
        limit = np.array(self.half_size) - margin
        return self.to_world(np.clip(self.to_local(xy), -limit, limit))

    def center_point(self) -> np.ndarray:
        """[2] the rectangle center [m]."""
        return np.array(self.center)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo [2], hi [2]) [m]."""
        reach = np.abs(self._axes()) @ np.array(self.half_size)
        return np.array(self.center) - reach, np.array(self.center) + reach

    @property
    def area(self) -> float:
        """Area [m^2]."""
        return 4.0 * self.half_size[0] * self.half_size[1]


@dataclass(frozen=True, kw_only=True)
class Annulus:
    """Disc (``inner_radius`` = 0) or ring in the ground plane."""

    center: tuple[float, float]
    """Center (x, y) [m]."""
    outer_radius: float
    """Outer radius [m] > 0."""
    inner_radius: float = 0.0
    """Inner radius [m], 0 <= inner < outer."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec(self.center, 2, "annulus center"))
        object.__setattr__(self, "outer_radius", float(self.outer_radius))
        object.__setattr__(self, "inner_radius", float(self.inner_radius))
        if not (0.0 <= self.inner_radius < self.outer_radius):
            raise SceneError(f"annulus needs 0 <= inner_radius < outer_radius, got {self.inner_radius}, "
                             f"{self.outer_radius}")

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Bool [m]: points inside or on the boundary."""
        r = np.linalg.norm(np.asarray(xy, dtype=np.float64) - self.center, axis=1)
        eps = 1e-9
        return (r >= self.inner_radius - eps) & (r <= self.outer_radius + eps)

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """[count, 2] uniform random points [m]."""
        r = np.sqrt(rng.uniform(self.inner_radius ** 2, self.outer_radius ** 2, size=count))
        theta = rng.uniform(-np.pi, np.pi, size=count)
        return np.array(self.center) + np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)

    def probe(self, step: float) -> np.ndarray:
        """[k, 2] polar grid covering the annulus, both rims included, at most ``step`` apart [m]."""
        radii = np.linspace(self.inner_radius, self.outer_radius,
                            max(2, math.ceil((self.outer_radius - self.inner_radius) / step) + 1))
        pts = []
        for r in radii:
            count = max(1, math.ceil(2 * np.pi * r / step))
            theta = np.linspace(-np.pi, np.pi, count, endpoint=False)
            pts.append(np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1))
        return np.concatenate(pts) + np.array(self.center)

    def nearest(self, xy: np.ndarray, inset: float) -> np.ndarray:
        """[m, 2] closest points of the ring shrunk by ``inset`` (at most half its width) [m]."""
        rel = np.asarray(xy, dtype=np.float64) - self.center
        r = np.linalg.norm(rel, axis=1)
        direction = np.where(r[:, None] > 1e-9, rel / np.maximum(r, 1e-9)[:, None], np.array([1.0, 0.0]))
        margin = min(inset, 0.5 * (self.outer_radius - self.inner_radius))
        target = np.clip(r, self.inner_radius + margin, self.outer_radius - margin)
        return np.array(self.center) + direction * target[:, None]

    def center_point(self) -> np.ndarray:
        """[2] the disc center [m]; a ring with a hole has none inside it."""
        if self.inner_radius > 0:
            raise SceneError("the 'center' goal point of a ring (inner_radius > 0) is not inside the ring")
        return np.array(self.center)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo [2], hi [2]) [m]."""
        return np.array(self.center) - self.outer_radius, np.array(self.center) + self.outer_radius

    @property
    def area(self) -> float:
        """Area [m^2]."""
        return math.pi * (self.outer_radius ** 2 - self.inner_radius ** 2)


@dataclass(frozen=True, kw_only=True)
class PointSet:
    """Explicit list of positions; as a goal, the union of discs of ``radius`` around them."""

    points: tuple[tuple[float, float], ...]
    """Positions (x, y) [m], in order (spawn regions hand them out in this order under the ``first`` rule)."""
    radius: float = 0.5
    """Goal tolerance around each point [m] > 0 (unused for spawning)."""

    def __post_init__(self) -> None:
        pts = tuple(_vec(p, 2, "point") for p in self.points)
        if not pts:
            raise SceneError("a point set needs at least one point")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "radius", float(self.radius))
        if not self.radius > 0:
            raise SceneError(f"point set radius must be > 0, got {self.radius}")

    @cached_property
    def array(self) -> np.ndarray:
        """[P, 2] the points [m]."""
        return _readonly(np.array(self.points, dtype=np.float64))

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Bool [m]: points within ``radius`` of any listed point."""
        xy = np.asarray(xy, dtype=np.float64)
        d2 = ((xy[:, None, :] - self.array[None]) ** 2).sum(-1)
        return d2.min(axis=1) <= self.radius ** 2 + 1e-12

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """[count, 2] listed points drawn with replacement [m]."""
        return self.array[rng.integers(0, len(self.points), size=count)]

    def probe(self, step: float) -> np.ndarray:
        """[P, 2] the listed points [m] (a spawn point set is checked point by point)."""
        return self.array.copy()

    def nearest(self, xy: np.ndarray, inset: float) -> np.ndarray:
        """[m, 2] the listed point nearest to each query [m]."""
        d2 = ((np.asarray(xy, dtype=np.float64)[:, None, :] - self.array[None]) ** 2).sum(-1)
        return self.array[d2.argmin(axis=1)]

    def center_point(self) -> np.ndarray:
        """Not defined for a point set."""
        raise SceneError("the 'center' goal point is not defined for a point set")

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo [2], hi [2]) [m], including the goal radius."""
        return self.array.min(axis=0) - self.radius, self.array.max(axis=0) + self.radius

    @property
    def area(self) -> float:
        """Number of points times the area of one goal disc [m^2] (an upper bound)."""
        return len(self.points) * math.pi * self.radius ** 2


Area = Rectangle | Annulus | PointSet


# --------------------------------------------------------------------------------------------------------------
# Regions


@dataclass(frozen=True, kw_only=True)
class GoalRegion:
    """Where a group of robots has to go. Success: the robot's base (x, y) lies inside ``area``."""

    name: str
    """Prim name, relative to ``<root>/Goals``."""
    area: Area
    """Region shape."""
    goal_point: GoalPointRule = "random"
    """Which point of the region a robot steers to: uniform ``random``; ``nearest`` to its spawn, inset by
    GOAL_INSET; the region's ``center``. A point-set goal paired with a point-set spawn of equal length gives
    robot k of the spawn point k of the goal under ``random``."""

    def __post_init__(self) -> None:
        _check_name(self.name, "goal region")
        if self.goal_point not in _GOAL_POINT_RULES:
            raise SceneError(f"goal region {self.name!r}: goal_point must be one of {_GOAL_POINT_RULES}")
        if self.goal_point == "center":
            self.area.center_point()


@dataclass(frozen=True, kw_only=True)
class SpawnRegion:
    """Where a group of robots starts; the group index of a robot is the index of its spawn region."""

    name: str
    """Prim name, relative to ``<root>/Spawns``."""
    area: Area
    """Region shape; every point of it must be SPAWN_CLEARANCE from static geometry."""
    goal: str
    """Name of the goal region of this group (USD: relationship ``warpswarm:goal``)."""
    share: float = 1.0
    """Weight of this region when robots are split across regions (largest remainder) [-], > 0."""
    count: int | None = None
    """Exact robot count, overriding ``share``; None lets ``share`` decide."""
    heading: HeadingRule = "goal"
    """Initial yaw: toward the target direction (``goal``), ``fixed`` at ``heading_yaw``, or uniform ``random``."""
    heading_yaw: float = 0.0
    """Initial yaw for ``heading='fixed'`` [rad]."""
    target: TargetRule = "goal"
    """Target velocity direction: live toward the goal point (``goal``), frozen at the spawn-to-goal direction
    (``initial``), or ``fixed`` at ``target_yaw``."""
    target_yaw: float = 0.0
    """Target velocity direction for ``target='fixed'`` [rad]."""
    pick: PickRule = "first"
    """Point-set spawns only: hand out the points in listed order (``first``) or a random subset (``random``)."""

    def __post_init__(self) -> None:
        _check_name(self.name, "spawn region")
        object.__setattr__(self, "share", float(self.share))
        object.__setattr__(self, "heading_yaw", float(wrap_angle(float(self.heading_yaw))))
        object.__setattr__(self, "target_yaw", float(wrap_angle(float(self.target_yaw))))
        if not self.share > 0:
            raise SceneError(f"spawn region {self.name!r}: share must be > 0, got {self.share}")
        if self.count is not None:
            object.__setattr__(self, "count", int(self.count))
            if self.count < 0:
                raise SceneError(f"spawn region {self.name!r}: count must be >= 0, got {self.count}")
        for value, allowed, what in ((self.heading, _HEADING_RULES, "heading"), (self.target, _TARGET_RULES, "target"),
                                     (self.pick, _PICK_RULES, "pick")):
            if value not in allowed:
                raise SceneError(f"spawn region {self.name!r}: {what} must be one of {allowed}, got {value!r}")


# --------------------------------------------------------------------------------------------------------------
# Episodes and static primitives


@dataclass(frozen=True, kw_only=True, eq=False)
class Episode:
    """Initial conditions of one episode for n robots (arrays are read-only)."""

    spawn_xy: np.ndarray
    """[n, 2] float64 base positions [m]."""
    spawn_yaw: np.ndarray
    """[n] float64 initial yaw [rad]."""
    goal_xy: np.ndarray
    """[n, 2] float64 goal point inside the robot's goal region [m]; the target velocity points at it."""
    group: np.ndarray
    """[n] int64 spawn-region index."""
    slot: np.ndarray
    """[n] int64 index into a point-set spawn region's points, -1 for other regions."""
    target_fixed: np.ndarray
    """[n] bool: the target direction is ``target_dir`` for the whole episode (else it tracks ``goal_xy``)."""
    target_dir: np.ndarray
    """[n, 2] float64 unit target direction at spawn."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _readonly(getattr(self, f.name)))

    @property
    def n_robots(self) -> int:
        """Number of robots."""
        return int(self.spawn_xy.shape[0])

    def target_direction(self, xy: np.ndarray) -> np.ndarray:
        """Unit target velocity directions at the robots' current positions.

        Args:
            xy: [n, 2] current base positions [m].

        Returns:
            [n, 2] unit vectors: ``target_dir`` where fixed, else toward ``goal_xy`` (``target_dir`` once there).
        """
        delta = self.goal_xy - np.asarray(xy, dtype=np.float64)
        dist = np.linalg.norm(delta, axis=1, keepdims=True)
        toward = np.where(dist > 1e-9, delta / np.maximum(dist, 1e-9), self.target_dir)
        return np.where(self.target_fixed[:, None], self.target_dir, toward)


@dataclass(frozen=True, kw_only=True, eq=False)
class StaticPrimitives:
    """Static geometry as flat arrays for kernels and for Newton static shapes (float32 / int32)."""

    box_centers: np.ndarray
    """[B, 3] [m]."""
    box_quats: np.ndarray
    """[B, 4] (x, y, z, w)."""
    box_half_extents: np.ndarray
    """[B, 3] [m]."""
    cylinder_centers: np.ndarray
    """[C, 3] [m]."""
    cylinder_quats: np.ndarray
    """[C, 4] (x, y, z, w); the cylinder axis is the rotated local Z axis."""
    cylinder_radii: np.ndarray
    """[C] [m]."""
    cylinder_half_heights: np.ndarray
    """[C] [m]."""
    mesh_vertices: np.ndarray
    """[V, 3] all mesh obstacles merged into one triangle mesh [m]."""
    mesh_indices: np.ndarray
    """[T * 3] triangle vertex indices into ``mesh_vertices``."""


# --------------------------------------------------------------------------------------------------------------
# Scene


@dataclass(frozen=True, kw_only=True)
class Scene:
    """A navigation task: static geometry on flat ground (z = 0), spawn regions and their goal regions."""

    name: str
    """Scene name (file stem of its ``.usda``)."""
    description: str = ""
    """One-paragraph description."""
    obstacles: tuple[Obstacle, ...] = ()
    """Static collision geometry (the ground plane is implicit)."""
    spawns: tuple[SpawnRegion, ...]
    """Spawn regions; index = robot group."""
    goals: tuple[GoalRegion, ...]
    """Goal regions."""
    horizon: float = 20.0
    """Episode length [s]."""
    target_speed: float = 1.0
    """Target speed [m/s]."""
    max_robots: int
    """Most robots the scene is meant for (must fit at SPAWN_SPACING)."""
    default_robots: int
    """Robot count of the scene's paper experiment."""
    eval_counts: tuple[int, ...] = field(default=())
    """Robot counts of the paper's sweep over this scene (empty when it used one count)."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise SceneError("a scene needs a non-empty name")
        for attr in ("obstacles", "spawns", "goals"):
            object.__setattr__(self, attr, tuple(getattr(self, attr)))
        object.__setattr__(self, "eval_counts", tuple(int(c) for c in self.eval_counts))
        object.__setattr__(self, "horizon", float(self.horizon))
        object.__setattr__(self, "target_speed", float(self.target_speed))
        object.__setattr__(self, "max_robots", int(self.max_robots))
        object.__setattr__(self, "default_robots", int(self.default_robots))
        if not self.spawns:
            raise SceneError(f"scene {self.name!r} has no spawn region")
        if not self.goals:
            raise SceneError(f"scene {self.name!r} has no goal region")
        for items, what in ((self.obstacles, "obstacle"), (self.spawns, "spawn region"), (self.goals, "goal region")):
            names = [item.name for item in items]
            dupes = sorted({n for n in names if names.count(n) > 1})
            if dupes:
                raise SceneError(f"scene {self.name!r}: duplicate {what} names {dupes}")
        goal_names = [g.name for g in self.goals]
        for spawn in self.spawns:
            if spawn.goal not in goal_names:
                raise SceneError(f"scene {self.name!r}: spawn region {spawn.name!r} refers to unknown goal region "
                                 f"{spawn.goal!r} (known: {goal_names})")
        if not (self.horizon > 0 and self.target_speed > 0):
            raise SceneError(f"scene {self.name!r}: horizon and target_speed must be > 0")
        if not 1 <= self.default_robots <= self.max_robots:
            raise SceneError(f"scene {self.name!r}: need 1 <= defaultRobots ({self.default_robots}) <= maxRobots "
                             f"({self.max_robots})")
        too_many = [c for c in self.eval_counts if not 1 <= c <= self.max_robots]
        if too_many:
            raise SceneError(f"scene {self.name!r}: eval counts {too_many} outside [1, maxRobots={self.max_robots}]")

    # ---- lookups

    @cached_property
    def goal_index(self) -> np.ndarray:
        """[n_groups] int64: goal-region index of each spawn region (group)."""
        names = [g.name for g in self.goals]
        return _readonly(np.array([names.index(s.goal) for s in self.spawns], dtype=np.int64))

    @cached_property
    def _geometry(self):
        from warpswarm.scenes.sampling import ObstacleIndex

        return ObstacleIndex(self.obstacles)

    # ---- geometry queries

    def clearance(self, xy: np.ndarray, cap: float = 2.0) -> np.ndarray:
        """Distance from each robot column (base (x, y), heights ROBOT_BAND_HEIGHTS) to static geometry.

        Args:
            xy: [m, 2] positions [m].
            cap: distances beyond this are reported as ``cap`` [m].

        Returns:
            [m] float64 distances [m], 0 inside geometry.
        """
        return self._geometry.clearance(np.asarray(xy, dtype=np.float64).reshape(-1, 2), cap)[0]

    def in_goal(self, xy: np.ndarray, group: np.ndarray) -> np.ndarray:
        """Success test: is each robot's base (x, y) inside the goal region of its group.

        Args:
            xy: [n, 2] base positions [m].
            group: [n] spawn-region index of each robot.

        Returns:
            [n] bool.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        goal = self.goal_index[np.asarray(group, dtype=np.int64).reshape(-1)]
        out = np.zeros(len(xy), dtype=bool)
        for index, region in enumerate(self.goals):
            mask = goal == index
            if mask.any():
                out[mask] = region.area.contains(xy[mask])
        return out

    def static_primitives(self) -> StaticPrimitives:
        """The static obstacles as flat float32/int32 arrays (boxes, cylinders, one merged mesh)."""
        boxes = [o for o in self.obstacles if isinstance(o, Box)]
        cylinders = [o for o in self.obstacles if isinstance(o, Cylinder)]
        meshes = [o for o in self.obstacles if isinstance(o, MeshObstacle)]
        f32 = np.float32
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
        return StaticPrimitives(
            box_centers=np.array([b.center for b in boxes], dtype=f32).reshape(-1, 3),
            box_quats=np.array([b.quat for b in boxes], dtype=f32).reshape(-1, 4),
            box_half_extents=np.array([b.half_extents for b in boxes], dtype=f32).reshape(-1, 3),
            cylinder_centers=np.array([c.center for c in cylinders], dtype=f32).reshape(-1, 3),
            cylinder_quats=np.array([c.quat for c in cylinders], dtype=f32).reshape(-1, 4),
            cylinder_radii=np.array([c.radius for c in cylinders], dtype=f32),
            cylinder_half_heights=np.array([c.half_height for c in cylinders], dtype=f32),
            mesh_vertices=np.concatenate([m.vertices for m in meshes] or [np.zeros((0, 3))]).astype(f32),
            mesh_indices=np.concatenate([m.indices + off for m, off in zip(meshes, offsets)]
                                        or [np.zeros(0, dtype=np.int64)]).astype(np.int32),
        )

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo [3], hi [3]) [m] of all obstacles and regions (regions lie at z = 0)."""
        lo, hi = [], []
        if self.obstacles:
            lo.append(self._geometry.aabb_lo.min(axis=0))
            hi.append(self._geometry.aabb_hi.max(axis=0))
        for region in (*self.spawns, *self.goals):
            region_lo, region_hi = region.area.aabb()
            lo.append(np.append(region_lo, 0.0))
            hi.append(np.append(region_hi, 0.0))
        return np.min(lo, axis=0), np.max(hi, axis=0)

    # ---- validation and spawning

    def spawn_capacity(self) -> dict[str, int]:
        """Robots each spawn region holds at SPAWN_SPACING and SPAWN_CLEARANCE (best hexagonal packing found;
        the listed points for a point set)."""
        return {name: len(sites) for name, sites in self._spawn_sites.items()}

    @cached_property
    def _spawn_sites(self) -> dict[str, np.ndarray]:
        from warpswarm.scenes.sampling import spawn_sites

        return {s.name: spawn_sites(self, s) for s in self.spawns}

    def validate(self, n_robots: int | None = None, *, labels: Mapping[str, str] | None = None) -> None:
        """Geometric checks: spawn regions clear of geometry, point sets spaced, maxRobots (and n) spawnable.

        Args:
            n_robots: also check that this many robots can be spawned.
            labels: ``"obstacle:<name>"`` / ``"spawn:<name>"`` -> text naming the prim in error messages.

        Raises:
            SceneError: naming the offending region and prim, or the robot counts.
        """
        from warpswarm.scenes.sampling import check_spawn_regions

        check_spawn_regions(self, labels or {})
        self.allocate(self.max_robots)
        if n_robots is not None:
            self.allocate(n_robots)

    def allocate(self, n_robots: int) -> np.ndarray:
        """Split n robots across the spawn regions (pinned counts, then shares by largest remainder, capped).

        Args:
            n_robots: total robots.

        Returns:
            [n_groups] int64 robots per spawn region.

        Raises:
            SceneError: n > maxRobots, or more robots than the regions hold at SPAWN_SPACING.
        """
        from warpswarm.scenes.sampling import allocate

        return allocate(self, n_robots)

    def sample_episode(self, n_robots: int, rng: np.random.Generator) -> Episode:
        """Spawn n robots (>= SPAWN_SPACING apart, >= SPAWN_CLEARANCE from geometry) and draw their goals.

        Args:
            n_robots: number of robots.
            rng: random generator.

        Returns:
            The episode; robots are ordered by group.
        """
        from warpswarm.scenes.sampling import sample_episode

        return sample_episode(self, n_robots, rng)

    def resample(self, episode: Episode, indices: np.ndarray, rng: np.random.Generator,
                 occupied_xy: np.ndarray) -> Episode:
        """Respawn some robots of an episode (per-robot reset): new spawn, heading and goal in their group.

        Args:
            episode: the current episode.
            indices: robots to reset.
            rng: random generator.
            occupied_xy: [m, 2] positions the new spawns must keep SPAWN_SPACING from, normally the current
                positions of all robots; when m equals the episode's robot count the rows of ``indices`` are
                ignored (those robots are the ones being moved).

        Returns:
            A new episode equal to ``episode`` except for the rows of ``indices``.

        Raises:
            SceneError: a group has no free room for its reset robots right now.
        """
        from warpswarm.scenes.sampling import resample

        return resample(self, episode, indices, rng, occupied_xy)

    def allclose(self, other: Scene, atol: float = 1e-6) -> bool:
        """Equality with floats within ``atol`` (angles modulo 2 pi, quaternions up to sign)."""
        return _close(self, other, atol, "")


def _close(a: object, b: object, atol: float, key: str) -> bool:
    if type(a) is not type(b):
        return False
    if dataclasses.is_dataclass(a):
        return all(_close(getattr(a, f.name), getattr(b, f.name), atol, f.name) for f in dataclasses.fields(a))
    if isinstance(a, np.ndarray):
        if a.shape != b.shape:
            return False
        return bool(np.array_equal(a, b)) if a.dtype.kind in "iub" else bool(np.allclose(a, b, rtol=0, atol=atol))
    if isinstance(a, tuple):
        if len(a) != len(b):
            return False
        if key == "quat":
            qa, qb = np.array(a), np.array(b)
            return bool(min(np.abs(qa - qb).max(), np.abs(qa + qb).max()) <= atol)
        return all(_close(x, y, atol, key) for x, y in zip(a, b))
    if isinstance(a, float):
        if key.endswith("yaw"):
            return abs(float(wrap_angle(a - b))) <= atol
        return abs(a - b) <= atol
    return a == b

