# SPDX-License-Identifier: Apache-2.0
"""Depth sensor for every robot of every environment, ray-traced by one Warp kernel.

:class:`DepthSensor` reads the robots' collision primitives from a Newton model (trunk box, head cylinder and
sphere, hip and calf cylinders, thigh boxes, foot spheres), takes the static geometry of each environment as
:class:`EnvGeometry`, and renders ``[n_robots, H, W]`` float32 depth images into one preallocated
``wp.array`` with :mod:`warpswarm_kernels.raycast`. A frame is a refit of the robot BVH plus one ray-casting
launch (plus one one-thread launch that advances the noise seed when noise is on): no allocation and no host
round trip, so :meth:`DepthSensor.render` can be captured in a CUDA graph together with the simulation step. On the
CPU, where a Warp kernel runs on one core, the launch is split into slices of the robots cast from several threads
(``cpu_threads``; same images).

:func:`render_reference_numpy` is an independent, brute-force float64 renderer of the same scene (no BVH,
no noise) that the tests compare against.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import warp as wp
import warpswarm_kernels.raycast as rc

from warpswarm.camera import CameraConfig

if TYPE_CHECKING:
    import newton

    from warpswarm.scenes import StaticPrimitives

BLOCK_DIM = 128
"""Default CUDA block size of the ray-casting launch (divergent BVH traversal favours small blocks)."""

__all__ = [
    "DepthSensor",
    "PrimitiveTable",
    "EnvGeometry",
    "render_reference_numpy",
    "static_from_model",
]


def _usable_cores() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _f64(value, shape_tail: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        arr = arr.reshape((0, *shape_tail))
    if arr.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape [n, {', '.join(map(str, shape_tail))}], got {arr.shape}")
    return arr


def _unit_quats(q: np.ndarray, name: str) -> np.ndarray:
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    if np.any(norm < 1e-6):
        raise ValueError(f"{name} holds a zero quaternion")
    return q / norm


def _empty(*tail: int) -> np.ndarray:
    return np.zeros((0, *tail))


@dataclass(frozen=True, kw_only=True)
class EnvGeometry:
    """Static geometry of one environment, in that environment's frame; ``origin`` places it in the world.

    The sensor-side form of a scene's :class:`warpswarm.scenes.StaticPrimitives` (see :meth:`from_scene`)
    plus what a scene leaves implicit (the ground plane, the environment's offset) and static spheres.

    Everything is shifted by ``origin`` (the ground height included), so environments laid out side by side
    pass their offset here, and environments that overlap in space pass the same origin: robots only ever see
    their own environment's geometry either way. Quaternions are ``xyzw``; arrays may be empty.
    """

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Offset of the environment frame in the world [m]."""
    ground_height: float | None = 0.0
    """Height of a horizontal ground plane in the environment frame [m], None for no ground."""
    box_pos: np.ndarray = field(default_factory=lambda: _empty(3))
    """Box centres [n_boxes, 3] [m]."""
    box_quat: np.ndarray = field(default_factory=lambda: _empty(4))
    """Box orientations [n_boxes, 4] (xyzw)."""
    box_half: np.ndarray = field(default_factory=lambda: _empty(3))
    """Box half extents [n_boxes, 3] [m]."""
    cylinder_pos: np.ndarray = field(default_factory=lambda: _empty(3))
    """Cylinder centres [n_cyl, 3] [m]."""
    cylinder_quat: np.ndarray = field(default_factory=lambda: _empty(4))
    """Cylinder orientations [n_cyl, 4] (xyzw); the axis is the local z axis."""
    cylinder_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Cylinder radii [n_cyl] [m]."""
    cylinder_half_height: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Cylinder half heights along the axis [n_cyl] [m]."""
    sphere_pos: np.ndarray = field(default_factory=lambda: _empty(3))
    """Sphere centres [n_spheres, 3] [m]."""
    sphere_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Sphere radii [n_spheres] [m]."""
    mesh_vertices: np.ndarray = field(default_factory=lambda: _empty(3))
    """Triangle-mesh vertices [n_vertices, 3] [m] (all meshes of the environment merged)."""
    mesh_triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int32))
    """Vertex indices of each triangle [n_triangles, 3]."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "box_pos", _f64(self.box_pos, (3,), "box_pos"))
        set_(self, "box_quat", _unit_quats(_f64(self.box_quat, (4,), "box_quat"), "box_quat"))
        set_(self, "box_half", _f64(self.box_half, (3,), "box_half"))
        set_(self, "cylinder_pos", _f64(self.cylinder_pos, (3,), "cylinder_pos"))
        set_(self, "cylinder_quat", _unit_quats(_f64(self.cylinder_quat, (4,), "cylinder_quat"), "cylinder_quat"))
        set_(self, "cylinder_radius", np.asarray(self.cylinder_radius, dtype=np.float64).reshape(-1))
        set_(self, "cylinder_half_height", np.asarray(self.cylinder_half_height, dtype=np.float64).reshape(-1))
        set_(self, "sphere_pos", _f64(self.sphere_pos, (3,), "sphere_pos"))
        set_(self, "sphere_radius", np.asarray(self.sphere_radius, dtype=np.float64).reshape(-1))
        set_(self, "mesh_vertices", _f64(self.mesh_vertices, (3,), "mesh_vertices"))
        tris = np.asarray(self.mesh_triangles, dtype=np.int32)
        set_(self, "mesh_triangles", tris.reshape(0, 3) if tris.size == 0 else tris)
        n_box, n_cyl, n_sph = len(self.box_pos), len(self.cylinder_pos), len(self.sphere_pos)
        if len(self.box_quat) != n_box or len(self.box_half) != n_box:
            raise ValueError("box_pos, box_quat and box_half must have the same length")
        if len(self.cylinder_quat) != n_cyl or len(self.cylinder_radius) != n_cyl:
            raise ValueError("cylinder arrays must have the same length")
        if len(self.cylinder_half_height) != n_cyl:
            raise ValueError("cylinder arrays must have the same length")
        if len(self.sphere_radius) != n_sph:
            raise ValueError("sphere_pos and sphere_radius must have the same length")
        if self.mesh_triangles.shape[1:] != (3,):
            raise ValueError("mesh_triangles must have shape [n, 3]")
        if self.mesh_triangles.size and (
            self.mesh_triangles.min() < 0 or self.mesh_triangles.max() >= len(self.mesh_vertices)
        ):
            raise ValueError("mesh_triangles index outside mesh_vertices")

    @classmethod
    def from_scene(
        cls, prims: StaticPrimitives | None, origin: Sequence[float] = (0.0, 0.0, 0.0), ground_height: float = 0.0
    ) -> EnvGeometry:
        """One environment from a scene's flat arrays (``Scene.static_primitives()``; None for no obstacles).

        Args:
            prims: the scene's static primitives in the environment frame, or None.
            origin: environment offset in the world [m] (``SwarmLayout.env_origin[e]``).
            ground_height: ground height in the environment frame [m] (scenes stand on z = 0).
        """
        origin = tuple(float(x) for x in origin)
        if prims is None:
            return cls(origin=origin, ground_height=ground_height)
        return cls(
            origin=origin,
            ground_height=ground_height,
            box_pos=prims.box_centers,
            box_quat=prims.box_quats,
            box_half=prims.box_half_extents,
            cylinder_pos=prims.cylinder_centers,
            cylinder_quat=prims.cylinder_quats,
            cylinder_radius=prims.cylinder_radii,
            cylinder_half_height=prims.cylinder_half_heights,
            mesh_vertices=prims.mesh_vertices,
            mesh_triangles=np.asarray(prims.mesh_indices, dtype=np.int32).reshape(-1, 3),
        )

    def table(self, env: int) -> PrimitiveTable:
        """This environment's analytic primitives in world coordinates, tagged with ``env``."""
        origin = np.asarray(self.origin, dtype=np.float64)
        n_box, n_cyl, n_sph = len(self.box_pos), len(self.cylinder_pos), len(self.sphere_pos)
        sizes = np.zeros((n_box + n_cyl + n_sph, 3))
        sizes[:n_box] = self.box_half
        sizes[n_box : n_box + n_cyl, 0] = self.cylinder_radius
        sizes[n_box : n_box + n_cyl, 1] = self.cylinder_half_height
        sizes[n_box + n_cyl :, 0] = self.sphere_radius
        sphere_quat = np.tile([0.0, 0.0, 0.0, 1.0], (n_sph, 1))
        n = len(sizes)
        return PrimitiveTable(
            kind=np.concatenate(
                [np.full(n_box, rc.PRIM_BOX), np.full(n_cyl, rc.PRIM_CYLINDER), np.full(n_sph, rc.PRIM_SPHERE)]
            ),
            body=np.full(n, -1),
            local_pos=np.concatenate([self.box_pos, self.cylinder_pos, self.sphere_pos]) + origin,
            local_quat=np.concatenate([self.box_quat, self.cylinder_quat, sphere_quat]),
            size=sizes,
            owner=np.full(n, rc.NO_OWNER),
            env=np.full(n, env),
        )


@dataclass(frozen=True, kw_only=True)
class PrimitiveTable:
    """Analytic primitives as host arrays (one row each); the layout the ray-casting kernels read.

    A primitive with ``body >= 0`` sits at ``local_pos, local_quat`` in that body's frame; with ``body == -1``
    those are world coordinates. ``kind`` is one of ``warpswarm_kernels.raycast.PRIM_*``; ``size`` follows
    the raycast module's convention (sphere ``r``; box half extents; cylinder/capsule ``r, half_height``).
    """

    kind: np.ndarray
    """Primitive type [n] int32."""
    body: np.ndarray
    """Body index into ``body_q`` [n] int32, -1 for world-fixed."""
    local_pos: np.ndarray
    """Position in the body (or world) frame [n, 3] [m]."""
    local_quat: np.ndarray
    """Orientation in the body (or world) frame [n, 4] (xyzw)."""
    size: np.ndarray
    """Sizes [n, 3] [m]."""
    owner: np.ndarray
    """Robot that owns the primitive and never sees it [n] int32, -1 for static geometry."""
    env: np.ndarray
    """Environment id [n] int32."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "kind", np.asarray(self.kind, dtype=np.int32).reshape(-1))
        n = len(self.kind)
        set_(self, "body", np.asarray(self.body, dtype=np.int32).reshape(n))
        set_(self, "local_pos", np.asarray(self.local_pos, dtype=np.float64).reshape(n, 3))
        set_(self, "local_quat", np.asarray(self.local_quat, dtype=np.float64).reshape(n, 4))
        set_(self, "size", np.asarray(self.size, dtype=np.float64).reshape(n, 3))
        set_(self, "owner", np.asarray(self.owner, dtype=np.int32).reshape(n))
        set_(self, "env", np.asarray(self.env, dtype=np.int32).reshape(n))

    def __len__(self) -> int:
        return len(self.kind)

    @staticmethod
    def concatenate(tables: Sequence[PrimitiveTable]) -> PrimitiveTable:
        """Rows of all ``tables`` in order."""
        names = ("kind", "body", "local_pos", "local_quat", "size", "owner", "env")
        if not tables:
            return PrimitiveTable(**{k: np.zeros((0, 4) if k == "local_quat" else 0) for k in names})
        return PrimitiveTable(**{k: np.concatenate([getattr(t, k) for t in tables]) for k in names})


def static_from_model(model: newton.Model, n_envs: int | None = None) -> list[EnvGeometry]:
    """Static shapes of a Newton model (``shape_body == -1``) as one :class:`EnvGeometry` per world.

    Boxes, spheres, cylinders (no barrel), meshes and horizontal planes are read; sites are skipped.
    Global shapes (``shape_world == -1``) go into every environment. Capsules are not a static type of
    :class:`EnvGeometry` and raise, as do other shape types, rather than silently leaving holes.

    Args:
        model: finalized Newton model.
        n_envs: number of environments, default ``max(model.world_count, 1)``.

    Returns:
        ``n_envs`` static sets in world coordinates (``origin`` zero).
    """
    import newton  # noqa: PLC0415

    n_envs = max(int(model.world_count), 1) if n_envs is None else int(n_envs)
    shape_type = model.shape_type.numpy()
    shape_body = model.shape_body.numpy()
    shape_world = model.shape_world.numpy()
    shape_flags = model.shape_flags.numpy()
    shape_scale = model.shape_scale.numpy().astype(np.float64)
    shape_xform = model.shape_transform.numpy().astype(np.float64)
    per_env: list[dict[str, list]] = [
        {k: [] for k in ("box", "cyl", "sph", "verts", "tris", "ground")} for _ in range(n_envs)
    ]
    for s in np.flatnonzero(shape_body == -1):
        if shape_flags[s] & int(newton.ShapeFlags.SITE):
            continue
        envs = range(n_envs) if shape_world[s] < 0 else [int(shape_world[s])]
        pos, quat, scale = shape_xform[s, :3], shape_xform[s, 3:], shape_scale[s]
        geo = newton.GeoType(int(shape_type[s]))
        if geo == newton.GeoType.BOX:
            entry, key = (pos, quat, scale.copy()), "box"
        elif geo == newton.GeoType.SPHERE:
            entry, key = (pos, scale[0]), "sph"
        elif geo == newton.GeoType.CYLINDER and scale[2] == 0.0:
            entry, key = (pos, quat, scale[0], scale[1]), "cyl"
        elif geo == newton.GeoType.PLANE:
            normal = _quat_rotate(quat[None], np.array([[0.0, 0.0, 1.0]]))[0]
            if not np.allclose(normal, [0.0, 0.0, 1.0], atol=1e-6):
                raise ValueError(f"shape {s}: only horizontal ground planes are supported, normal {normal}")
            entry, key = float(pos[2]), "ground"
        elif geo == newton.GeoType.MESH:
            src = model.shape_source[s]
            verts = np.asarray(src.vertices, dtype=np.float64) * scale[None, :]
            verts = _quat_rotate(np.broadcast_to(quat, (len(verts), 4)), verts) + pos
            entry, key = (verts, np.asarray(src.indices, dtype=np.int32).reshape(-1, 3)), "mesh"
        else:
            raise ValueError(f"static shape {s} ({model.shape_label[s]}): unsupported type {geo.name}")
        for e in envs:
            if key == "mesh":
                offset = sum(len(v) for v in per_env[e]["verts"])
                per_env[e]["verts"].append(entry[0])
                per_env[e]["tris"].append(entry[1] + offset)
            else:
                per_env[e][key].append(entry)
    out = []
    for e in range(n_envs):
        d = per_env[e]
        box, cyl, sph = d["box"], d["cyl"], d["sph"]
        out.append(
            EnvGeometry(
                ground_height=max(d["ground"]) if d["ground"] else None,
                box_pos=[b[0] for b in box],
                box_quat=[b[1] for b in box],
                box_half=[b[2] for b in box],
                cylinder_pos=[c[0] for c in cyl],
                cylinder_quat=[c[1] for c in cyl],
                cylinder_radius=[c[2] for c in cyl],
                cylinder_half_height=[c[3] for c in cyl],
                sphere_pos=[p[0] for p in sph],
                sphere_radius=[p[1] for p in sph],
                mesh_vertices=np.concatenate(d["verts"]) if d["verts"] else _empty(3),
                mesh_triangles=np.concatenate(d["tris"]) if d["tris"] else np.zeros((0, 3), dtype=np.int32),
            )
        )
    return out


def robot_primitives_from_model(
    model: newton.Model, robot_of_body: np.ndarray, robot_env: np.ndarray
) -> PrimitiveTable:
    """Collision primitives of the robots' bodies in a Newton model, in body frames.

    Shapes on bodies with ``robot_of_body >= 0`` that collide with shapes are taken (sites and visual-only
    shapes are not); spheres, boxes, cylinders (no barrel) and capsules are supported, anything else raises.

    Args:
        model: finalized Newton model.
        robot_of_body: [body_count] robot index of each body, -1 for bodies of no robot.
        robot_env: [n_robots] environment of each robot.

    Returns:
        The table, ``owner`` = robot index, ``env`` = that robot's environment.
    """
    import newton  # noqa: PLC0415

    kinds = {
        newton.GeoType.SPHERE: rc.PRIM_SPHERE,
        newton.GeoType.BOX: rc.PRIM_BOX,
        newton.GeoType.CYLINDER: rc.PRIM_CYLINDER,
        newton.GeoType.CAPSULE: rc.PRIM_CAPSULE,
    }
    shape_type = model.shape_type.numpy()
    shape_body = model.shape_body.numpy()
    shape_flags = model.shape_flags.numpy()
    shape_scale = model.shape_scale.numpy().astype(np.float64)
    shape_xform = model.shape_transform.numpy().astype(np.float64)
    collide = int(newton.ShapeFlags.COLLIDE_SHAPES)
    site = int(newton.ShapeFlags.SITE)
    on_robot = (shape_body >= 0) & (robot_of_body[np.maximum(shape_body, 0)] >= 0)
    picked = np.flatnonzero(on_robot & ((shape_flags & collide) != 0) & ((shape_flags & site) == 0))
    kind = np.empty(len(picked), dtype=np.int32)
    for i, s in enumerate(picked):
        geo = newton.GeoType(int(shape_type[s]))
        if geo not in kinds or (geo == newton.GeoType.CYLINDER and shape_scale[s, 2] != 0.0):
            raise ValueError(f"robot shape {s} ({model.shape_label[s]}): unsupported type {geo.name}")
        kind[i] = kinds[geo]
    owner = robot_of_body[shape_body[picked]]
    return PrimitiveTable(
        kind=kind,
        body=shape_body[picked],
        local_pos=shape_xform[picked, :3],
        local_quat=shape_xform[picked, 3:],
        size=shape_scale[picked],
        owner=owner,
        env=robot_env[owner],
    )


class DepthSensor:
    """Forward depth camera on every robot; all cameras of all environments rendered in one launch.

    Robots see the ground, the static primitives and meshes of their own environment, and the collision
    primitives of the other robots of their environment, never their own. Robot primitives live in a BVH
    grouped by environment that :meth:`render` refits from ``state.body_q``; static geometry has its own BVH,
    built once.

    Example::

        sensor = DepthSensor(model, trunk_bodies, robot_env, robot_of_body, static, camera=CameraConfig())
        depth = sensor.render(state)          # wp.array [n_robots, 12, 16] float32 [m]
        obs = wp.to_torch(depth)              # zero copy

    Args:
        model: finalized Newton model holding the robots (their shapes give the primitives others see).
        robot_bodies: [n_robots] body index of each robot's trunk (the camera is mounted on it).
        robot_env: [n_robots] environment id of each robot, in ``[0, len(static))``.
        robot_of_body: [model.body_count] robot index of each body, -1 for bodies of no robot.
        static: one entry per environment: a scene's :class:`~warpswarm.scenes.StaticPrimitives`
            (``scene.static_primitives()``, placed at ``env_origin[e]`` on a ground plane at its z = 0), None
            (ground only), or an :class:`EnvGeometry` (which carries its own origin and ground).
        camera: camera and noise configuration.
        device: Warp device, default the model's.
        env_origin: [n_envs, 3] world offset of each environment [m] for the scene entries of ``static``
            (``SwarmLayout.env_origin``); default zeros.
        rebuild_every_frame: rebuild the robot BVH's topology every frame (on CUDA an in-place LBVH rebuild,
            capture safe) instead of only refitting its bounds; None (default): rebuild on the CPU, refit on CUDA.
            A refit keeps the tree built for the first poses, and its boxes grow as robots move away from them:
            on this project's CPU, 512 robots in the maze moved to each other's places rendered in 5.28 s with a
            refit against 0.57 s rebuilt, and a rebuild every frame cost 6 % over a refit of a fresh tree
            (``benchmarks/depth_bvh.py``, ``benchmarks/results/depth_bvh_cpu.json``). Same images either way (see
            also :meth:`rebuild_robot_bvh`).
        block_dim: CUDA threads per block of the ray-casting launch.
        cpu_threads: on the CPU, threads that cast the rays, each launching slices of the robots (Warp's CPU
            kernels run on one core); None (default): one per core this process may run on. Same images for any
            count; ignored on CUDA.
    """

    def __init__(
        self,
        model: newton.Model,
        robot_bodies: np.ndarray,
        robot_env: np.ndarray,
        robot_of_body: np.ndarray,
        static: Sequence[EnvGeometry | StaticPrimitives | None],
        camera: CameraConfig,
        device: wp.DeviceLike = None,
        *,
        env_origin: np.ndarray | None = None,
        rebuild_every_frame: bool | None = None,
        block_dim: int = BLOCK_DIM,
        cpu_threads: int | None = None,
    ):
        origins = np.zeros((len(static), 3)) if env_origin is None else np.asarray(env_origin, dtype=np.float64)
        if origins.shape != (len(static), 3):
            raise ValueError(f"env_origin must have shape [{len(static)}, 3], got {origins.shape}")
        static = [s if isinstance(s, EnvGeometry) else EnvGeometry.from_scene(s, o) for s, o in zip(static, origins)]
        robot_of_body = np.asarray(robot_of_body, dtype=np.int32).reshape(-1)
        robot_env = np.asarray(robot_env, dtype=np.int32).reshape(-1)
        if len(robot_of_body) != model.body_count:
            raise ValueError(f"robot_of_body has {len(robot_of_body)} entries, model has {model.body_count} bodies")
        robots = robot_primitives_from_model(model, robot_of_body, robot_env)
        self._setup(
            robots=robots,
            static=static,
            cam_body=robot_bodies,
            cam_env=robot_env,
            body_q=model.body_q.numpy(),
            camera=camera,
            device=wp.get_device(device if device is not None else model.device),
            rebuild_every_frame=rebuild_every_frame,
            block_dim=block_dim,
            cpu_threads=cpu_threads,
        )

    @classmethod
    def from_tables(
        cls,
        robots: PrimitiveTable,
        static: Sequence[EnvGeometry],
        cam_body: np.ndarray,
        cam_env: np.ndarray,
        body_q: np.ndarray,
        camera: CameraConfig,
        device: wp.DeviceLike = None,
        *,
        rebuild_every_frame: bool | None = None,
        block_dim: int = BLOCK_DIM,
        cpu_threads: int | None = None,
    ) -> DepthSensor:
        """Build a sensor without a Newton model, from raw primitive tables.

        Args:
            robots: robot primitives in body frames (``owner`` = robot index, ``env`` its environment).
            static: one :class:`EnvGeometry` per environment.
            cam_body: [n_robots] body carrying each camera.
            cam_env: [n_robots] environment of each robot.
            body_q: [body_count, 7] body poses used to build the robot BVH [m, quat xyzw].
            camera: camera and noise configuration.
            device: Warp device.
            rebuild_every_frame: see :class:`DepthSensor`.
            block_dim: see :class:`DepthSensor`.
            cpu_threads: see :class:`DepthSensor`.

        Returns:
            The sensor; :meth:`render` takes any object with a ``body_q`` attribute.
        """
        sensor = cls.__new__(cls)
        sensor._setup(
            robots=robots,
            static=static,
            cam_body=cam_body,
            cam_env=cam_env,
            body_q=body_q,
            camera=camera,
            device=wp.get_device(device),
            rebuild_every_frame=rebuild_every_frame,
            block_dim=block_dim,
            cpu_threads=cpu_threads,
        )
        return sensor

    def _setup(
        self,
        *,
        robots: PrimitiveTable,
        static: Sequence[EnvGeometry],
        cam_body: np.ndarray,
        cam_env: np.ndarray,
        body_q: np.ndarray,
        camera: CameraConfig,
        device: wp.Device,
        rebuild_every_frame: bool | None,
        block_dim: int = BLOCK_DIM,
        cpu_threads: int | None = None,
    ) -> None:
        cam_body = np.asarray(cam_body, dtype=np.int32).reshape(-1)
        cam_env = np.asarray(cam_env, dtype=np.int32).reshape(-1)
        self.n_robots = len(cam_body)
        self.n_envs = len(static)
        if len(cam_env) != self.n_robots:
            raise ValueError("robot_bodies and robot_env must have the same length")
        if self.n_robots == 0 or self.n_envs == 0:
            raise ValueError("need at least one robot and one environment")
        if cam_env.min() < 0 or cam_env.max() >= self.n_envs:
            raise ValueError(f"robot_env must be in [0, {self.n_envs}) (one EnvGeometry per environment)")
        if len(robots) and (robots.owner.min() < 0 or robots.owner.max() >= self.n_robots):
            raise ValueError("robot primitive owners must be robot indices")
        if len(robots) and np.any(robots.env != cam_env[robots.owner]):
            raise ValueError("robot primitive env must be its owner's environment")
        self.camera = camera
        self.device = device
        self.rebuild_every_frame = not device.is_cuda if rebuild_every_frame is None else bool(rebuild_every_frame)
        self.block_dim = block_dim
        if cpu_threads is not None and int(cpu_threads) < 1:
            raise ValueError(f"cpu_threads must be at least 1, got {cpu_threads}")
        self.cpu_threads = 1 if device.is_cuda else int(cpu_threads or _usable_cores())
        # slices of the robots: a few per thread, so a crowded slice (long BVH walks) does not hold up the others
        bounds = np.linspace(0, self.n_robots, min(self.n_robots, 4 * self.cpu_threads) + 1).round().astype(int)
        self._slices = [(int(a), int(b - a)) for a, b in zip(bounds[:-1], bounds[1:])] if self.cpu_threads > 1 else []
        self._pool = None
        self.cam_body_np = cam_body
        self.cam_env_np = cam_env
        self.robot_table = robots
        self.static = list(static)
        self.static_table = PrimitiveTable.concatenate([s.table(e) for e, s in enumerate(self.static)])

        self.cam_body = wp.array(cam_body, dtype=wp.int32, device=device)
        self.cam_env = wp.array(cam_env, dtype=wp.int32, device=device)
        self._ground = rc.GroundParams()
        heights = [(s.ground_height or 0.0) + s.origin[2] for s in self.static]
        self._ground.height = wp.array(np.asarray(heights, dtype=np.float32), dtype=float, device=device)
        present = [s.ground_height is not None for s in self.static]
        self._ground.present = wp.array(np.asarray(present, dtype=np.int32), dtype=wp.int32, device=device)

        body_q_init = wp.array(np.asarray(body_q, dtype=np.float32).reshape(-1, 7), dtype=wp.transform, device=device)
        self._static, self._static_keep = self._build_prims(self.static_table, body_q_init)
        self._robots, self._robot_keep = self._build_prims(robots, body_q_init)
        self._meshes, self._mesh_keep = self._build_meshes()

        tan_h, tan_v = camera.tan_half_fov
        self._camera = rc.CameraParams()
        self._camera.mount = wp.transform(wp.vec3(*camera.mount_pos), wp.quat(*camera.mount_quat()))
        self._camera.tan_half_h = tan_h
        self._camera.tan_half_v = tan_v
        self._camera.supersample = camera.supersample
        self._camera.planar = int(camera.planar_depth)
        self._camera.min_range = camera.min_range
        self._camera.max_range = camera.max_range
        self._noise = rc.NoiseParams()
        self._noise.enabled = int(camera.noise.enabled)
        self._noise.seed = camera.noise.seed
        self._noise.std_base = camera.noise.std_base
        self._noise.std_quadratic = camera.noise.std_quadratic
        self._noise.hole_prob = camera.noise.hole_prob
        self._noise.hole_value = camera.hole_value
        self.frame_counter = wp.zeros(1, dtype=wp.int32, device=device)
        self.depth = wp.zeros((self.n_robots, camera.height, camera.width), dtype=float, device=device)

    def _build_prims(self, table: PrimitiveTable, body_q: wp.array) -> tuple[rc.PrimitiveSet, dict]:
        """Device arrays, world bounds and a BVH grouped by environment for one primitive table."""
        device = self.device
        n = len(table)
        prims = rc.PrimitiveSet()
        keep: dict = {"n": n}
        prims.roots = wp.full(self.n_envs, rc.NO_ROOT, dtype=wp.int32, device=device)
        prims.bvh = 0
        local = np.concatenate([table.local_pos, table.local_quat], axis=1).astype(np.float32)
        keep["body"] = wp.array(table.body, dtype=wp.int32, device=device)
        keep["local"] = wp.array(local.reshape(n, 7), dtype=wp.transform, device=device)
        prims.kind = wp.array(table.kind, dtype=wp.int32, device=device)
        prims.size = wp.array(table.size.astype(np.float32), dtype=wp.vec3, device=device)
        prims.owner = wp.array(table.owner, dtype=wp.int32, device=device)
        prims.world = wp.zeros(n, dtype=wp.transform, device=device)
        keep["lowers"] = wp.zeros(n, dtype=wp.vec3, device=device)
        keep["uppers"] = wp.zeros(n, dtype=wp.vec3, device=device)
        keep["groups"] = wp.array(table.env, dtype=wp.int32, device=device)
        if n == 0:
            return prims, keep
        self._launch_bounds(prims, keep, body_q)
        keep["bvh"] = wp.Bvh(keep["lowers"], keep["uppers"], groups=keep["groups"])
        prims.bvh = keep["bvh"].id
        wp.launch(rc.compute_bvh_group_roots, dim=self.n_envs, inputs=[prims.bvh], outputs=[prims.roots], device=device)
        return prims, keep

    def _build_meshes(self) -> tuple[rc.MeshSet, dict]:
        """One wp.Mesh over all environments' triangles (world coordinates), grouped by environment."""
        meshes = rc.MeshSet()
        meshes.mesh = 0
        meshes.roots = wp.full(self.n_envs, rc.NO_ROOT, dtype=wp.int32, device=self.device)
        verts, tris, groups, offset = [], [], [], 0
        for e, s in enumerate(self.static):
            if len(s.mesh_triangles) == 0:
                continue
            verts.append(s.mesh_vertices + np.asarray(s.origin, dtype=np.float64))
            tris.append(s.mesh_triangles + offset)
            groups.append(np.full(len(s.mesh_triangles), e, dtype=np.int32))
            offset += len(s.mesh_vertices)
        keep: dict = {}
        if not tris:
            return meshes, keep
        self.mesh_host = (np.concatenate(verts), np.concatenate(tris), np.concatenate(groups))
        keep["points"] = wp.array(self.mesh_host[0].astype(np.float32), dtype=wp.vec3, device=self.device)
        keep["indices"] = wp.array(self.mesh_host[1].reshape(-1), dtype=wp.int32, device=self.device)
        keep["groups"] = wp.array(self.mesh_host[2], dtype=wp.int32, device=self.device)
        keep["mesh"] = wp.Mesh(points=keep["points"], indices=keep["indices"], groups=keep["groups"])
        meshes.mesh = keep["mesh"].id
        wp.launch(
            rc.compute_mesh_group_roots,
            dim=self.n_envs,
            inputs=[meshes.mesh],
            outputs=[meshes.roots],
            device=self.device,
        )
        return meshes, keep

    def _launch_bounds(self, prims: rc.PrimitiveSet, keep: dict, body_q: wp.array) -> None:
        wp.launch(
            rc.compute_primitive_world_bounds,
            dim=keep["n"],
            inputs=[body_q, keep["body"], keep["local"], prims.kind, prims.size],
            outputs=[prims.world, keep["lowers"], keep["uppers"]],
            device=self.device,
        )

    @property
    def rays_per_render(self) -> int:
        """Rays cast by one :meth:`render` (robots x pixels x supersample^2)."""
        return self.n_robots * self.camera.height * self.camera.width * self.camera.supersample**2

    def update_robot_bvh(self, state, rebuild: bool = False) -> None:
        """Move the robot primitives to ``state.body_q`` and refit (or rebuild) their BVH.

        Args:
            state: object with ``body_q`` (a Newton ``State``), [body_count] transforms.
            rebuild: rebuild the hierarchy instead of refitting it; on CUDA the in-place LBVH rebuild is
                capture safe, on the CPU it rebuilds with SAH.
        """
        if self._robot_keep["n"] == 0:
            return
        self._launch_bounds(self._robots, self._robot_keep, state.body_q)
        bvh = self._robot_keep["bvh"]
        if rebuild:
            bvh.rebuild()
            wp.launch(
                rc.compute_bvh_group_roots,
                dim=self.n_envs,
                inputs=[self._robots.bvh],
                outputs=[self._robots.roots],
                device=self.device,
            )
        else:
            bvh.refit()

    def rebuild_robot_bvh(self, state) -> None:
        """Rebuild the robot BVH for the robots' current poses, e.g. after an episode reset."""
        self.update_robot_bvh(state, rebuild=True)

    def render(self, state, out: wp.array | None = None) -> wp.array:
        """Render every robot's depth image for ``state``; no allocation, no host synchronisation.

        Args:
            state: object with ``body_q`` (a Newton ``State``). Under CUDA-graph capture the graph keeps this
                ``body_q`` buffer, so capture with the state the simulation writes into.
            out: optional [n_robots, H, W] float32 output; default the sensor's own :attr:`depth`.

        Returns:
            ``out`` (or :attr:`depth`): depth [m] in ``[min_range, max_range]``, holes as configured.
        """
        out = self.depth if out is None else out
        self.update_robot_bvh(state, rebuild=self.rebuild_every_frame)
        inputs = [state.body_q, self.cam_body, self.cam_env, self._camera, self._ground, self._static, self._meshes,
                  self._robots, self._noise, self.frame_counter]
        if not self._slices:
            wp.launch(rc.cast_depth_rays, dim=(self.n_robots, self.camera.height, self.camera.width),
                      inputs=[*inputs, 0], outputs=[out], device=self.device, block_dim=self.block_dim)
        else:
            self._render_threaded(inputs, out)
        if self.camera.noise.enabled:
            wp.launch(rc.advance_frame_counter, dim=1, outputs=[self.frame_counter], device=self.device)
        return out

    def _render_threaded(self, inputs: list, out: wp.array) -> None:
        # Warp calls a CPU kernel through ctypes, which lets go of the GIL: launches from several threads run on
        # several cores. Each slice writes only its own robots' rows of ``out``.
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            # the first launch loads the module; do it here, on this thread, before the workers launch
            first, count = self._slices[0]
            self._launch_slice(inputs, out, first, count)
            self._pool = ThreadPoolExecutor(self.cpu_threads, thread_name_prefix="depth")
            rest = self._slices[1:]
        else:
            rest = self._slices
        for job in [self._pool.submit(self._launch_slice, inputs, out, a, n) for a, n in rest]:
            job.result()

    def _launch_slice(self, inputs: list, out: wp.array, first: int, count: int) -> None:
        wp.launch(rc.cast_depth_rays, dim=(count, self.camera.height, self.camera.width), inputs=[*inputs, first],
                  outputs=[out], device=self.device)

    def reset_noise(self, frame: int = 0) -> None:
        """Restart the noise stream at ``frame`` (host write; do it outside graph capture)."""
        self.frame_counter.fill_(frame)

    def render_reference(self, state) -> np.ndarray:
        """Noise-free float64 render of the same scene by brute force (:func:`render_reference_numpy`)."""
        return render_reference_numpy(
            camera=self.camera,
            body_q=state.body_q.numpy(),
            cam_body=self.cam_body_np,
            cam_env=self.cam_env_np,
            robots=self.robot_table,
            static=self.static,
        )


# --------------------------------------------------------------------------------------------------
# float64 reference (brute force: every primitive, every triangle, no BVH)
# --------------------------------------------------------------------------------------------------


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` [n, 3] by quaternions ``q`` [n, 4] (xyzw), float64."""
    xyz, w = q[:, :3], q[:, 3:4]
    t = 2.0 * np.cross(xyz, v)
    return v + w * t + np.cross(xyz, t)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a * b`` of quaternions [n, 4] (xyzw)."""
    av, aw, bv, bw = a[:, :3], a[:, 3:4], b[:, :3], b[:, 3:4]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv), aw * bw - np.sum(av * bv, 1, keepdims=True)], 1)


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix [3, 3] of one unit quaternion (xyzw)."""
    q = q / np.linalg.norm(q)
    return _quat_rotate(np.tile(q, (3, 1)), np.eye(3)).T


def _ref_sphere(o: np.ndarray, d: np.ndarray, r: float) -> np.ndarray:
    a = np.sum(d * d, 1)
    b = 2.0 * (d @ o)
    c = o @ o - r * r
    if c <= 0.0:
        return np.zeros(len(d))
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2.0 * a)
    return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)


def _ref_box(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    parallel = d == 0.0
    outside = np.abs(o) > half
    lo = np.where(parallel, np.where(outside, np.inf, -np.inf), np.minimum(t1, t2))
    hi = np.where(parallel, np.where(outside, -np.inf, np.inf), np.maximum(t1, t2))
    t_near, t_far = lo.max(1), hi.min(1)
    return np.where((t_near <= t_far) & (t_far >= 0.0), np.maximum(t_near, 0.0), np.inf)


def _ref_side(o: np.ndarray, d: np.ndarray, r: float, h: float) -> np.ndarray:
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (o[0] * d[:, 0] + o[1] * d[:, 1])
    c = o[0] ** 2 + o[1] ** 2 - r * r
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (2.0 * a)
    z = o[2] + t * d[:, 2]
    return np.where((a > 0.0) & (disc >= 0.0) & (t >= 0.0) & (np.abs(z) <= h), t, np.inf)


def _ref_cylinder(o: np.ndarray, d: np.ndarray, r: float, h: float) -> np.ndarray:
    if o[0] ** 2 + o[1] ** 2 <= r * r and abs(o[2]) <= h:
        return np.zeros(len(d))
    best = _ref_side(o, d, r, h)
    for zc in (h, -h):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (zc - o[2]) / d[:, 2]
        x, y = o[0] + t * d[:, 0], o[1] + t * d[:, 1]
        best = np.minimum(best, np.where((d[:, 2] != 0.0) & (t >= 0.0) & (x * x + y * y <= r * r), t, np.inf))
    return best


def _ref_capsule(o: np.ndarray, d: np.ndarray, r: float, h: float) -> np.ndarray:
    axis_point = np.array([0.0, 0.0, np.clip(o[2], -h, h)])
    if np.sum((o - axis_point) ** 2) <= r * r:
        return np.zeros(len(d))
    best = _ref_side(o, d, r, h)
    for zc in (h, -h):
        best = np.minimum(best, _ref_sphere(o - np.array([0.0, 0.0, zc]), d, r))
    return best


def _ref_triangles(o: np.ndarray, d: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Moller-Trumbore, both faces: nearest t of rays ``d`` [n, 3] from ``o`` over triangles [m, 3, 3]."""
    if len(tri) == 0:
        return np.full(len(d), np.inf)
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    p = np.cross(d[:, None, :], e2[None])  # [n, m, 3]
    det = np.sum(p * e1[None], -1)
    s = o[None, None, :] - tri[None, :, 0]
    qv = np.cross(s, e1[None])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        u = np.sum(s * p, -1) * inv
        v = np.sum(d[:, None, :] * qv, -1) * inv
        t = np.sum(qv * e2[None], -1) * inv
    ok = (np.abs(det) > 1e-15) & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t >= 0.0)
    return np.where(ok, t, np.inf).min(1)


_REF_PRIMS = {
    rc.PRIM_SPHERE: lambda o, d, s: _ref_sphere(o, d, s[0]),
    rc.PRIM_BOX: lambda o, d, s: _ref_box(o, d, s),
    rc.PRIM_CYLINDER: lambda o, d, s: _ref_cylinder(o, d, s[0], s[1]),
    rc.PRIM_CAPSULE: lambda o, d, s: _ref_capsule(o, d, s[0], s[1]),
}


def render_reference_numpy(
    *,
    camera: CameraConfig,
    body_q: np.ndarray,
    cam_body: np.ndarray,
    cam_env: np.ndarray,
    robots: PrimitiveTable,
    static: Sequence[EnvGeometry],
) -> np.ndarray:
    """Noise-free depth images by brute force in float64: the independent check of the Warp renderer.

    Every ray is tested against the ground, every static primitive and triangle of its robot's environment
    and every primitive of the other robots of that environment; the conventions are those of
    :class:`~warpswarm.camera.CameraConfig` (clip to ``[min_range, max_range]``, misses read ``max_range``,
    nearest of each ``supersample x supersample`` block).

    Args:
        camera: camera configuration (its noise settings are ignored).
        body_q: [body_count, 7] body poses [m, quat xyzw].
        cam_body: [n_robots] body carrying each camera.
        cam_env: [n_robots] environment of each robot.
        robots: robot primitives in body frames.
        static: one :class:`EnvGeometry` per environment.

    Returns:
        Depth [n_robots, H, W] float64 [m].
    """
    body_q = np.asarray(body_q, dtype=np.float64).reshape(-1, 7)
    cam_body = np.asarray(cam_body).reshape(-1)
    cam_env = np.asarray(cam_env).reshape(-1)
    # world poses of robot primitives
    bq = body_q[robots.body]
    prim_pos = bq[:, :3] + _quat_rotate(bq[:, 3:], robots.local_pos)
    prim_quat = _quat_mul(bq[:, 3:], robots.local_quat)
    dirs_cam = camera.ray_directions().reshape(-1, 3)
    mount_pos = np.asarray(camera.mount_pos, dtype=np.float64)[None]
    mount_quat = camera.mount_quat()[None]
    ss, rows, cols = camera.supersample, camera.height, camera.width
    out = np.empty((len(cam_body), rows, cols))
    tables = [s.table(e) for e, s in enumerate(static)]
    for r, (b, env) in enumerate(zip(cam_body, cam_env, strict=True)):
        q_cam = _quat_mul(body_q[b : b + 1, 3:], mount_quat)
        o = body_q[b, :3] + _quat_rotate(body_q[b : b + 1, 3:], mount_pos)[0]
        d = _quat_rotate(np.broadcast_to(q_cam, (len(dirs_cam), 4)), dirs_cam)
        t = np.full(len(d), np.inf)
        s = static[env]
        if s.ground_height is not None:
            g = s.ground_height + s.origin[2]
            if o[2] <= g:
                t[:] = 0.0
            else:
                with np.errstate(divide="ignore"):
                    tg = (g - o[2]) / d[:, 2]
                t = np.minimum(t, np.where(d[:, 2] < 0.0, tg, np.inf))
        static_table = tables[env]
        others = (robots.env == env) & (robots.owner != r)
        for table, pos, quat, rows_seen in (
            (static_table, static_table.local_pos, static_table.local_quat, np.arange(len(static_table))),
            (robots, prim_pos, prim_quat, np.flatnonzero(others)),
        ):
            for i in rows_seen:
                rot = _quat_matrix(quat[i])
                t = np.minimum(t, _REF_PRIMS[int(table.kind[i])]((o - pos[i]) @ rot, d @ rot, table.size[i]))
        if len(s.mesh_triangles):
            tri = (s.mesh_vertices + np.asarray(s.origin, dtype=np.float64))[s.mesh_triangles]
            t = np.minimum(t, _ref_triangles(o, d, tri))
        t = np.where(t < camera.max_range, np.clip(t, camera.min_range, camera.max_range), camera.max_range)
        out[r] = t.reshape(rows, ss, cols, ss).min(axis=(1, 3))
    return out
