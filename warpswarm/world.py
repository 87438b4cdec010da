# SPDX-License-Identifier: Apache-2.0
"""The swarm world: E environments x N Go2 robots in Newton, stepped by MuJoCo.

Robots of one environment share one physics world and collide with each other and with that environment's static
obstacles; environments never interact. Two layouts:

- ``"shared"``: every environment lives in one Newton world, laid out ``env_spacing`` apart along x. This is the
  only layout MuJoCo's C engine supports (``backend="mujoco_cpu"``), and it works on the GPU too.
- ``"worlds"``: one Newton world per environment (MuJoCo-Warp batches them; the GPU's layout). Environments may
  hold different scenes: MuJoCo-Warp needs the same geom types in the same order in every world, so each world's
  boxes and cylinders are padded with tiny shapes parked under the ground to the largest count of any world.

The same robot model, PD gains, contact parameters and timestep are used on both backends, so a policy trained on
the GPU runs unchanged on the CPU path.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp
from warpswarm_kernels import legs
from warpswarm_kernels import swarm as swarm_kernels

GO2_MJCF = Path(__file__).parent / "assets" / "go2.xml"

LEG_NAMES = ("FL", "FR", "RL", "RR")
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in ("hip", "thigh", "calf"))
"""Leg joint order used everywhere in warpswarm: FL, FR, RL, RR x (hip, thigh, calf)."""

STANCE_Q = np.asarray(legs.STANCE_POSE, dtype=np.float32).reshape(-1)
"""Stance joint angles [rad] in :data:`JOINT_NAMES` order (Unitree's Go2 default pose)."""

STANCE_HEIGHT = legs.STANCE_HEIGHT
"""Settled trunk height [m] at the stance pose under the PD gains of ``go2.xml``."""

SPAWN_HEIGHT = 0.335
"""Trunk height [m] at which robots are placed on reset (they settle to :data:`STANCE_HEIGHT` within 0.3 s)."""

CONTROL_DT = 1.0 / 60.0
"""Control period [s]: one :meth:`SwarmWorld.step` advances the simulation by this much."""

TURNOVER_ANGLE = 0.5
"""Roll or pitch beyond this [rad] counts as a turnover (the paper's definition)."""

FALLEN_HEIGHT = 0.15
"""A trunk below this height [m] counts as fallen."""

WALK_ON_DISTANCE = 1000.0
"""How far beyond a finished robot its goal moves in :meth:`SwarmWorld.walk_on` [m]: far enough that the target
velocity stays at full speed for any horizon of the committed scenes."""


def _robot_indices(robots) -> np.ndarray:
    """Robot indices from indices or a boolean mask over robots."""
    robots = np.asarray(robots)
    return np.flatnonzero(robots) if robots.dtype == bool else robots.astype(np.int64)


BACKENDS = ("mujoco_cpu", "mujoco_warp", "xpbd", "featherstone")
"""Forward engines: MuJoCo's C engine (CPU), MuJoCo-Warp, and Newton's XPBD and Featherstone solvers (the
alternatives of the simulator benchmark; same model, gains and timestep)."""

NEWTON_NATIVE = ("xpbd", "featherstone")


class WorldError(ValueError):
    """Raised for a swarm world that cannot be built as asked (too many robots, unknown backend, ...)."""


SETUP_BYTES_PER_SHAPE_PAIR = 96.0
"""Set-up memory [bytes] per pair of collision shapes of one MuJoCo world: Newton's shape colouring and
MuJoCo-Warp's ``put_model`` (built for MuJoCo's C engine too) keep tables over every pair. Fitted to the peak
resident memory of the maze world on this project's CPU (AMD EPYC, 2026-12-18): 1.8 / 5.5 / 20.2 GB for 128 / 256 /
512 robots (3,645 / 7,229 / 14,397 shapes), with :data:`SETUP_BASE_BYTES` below."""

SETUP_BASE_BYTES = 0.5e9
"""Memory [bytes] of the process before the world's pair tables (Python, torch, Warp, Newton, the model)."""


def setup_memory_estimate(shapes_per_world: int) -> float:
    """Peak memory [bytes] expected while one MuJoCo world of ``shapes_per_world`` collision shapes is set up."""
    return SETUP_BASE_BYTES + SETUP_BYTES_PER_SHAPE_PAIR * float(shapes_per_world) ** 2


def available_memory() -> float | None:
    """Bytes the kernel reports available (``MemAvailable`` of ``/proc/meminfo``), None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        return None
    return None


def default_device() -> str:
    """``"cuda:0"`` when Warp sees a GPU, else ``"cpu"``."""
    return "cuda:0" if wp.is_cuda_available() else "cpu"


def _make_solver_class():
    """SolverMuJoCo with a linear-time collision-exclude step for swarms (built lazily: Newton imports are heavy).

    Newton 1.8's ``SolverMuJoCo._find_body_collision_filter_pairs`` enumerates every pair of bodies in the world
    (O(B^2)), and ``_convert_to_mjc`` then calls ``spec.add_exclude`` once per filtered pair, each call walking
    the whole ``spec.bodies`` list — cubic overall: 594 s to build 96 Go2s on this CPU. Bodies of different robots
    never carry Newton collision filters here (robots must collide), so pairs are searched per articulation; and
    parent-child pairs are dropped because MuJoCo's ``filterparent`` already excludes them. What is left is
    usually empty, so no ``add_exclude`` call runs.
    """
    import newton

    base = newton.solvers.SolverMuJoCo

    class SwarmSolverMuJoCo(base):
        @staticmethod
        def _find_body_collision_filter_pairs(model, selected_bodies, colliding_shapes):
            joint_child = model.joint_child.numpy()
            joint_parent = model.joint_parent.numpy()
            body_articulation = np.full(model.body_count, -1, dtype=np.int64)
            body_articulation[joint_child] = model.joint_articulation.numpy()
            parent = np.full(model.body_count, -1, dtype=np.int64)
            parent[joint_child] = joint_parent
            selected = np.asarray(selected_bodies)
            pairs = []
            articulation_of_selected = body_articulation[selected]
            order = np.argsort(articulation_of_selected, kind="stable")
            bounds = np.flatnonzero(np.diff(articulation_of_selected[order])) + 1
            for group in np.split(selected[order], bounds):
                if len(group) < 2:
                    continue
                for a, b in base._find_body_collision_filter_pairs(model, group, colliding_shapes):
                    if parent[a] != b and parent[b] != a:
                        pairs.append((a, b))
            return pairs

    return SwarmSolverMuJoCo


@dataclass(frozen=True)
class SwarmLayout:
    """Where each robot lives in Newton's flat arrays.

    Attributes:
        n_envs: number of environments.
        robots_per_env: robots in each environment.
        bodies_per_robot: Newton bodies per robot (trunk first).
        coords_per_robot: joint coordinates per robot (7 free-joint + 12 legs).
        dofs_per_robot: joint velocities per robot (6 free-joint + 12 legs).
        robot_env: [n_robots] environment of each robot.
        env_origin: [n_envs, 3] world position [m] of each environment's frame.
        trunk_body: [n_robots] Newton body index of each robot's trunk.
        robot_of_body: [body_count] robot owning each body (-1 for none).
    """

    n_envs: int
    robots_per_env: int
    bodies_per_robot: int
    coords_per_robot: int
    dofs_per_robot: int
    robot_env: np.ndarray
    env_origin: np.ndarray
    trunk_body: np.ndarray
    robot_of_body: np.ndarray

    @property
    def n_robots(self) -> int:
        return self.n_envs * self.robots_per_env


@dataclass
class RobotState:
    """Batched per-robot state, one row per robot; written by :meth:`SwarmWorld.read_state`."""

    pos: wp.array  # [n] vec3, environment frame [m]
    quat: wp.array  # [n] quat xyzw
    lin_vel: wp.array  # [n] vec3 world frame [m/s]
    ang_vel_body: wp.array  # [n] vec3 trunk frame [rad/s]
    rpy: wp.array  # [n] vec3 [rad]
    leg_q: wp.array  # [n, 12] [rad]
    leg_qd: wp.array  # [n, 12] [rad/s]


PARKED_SHAPE_POS = (0.0, 0.0, -20.0)
"""Where padding shapes sit (environment frame) [m]: under the ground, out of every depth ray and every robot's reach;
static shapes never collide with each other or with the ground plane."""


def _static_shape_counts(scene) -> tuple[int, int]:
    """(boxes, cylinders) of a scene's static primitives."""
    prims = scene.static_primitives()
    return len(prims.box_centers), len(prims.cylinder_centers)


def _add_static_geometry(builder, scene, origin: np.ndarray, shape_cfg, pad_to: tuple[int, int] | None = None) -> None:
    """Add a scene's static primitives to ``builder`` as world-attached shapes, offset by ``origin``.

    ``pad_to = (boxes, cylinders)`` appends tiny shapes parked at :data:`PARKED_SHAPE_POS` until the scene has that
    many of each: MuJoCo-Warp's separate worlds need the same geom types in the same order in every world (only
    mesh counts may differ), so environments with different scenes are padded to a common shape list.
    """
    prims = scene.static_primitives()
    o = np.asarray(origin, dtype=np.float64)
    n_box, n_cyl = len(prims.box_centers), len(prims.cylinder_centers)
    pad_box, pad_cyl = (0, 0) if pad_to is None else (pad_to[0] - n_box, pad_to[1] - n_cyl)
    if pad_box < 0 or pad_cyl < 0:
        raise ValueError(f"pad_to {pad_to} is below the scene's own ({n_box} boxes, {n_cyl} cylinders)")
    parked = wp.transform(wp.vec3(*(np.asarray(PARKED_SHAPE_POS) + o)), wp.quat_identity())
    for c, q, h in zip(prims.box_centers, prims.box_quats, prims.box_half_extents, strict=True):
        xform = wp.transform(wp.vec3(*(c + o)), wp.quat(*q))
        builder.add_shape_box(body=-1, xform=xform, hx=float(h[0]), hy=float(h[1]), hz=float(h[2]), cfg=shape_cfg)
    for _ in range(pad_box):
        builder.add_shape_box(body=-1, xform=parked, hx=0.01, hy=0.01, hz=0.01, cfg=shape_cfg)
    for c, q, r, hh in zip(prims.cylinder_centers, prims.cylinder_quats, prims.cylinder_radii,
                           prims.cylinder_half_heights, strict=True):
        xform = wp.transform(wp.vec3(*(c + o)), wp.quat(*q))
        builder.add_shape_cylinder(body=-1, xform=xform, radius=float(r), half_height=float(hh), cfg=shape_cfg)
    for _ in range(pad_cyl):
        builder.add_shape_cylinder(body=-1, xform=parked, radius=0.01, half_height=0.01, cfg=shape_cfg)
    if len(prims.mesh_indices) > 0:
        import newton

        mesh = newton.Mesh(np.asarray(prims.mesh_vertices, dtype=np.float32), np.asarray(prims.mesh_indices))
        builder.add_shape_mesh(body=-1, xform=wp.transform(wp.vec3(*o), wp.quat_identity()), mesh=mesh, cfg=shape_cfg)


class SwarmWorld:
    """E environments x N Go2 robots, stepped at 60 Hz by Newton's MuJoCo solver.

    Args:
        scene: a :class:`warpswarm.scenes.schema.Scene` used by every environment, a list of scenes (one per
            environment; shared layout only), or ``None`` for flat ground with robots on a grid.
        n_envs: number of environments.
        robots_per_env: robots per environment.
        device: Warp device; ``None`` picks the GPU when there is one.
        backend: ``"mujoco_cpu"`` (MuJoCo's C engine, CPU, shared layout only), ``"mujoco_warp"`` (GPU),
            ``"xpbd"`` / ``"featherstone"`` (Newton's own solvers with its SAP collision pipeline; benchmark
            candidates), or ``"auto"`` (C engine on the CPU, MuJoCo-Warp on the GPU).
        layout: ``"shared"``, ``"worlds"`` or ``"auto"`` (shared on the CPU, one world per env on the GPU when
            there are several environments).
        substeps: physics steps per control step (dt = 1/60/substeps).
        contact_gap: contact detection gap [m]; Newton's 0.1 m default makes ~55 mostly inactive contacts per robot.
        grid_spacing: robot spacing [m] on flat ground (``scene=None``).
        seed: seed of the spawn/goal sampler; environment ``e`` draws from its own generator seeded with
            ``(seed, env_offset + e)``, so an environment samples the same episodes whichever process hosts it.
        env_offset: global index of this world's first environment (set by multi-process training).
        solver: MuJoCo constraint solver (``"newton"`` or ``"cg"``); ``None`` picks Newton on the CPU and CG on the
            GPU (the dense Newton solver scales ~cubically with robots in one world on MuJoCo-Warp).
        iterations, ls_iterations: caps on the constraint solver's iterations and line-search iterations per
            physics step; ``None`` keeps MuJoCo's defaults (100 and 50). On MuJoCo-Warp a step runs until the
            tolerance is met or the cap is hit, so the cap bounds the step's cost
            (``benchmarks/solver_settings.py`` measures speed against falls and realised speed).
        tolerance: the solver's convergence tolerance; ``None`` keeps MuJoCo's 1e-8.
        nconmax_per_robot, njmax_per_robot: MuJoCo-Warp contact and constraint-row buffers per robot; Newton's
            automatic estimate overflowed in big shared worlds (robots fell through the floor).
        memory_check: before building a shared MuJoCo world, compare the set-up memory it needs
            (:func:`setup_memory_estimate`, quadratic in its collision shapes) with what the machine has available
            and raise :class:`WorldError` when it would not fit, instead of being killed mid-build.
    """

    def __init__(
        self,
        scene=None,
        *,
        n_envs: int = 1,
        robots_per_env: int = 8,
        device: str | None = None,
        backend: str = "auto",
        layout: str = "auto",
        substeps: int = 4,
        contact_gap: float = 0.01,
        grid_spacing: float = 1.0,
        seed: int = 0,
        solver: str | None = None,
        env_offset: int = 0,
        iterations: int | None = None,
        ls_iterations: int | None = None,
        tolerance: float | None = None,
        nconmax_per_robot: int = 48,
        njmax_per_robot: int = 216,
        memory_check: bool = True,
    ):
        import newton

        if n_envs < 1 or robots_per_env < 1:
            raise WorldError(f"need at least one environment and one robot, got n_envs={n_envs}, "
                             f"robots_per_env={robots_per_env}")
        if substeps < 1:
            raise WorldError(f"substeps must be >= 1, got {substeps}")
        for name, value in (("iterations", iterations), ("ls_iterations", ls_iterations),
                            ("tolerance", tolerance)):
            if value is not None and not value > 0:
                raise WorldError(f"{name} must be > 0 (or None for MuJoCo's default), got {value}")
        self.device = wp.get_device(device or default_device())
        if backend == "auto":
            backend = "mujoco_cpu" if self.device.is_cpu else "mujoco_warp"
        if backend not in BACKENDS:
            raise WorldError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)} or auto")
        if backend == "mujoco_cpu" and not self.device.is_cpu:
            raise WorldError("backend mujoco_cpu runs on the CPU device only")
        if layout == "auto":
            layout = "worlds" if (backend == "mujoco_warp" and n_envs > 1) else "shared"
        if layout not in ("shared", "worlds"):
            raise WorldError(f"unknown layout {layout!r}; choose shared, worlds or auto")
        if layout == "worlds" and backend in NEWTON_NATIVE:
            raise WorldError(f"backend {backend} is benchmarked in one shared world only: use layout='shared'")
        if layout == "worlds" and backend == "mujoco_cpu":
            raise WorldError("MuJoCo's C engine simulates one world only: use layout='shared' on the CPU")
        if isinstance(scene, (list, tuple)):
            if len(scene) != n_envs:
                raise WorldError(f"got {len(scene)} scenes for {n_envs} environments")
            scenes = list(scene)
        else:
            scenes = [scene] * n_envs
        if any(s is None for s in scenes) and any(s is not None for s in scenes):
            raise WorldError("mix of flat-ground (None) and scene environments is not supported")
        for s in scenes:
            if s is not None and robots_per_env > s.max_robots:
                raise WorldError(f"scene {s.name!r} can spawn at most {s.max_robots} robots, "
                                 f"asked for {robots_per_env} per environment")

        self.scenes = scenes
        self.scene = scenes[0]
        self.backend = backend
        self.layout_kind = layout
        self.substeps = substeps
        self.sim_dt = CONTROL_DT / substeps
        self.env_rngs = [np.random.default_rng([seed, env_offset + e]) for e in range(n_envs)]
        self.sim_time = 0.0

        n = n_envs * robots_per_env
        self.n_robots = n
        env_origin = self._env_origins(scenes, n_envs, robots_per_env, grid_spacing, layout)

        # episode: spawn and goal per robot (environment frame)
        spawn_xy, spawn_yaw, goal_xy, group = self._sample_all(n_envs, robots_per_env, grid_spacing)

        robot = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(robot)
        robot.rigid_gap = contact_gap
        robot.add_mjcf(str(GO2_MJCF), enable_self_collisions=True)
        if backend in NEWTON_NATIVE:
            # Newton's own solvers drive joints through joint_target_ke/kd; MuJoCo reads the MJCF actuators instead
            # (setting both would double the gains there). Same gains as go2.xml.
            for d in range(6, robot.joint_dof_count):
                robot.joint_target_ke[d] = 40.0
                robot.joint_target_kd[d] = 1.0
                robot.joint_target_mode[d] = int(newton.JointTargetMode.POSITION)
        bodies_per_robot = robot.body_count
        coords_per_robot = robot.joint_coord_count
        dofs_per_robot = robot.joint_dof_count

        builder = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
        builder.rigid_gap = contact_gap
        static_cfg = newton.ModelBuilder.ShapeConfig(gap=contact_gap, mu=0.8)
        # the MJCF places the trunk at its own height; the spawn transform must not add it a second time
        mjcf_trunk_z = float(robot.joint_q[2])
        pad_to = None
        if layout == "worlds" and scenes[0] is not None:
            # separate MuJoCo-Warp worlds share one static-shape list: each world padded to the largest counts
            # (nothing to pad where every world holds the same scene)
            pad_to = tuple(int(c) for c in np.array([_static_shape_counts(s) for s in scenes]).max(axis=0))
        for e in range(n_envs):
            if layout == "worlds":
                builder.begin_world()
            for k in range(robots_per_env):
                r = e * robots_per_env + k
                pos = env_origin[e] + np.array([spawn_xy[r, 0], spawn_xy[r, 1], SPAWN_HEIGHT - mjcf_trunk_z])
                rot = wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), float(spawn_yaw[r]))
                builder.add_builder(robot, xform=wp.transform(wp.vec3(*pos), rot))
            if scenes[e] is not None:
                _add_static_geometry(builder, scenes[e], env_origin[e] if layout == "shared" else np.zeros(3),
                                     static_cfg, pad_to=pad_to)
            if layout == "worlds":
                builder.end_world()
        builder.add_ground_plane(cfg=static_cfg)
        joint_q = np.asarray(builder.joint_q, dtype=np.float32).reshape(n, coords_per_robot)
        joint_q[:, 7:] = STANCE_Q
        builder.joint_q = joint_q.reshape(-1).tolist()

        if memory_check and backend not in NEWTON_NATIVE and layout == "shared":
            self._check_setup_memory(builder.shape_count, n)
        self.model = builder.finalize(device=self.device)
        self.layout = SwarmLayout(
            n_envs=n_envs,
            robots_per_env=robots_per_env,
            bodies_per_robot=bodies_per_robot,
            coords_per_robot=coords_per_robot,
            dofs_per_robot=dofs_per_robot,
            robot_env=np.repeat(np.arange(n_envs), robots_per_env),
            env_origin=env_origin if layout == "shared" else np.zeros_like(env_origin),
            trunk_body=np.arange(n) * bodies_per_robot,
            robot_of_body=np.concatenate(
                [np.repeat(np.arange(n), bodies_per_robot),
                 np.full(self.model.body_count - n * bodies_per_robot, -1)]),
        )
        if self.model.body_count != n * bodies_per_robot:
            raise WorldError(f"expected {n * bodies_per_robot} bodies, Newton built {self.model.body_count}")

        self.collision = None
        self.contacts = None
        if backend in NEWTON_NATIVE:
            # candidates of the simulator benchmark: Newton's collision pipeline (SAP broad phase) + XPBD/Featherstone
            self.collision = newton.CollisionPipeline(self.model, broad_phase="sap")
            self.contacts = self.collision.contacts()
            if backend == "xpbd":
                self.solver = newton.solvers.SolverXPBD(self.model, iterations=4)
            else:
                self.solver = newton.solvers.SolverFeatherstone(self.model)
        else:
            solver_cls = _make_solver_class()
            if solver is None:
                solver = "newton" if backend == "mujoco_cpu" else "cg"
            per_world = n if layout == "shared" else robots_per_env
            self.solver = solver_cls(
                self.model,
                use_mujoco_cpu=backend == "mujoco_cpu",
                separate_worlds=layout == "worlds",
                solver=solver,
                iterations=iterations,
                ls_iterations=ls_iterations,
                tolerance=tolerance,
                nconmax=nconmax_per_robot * per_world,
                njmax=njmax_per_robot * per_world,
                njmax_nnz=njmax_per_robot * per_world * 40,
            )
        self.njmax = njmax_per_robot * per_world if backend == "mujoco_warp" else None
        """MuJoCo-Warp's constraint-row capacity per world (``None`` on other engines)."""
        self._nefc_peak = None
        if backend == "mujoco_warp":
            # the solver hitting its iteration cap is a speed setting here, not a fault: keep MuJoCo-Warp's
            # per-step prints to the capacity overflows (constraint rows, contacts), which :meth:`constraint_load`
            # also reports
            from mujoco_warp import OverflowType

            opt = self.solver.mjw_model.opt
            opt.warn_overflow = int(opt.warn_overflow) & ~int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
            self._nefc_peak = wp.zeros(self.solver.mjw_data.nefc.shape[0], dtype=int, device=self.device)

        self.state_0 = self.model.state()
        self.state_1 = self.model.state()
        self.control = self.model.control()
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0)
        self.control.joint_target_q.assign(self.state_0.joint_q)

        d = self.device
        self.env_origin_wp = wp.array(self.layout.env_origin.astype(np.float32), dtype=wp.vec3, device=d)
        self.robot_env_wp = wp.array(self.layout.robot_env.astype(np.int32), dtype=int, device=d)
        self.stance_wp = wp.array(STANCE_Q, dtype=float, device=d)
        self.spawn_xy = spawn_xy
        self.spawn_yaw = spawn_yaw
        self.goal_xy = goal_xy
        self.group = group
        self.goal_xy_wp = wp.zeros(n, dtype=wp.vec2, device=d)
        self.target_dir_wp = wp.zeros(n, dtype=wp.vec2, device=d)
        self.target_fixed_wp = wp.zeros(n, dtype=wp.int32, device=d)
        self._sync_targets()
        self._spawn_xy_wp = wp.zeros(n, dtype=wp.vec2, device=d)
        self._spawn_yaw_wp = wp.zeros(n, dtype=float, device=d)
        self._reset_mask_wp = wp.zeros(n, dtype=int, device=d)
        self.robot_state = RobotState(
            pos=wp.zeros(n, dtype=wp.vec3, device=d),
            quat=wp.zeros(n, dtype=wp.quat, device=d),
            lin_vel=wp.zeros(n, dtype=wp.vec3, device=d),
            ang_vel_body=wp.zeros(n, dtype=wp.vec3, device=d),
            rpy=wp.zeros(n, dtype=wp.vec3, device=d),
            leg_q=wp.zeros((n, 12), dtype=float, device=d),
            leg_qd=wp.zeros((n, 12), dtype=float, device=d),
        )
        self.leg_targets = wp.array(np.tile(STANCE_Q, (n, 1)), dtype=float, device=d)
        self._graph = None
        self._push_wp = None
        self.read_state()

    def _check_setup_memory(self, shapes: int, n: int) -> None:
        """Raise :class:`WorldError` before the build when one world's pair tables would not fit in memory."""
        need, have = setup_memory_estimate(shapes), available_memory()
        if have is None or need <= have:
            return
        hint = ("use fewer robots, or layout='worlds' with several environments (one MuJoCo-Warp world each)"
                if self.backend == "mujoco_warp" else
                "use fewer robots (MuJoCo's C engine puts every environment into this one world), or a GPU, where "
                "environments are separate MuJoCo-Warp worlds")
        raise WorldError(
            f"{n} robots in one MuJoCo world need about {need / 1e9:.1f} GB of memory while the world is set up "
            f"({shapes} collision shapes; Newton and MuJoCo-Warp keep tables over every pair of them), and this "
            f"machine has {have / 1e9:.1f} GB available: {hint}; "
            f"memory_check=False (--no-sim.memory-check in train/*.py) builds anyway")

    # ------------------------------------------------------------------ layout and episodes
    @staticmethod
    def _env_origins(scenes, n_envs: int, robots_per_env: int, grid_spacing: float, layout: str) -> np.ndarray:
        """Environment frames along x, each env's bounds plus 20 m apart (beyond any depth ray or contact)."""
        lo = np.zeros(n_envs)
        hi = np.full(n_envs, math.ceil(math.sqrt(robots_per_env)) * grid_spacing)
        for e, s in enumerate(scenes):
            if s is not None:
                b_lo, b_hi = s.bounds()
                lo[e], hi[e] = float(np.asarray(b_lo)[0]), float(np.asarray(b_hi)[0])
        origins = np.zeros((n_envs, 3))
        if layout == "shared":
            for e in range(1, n_envs):
                origins[e, 0] = origins[e - 1, 0] + hi[e - 1] - lo[e] + 20.0
        return origins

    def _sample_all(self, n_envs: int, robots_per_env: int, grid_spacing: float):
        n = n_envs * robots_per_env
        spawn_xy = np.zeros((n, 2))
        spawn_yaw = np.zeros(n)
        goal_xy = np.zeros((n, 2))
        group = np.zeros(n, dtype=np.int64)
        self.episodes = [None] * n_envs
        for e in range(n_envs):
            sl = slice(e * robots_per_env, (e + 1) * robots_per_env)
            if self.scenes[e] is None:
                side = math.ceil(math.sqrt(robots_per_env))
                k = np.arange(robots_per_env)
                spawn_xy[sl] = np.stack([(k % side) * grid_spacing, (k // side) * grid_spacing], axis=1)
                goal_xy[sl] = spawn_xy[sl] + np.array([10.0, 0.0])
                self._grid_xy = spawn_xy[sl].copy()
            else:
                ep = self.scenes[e].sample_episode(robots_per_env, self.env_rngs[e])
                self.episodes[e] = ep
                spawn_xy[sl], spawn_yaw[sl], goal_xy[sl], group[sl] = ep.spawn_xy, ep.spawn_yaw, ep.goal_xy, ep.group
        return spawn_xy, spawn_yaw, goal_xy, group

    def _sync_targets(self) -> None:
        """Copy the goals and each robot's target-direction rule (fixed direction, or toward the goal) to the device
        arrays :attr:`goal_xy_wp`, :attr:`target_dir_wp` and :attr:`target_fixed_wp`, after the episodes changed."""
        per = self.layout.robots_per_env
        tdir = np.zeros((self.n_robots, 2))
        fixed = np.zeros(self.n_robots, dtype=np.int32)
        for e, ep in enumerate(self.episodes):
            if ep is not None:
                sl = slice(e * per, (e + 1) * per)
                tdir[sl], fixed[sl] = ep.target_dir, ep.target_fixed
        self.goal_xy_wp.assign(self.goal_xy.astype(np.float32))
        self.target_dir_wp.assign(tdir.astype(np.float32))
        self.target_fixed_wp.assign(fixed)

    # ------------------------------------------------------------------ stepping
    @property
    def state(self):
        """The current Newton state (always ``state_0`` between control steps)."""
        return self.state_0

    def set_leg_targets(self, targets: wp.array) -> None:
        """Set absolute leg joint targets [rad], shape [n_robots, 12] (copied; takes effect at the next step)."""
        wp.copy(self.leg_targets, targets)

    def _simulate(self) -> None:
        wp.launch(swarm_kernels.set_leg_targets, dim=(self.n_robots, 12),
                  inputs=[self.leg_targets, self.layout.coords_per_robot], outputs=[self.control.joint_target_q],
                  device=self.device)
        for _ in range(self.substeps):
            if self.collision is not None:
                self.state_0.clear_forces()
                self.collision.collide(self.state_0, self.contacts)
            self.solver.step(self.state_0, self.state_1, self.control, self.contacts, self.sim_dt)
            if self._nefc_peak is not None:
                wp.launch(swarm_kernels.track_peak, dim=self._nefc_peak.shape[0],
                          inputs=[self.solver.mjw_data.nefc], outputs=[self._nefc_peak], device=self.device)
            self.state_0, self.state_1 = self.state_1, self.state_0
        if self.substeps % 2 == 1:
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0
        self.read_state()

    def step(self) -> None:
        """Advance every robot by one 60 Hz control step (``substeps`` physics steps) and refresh
        :attr:`robot_state`. On CUDA the first call captures the step in a CUDA graph; later calls replay it."""
        if self.device.is_cuda and self._graph is None and wp.get_device(self.device).is_mempool_enabled:
            self._simulate()  # warm-up: compiles kernels and creates the solver's lazy buffers
            with wp.ScopedCapture(device=self.device) as capture:
                self._simulate()
            self._graph = capture.graph
            # capture swaps state_0/state_1 an even number of times, so the names still point at the same arrays
        elif self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            self._simulate()
        self.sim_time += CONTROL_DT

    def push(self, dv: np.ndarray) -> None:
        """Add ``dv`` ([n_robots, 3] world frame [m/s], zero rows for robots left alone) to the robots' base
        velocities now: an external push, felt from the next step on."""
        dv = np.asarray(dv, dtype=np.float32).reshape(self.n_robots, 3)
        if self._push_wp is None:
            self._push_wp = wp.zeros(self.n_robots, dtype=wp.vec3, device=self.device)
        self._push_wp.assign(dv)
        wp.launch(swarm_kernels.add_base_velocity, dim=self.n_robots,
                  inputs=[self._push_wp, self.layout.dofs_per_robot], outputs=[self.state_0.joint_qd],
                  device=self.device)
        self.read_state()

    CAPACITY_OVERFLOWS = ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD")
    """MuJoCo-Warp overflow flags that mean a buffer was too small, so constraints or contacts were dropped."""

    def constraint_load(self, reset: bool = True) -> dict | None:
        """How full MuJoCo-Warp's per-world buffers got since the last reset (``None`` on other engines).

        Returns:
            ``{"nefc_peak": [worlds] int, "njmax": int, "overflow": [worlds] bool}``: the most constraint rows any
            step needed in each world (beyond ``njmax`` the rest were dropped that step), the capacity, and
            whether a capacity overflow (:attr:`CAPACITY_OVERFLOWS`: constraint rows or contacts) happened.
            Reading synchronises with the device; ``reset`` starts the next period (peaks and overflow flags
            zeroed).
        """
        if self._nefc_peak is None:
            return None
        from mujoco_warp import OverflowType

        mask = 0
        for name in self.CAPACITY_OVERFLOWS:
            mask |= int(getattr(OverflowType, name))
        flags = self.solver.mjw_data.overflow
        out = {"nefc_peak": self._nefc_peak.numpy().copy(), "njmax": int(self.njmax),
               "overflow": (flags.numpy() & mask) != 0}
        if reset:
            self._nefc_peak.zero_()
            flags.zero_()
        return out

    def read_state(self) -> RobotState:
        """Gather base pose/velocity and leg joints of every robot into :attr:`robot_state` (one launch)."""
        lay = self.layout
        rs = self.robot_state
        wp.launch(
            swarm_kernels.read_robot_state,
            dim=self.n_robots,
            inputs=[self.state_0.joint_q, self.state_0.joint_qd, lay.coords_per_robot, lay.dofs_per_robot,
                    self.env_origin_wp, self.robot_env_wp],
            outputs=[rs.pos, rs.quat, rs.lin_vel, rs.ang_vel_body, rs.rpy, rs.leg_q, rs.leg_qd],
            device=self.device,
        )
        return rs

    # ------------------------------------------------------------------ resets
    def reset_robots(self, robots: np.ndarray, xy: np.ndarray | None = None, yaw: np.ndarray | None = None) -> None:
        """Reset the given robots (indices or a boolean mask over robots) individually: fresh spawn clear of the
        other robots of their environment, fresh goal, stance posture, at rest. The model is not rebuilt.

        Args:
            robots: indices or a boolean mask.
            xy: optional [k, 2] explicit spawn positions (environment frame) [m] instead of sampled ones.
            yaw: optional [k] explicit headings [rad] (with ``xy``).
        """
        idx = _robot_indices(robots)
        if idx.size == 0:
            return
        pos = self.robot_state.pos.numpy()[:, :2]
        lay = self.layout
        if xy is not None:
            self.spawn_xy[idx] = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
            self.spawn_yaw[idx] = np.zeros(idx.size) if yaw is None else np.asarray(yaw, dtype=np.float64)
        for e in (np.unique(lay.robot_env[idx]) if xy is None else ()):
            sl = slice(e * lay.robots_per_env, (e + 1) * lay.robots_per_env)
            sel = idx[lay.robot_env[idx] == e]
            if self.scenes[e] is None:
                self._respawn_flat(sel, pos, sl, self.env_rngs[e])
                continue
            local = sel - e * lay.robots_per_env
            ep = self.scenes[e].resample(self.episodes[e], local, self.env_rngs[e], occupied_xy=pos[sl])
            self.episodes[e] = ep
            self.spawn_xy[sel], self.spawn_yaw[sel] = ep.spawn_xy[local], ep.spawn_yaw[local]
            self.goal_xy[sel], self.group[sel] = ep.goal_xy[local], ep.group[local]
        mask = np.zeros(self.n_robots, dtype=np.int32)
        mask[idx] = 1
        self._reset_mask_wp.assign(mask)
        self._spawn_xy_wp.assign(self.spawn_xy.astype(np.float32))
        self._spawn_yaw_wp.assign(self.spawn_yaw.astype(np.float32))
        self._sync_targets()
        wp.launch(
            swarm_kernels.reset_robots,
            dim=self.n_robots,
            inputs=[self._reset_mask_wp, self._spawn_xy_wp, self._spawn_yaw_wp, SPAWN_HEIGHT, self.stance_wp,
                    self.env_origin_wp, self.robot_env_wp, lay.coords_per_robot, lay.dofs_per_robot],
            outputs=[self.state_0.joint_q, self.state_0.joint_qd, self.control.joint_target_q],
            device=self.device,
        )
        lt = self.leg_targets.numpy()
        lt[idx] = STANCE_Q
        self.leg_targets.assign(lt)
        self.read_state()

    def walk_on(self, robots: np.ndarray, distance: float = WALK_ON_DISTANCE) -> None:
        """Send the given robots (indices or a boolean mask) on past their goal: each one's goal moves ``distance``
        m beyond its current position along its course (its episode's target direction at spawn; +x on flat
        ground), so a robot that finished walks on at full speed instead of stopping on the finish line. The goal
        regions and what counts as success do not change."""
        idx = _robot_indices(robots)
        if idx.size == 0:
            return
        per = self.layout.robots_per_env
        course = np.tile(np.array([1.0, 0.0]), (self.n_robots, 1))
        for e, ep in enumerate(self.episodes):
            if ep is not None:
                course[e * per:(e + 1) * per] = ep.target_dir
        xy = self.robot_state.pos.numpy()[idx, :2].astype(np.float64)
        self.goal_xy[idx] = xy + distance * course[idx]
        self._sync_targets()

    def _respawn_flat(self, sel: np.ndarray, pos: np.ndarray, env_slice: slice, rng: np.random.Generator) -> None:
        """Flat ground: respawn each robot at its grid spot, or at a random free spot of the grid's area when
        another robot stands within 0.8 m of it."""
        occupied = pos[env_slice].copy()
        base = env_slice.start
        grid = self._grid_xy
        lo, hi = grid.min(axis=0) - 1.0, grid.max(axis=0) + 1.0
        for r in sel:
            others = np.delete(occupied, r - base, axis=0)
            cand = grid[r - base]
            for _ in range(200):
                if others.size == 0 or np.min(np.linalg.norm(others - cand, axis=1)) > 0.8:
                    break
                cand = rng.uniform(lo, hi)
            self.spawn_xy[r] = cand
            self.spawn_yaw[r] = rng.uniform(-math.pi, math.pi)
            occupied[r - base] = cand
            self.goal_xy[r] = cand + np.array([10.0, 0.0])

    # ------------------------------------------------------------------ checkpointing
    def sim_state(self) -> dict:
        """Everything needed to continue this simulation exactly (for checkpoints): Newton state and targets,
        episodes, sampler RNG and, on the C engine, MuJoCo's warm start."""
        out = {
            "joint_q": self.state_0.joint_q.numpy().copy(),
            "joint_qd": self.state_0.joint_qd.numpy().copy(),
            "joint_target_q": self.control.joint_target_q.numpy().copy(),
            "leg_targets": self.leg_targets.numpy().copy(),
            "spawn_xy": self.spawn_xy.copy(), "spawn_yaw": self.spawn_yaw.copy(),
            "goal_xy": self.goal_xy.copy(), "group": self.group.copy(),
            "episodes": list(self.episodes), "rng": [g.bit_generator.state for g in self.env_rngs],
            "sim_time": self.sim_time,
        }
        if self.backend == "mujoco_cpu":
            d = self.solver.mj_data
            out["mj"] = {k: getattr(d, k).copy() for k in ("qpos", "qvel", "qacc_warmstart", "act", "ctrl")}
            out["mj"]["time"] = float(d.time)
        return out

    def load_sim_state(self, saved: dict) -> None:
        """Restore a :meth:`sim_state` snapshot into this (identically built) world."""
        self.state_0.joint_q.assign(saved["joint_q"])
        self.state_0.joint_qd.assign(saved["joint_qd"])
        self.control.joint_target_q.assign(saved["joint_target_q"])
        self.leg_targets.assign(saved["leg_targets"])
        self.spawn_xy[:], self.spawn_yaw[:] = saved["spawn_xy"], saved["spawn_yaw"]
        self.goal_xy[:], self.group[:] = saved["goal_xy"], saved["group"]
        self.episodes = list(saved["episodes"])
        self._sync_targets()
        for g, state in zip(self.env_rngs, saved["rng"], strict=True):
            g.bit_generator.state = state
        self.sim_time = saved["sim_time"]
        if "mj" in saved and self.backend == "mujoco_cpu":
            d = self.solver.mj_data
            for k, v in saved["mj"].items():
                if k == "time":
                    d.time = v
                else:
                    getattr(d, k)[:] = v
        import newton

        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0)
        self.read_state()

    # ------------------------------------------------------------------ status
    def turned_over(self) -> np.ndarray:
        """[n_robots] bool: roll or pitch beyond :data:`TURNOVER_ANGLE`, or trunk below :data:`FALLEN_HEIGHT`."""
        rpy = self.robot_state.rpy.numpy()
        z = self.robot_state.pos.numpy()[:, 2]
        return (np.abs(rpy[:, 0]) > TURNOVER_ANGLE) | (np.abs(rpy[:, 1]) > TURNOVER_ANGLE) | (z < FALLEN_HEIGHT)

    def reached_goal(self) -> np.ndarray:
        """[n_robots] bool: the robot's trunk is inside its goal region (flat ground: within 0.5 m of the goal)."""
        xy = self.robot_state.pos.numpy()[:, :2]
        if self.scene is None:
            return np.linalg.norm(xy - self.goal_xy, axis=1) < 0.5
        out = np.zeros(self.n_robots, dtype=bool)
        per = self.layout.robots_per_env
        for e, s in enumerate(self.scenes):
            sl = slice(e * per, (e + 1) * per)
            out[sl] = s.in_goal(xy[sl], self.group[sl])
        return out

    @functools.cached_property
    def _contact_body_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """(MuJoCo geom -> MuJoCo body [G], (world, MuJoCo body) -> Newton body [W, B]) on the host for
        :meth:`robot_contacts`: fixed once the solver is built, so read once instead of at every call."""
        if self.backend == "mujoco_cpu":
            geom_body = np.asarray(self.solver.mj_model.geom_bodyid)
        else:
            geom_body = self.solver.mjw_model.geom_bodyid.numpy()
        return geom_body, self.solver.mjc_body_to_newton.numpy()

    def robot_contacts(self):
        """MuJoCo contacts between geoms of different robots: (robot_a, robot_b, signed distance [m]) arrays.

        Negative distance is interpenetration. Reads MuJoCo's ``MjData`` (C engine) or MuJoCo-Warp's contact buffer
        (copied to the host: one synchronisation); Newton's own solvers raise :class:`WorldError`.
        """
        if self.backend == "mujoco_cpu":
            dta = self.solver.mj_data
            ncon = dta.ncon
            geom = np.stack([dta.contact.geom1[:ncon], dta.contact.geom2[:ncon]], axis=1).reshape(ncon, 2)
            dist = np.asarray(dta.contact.dist[:ncon])
            world = np.zeros(ncon, dtype=int)
        elif self.backend == "mujoco_warp":  # only the filled part of the buffer comes to the host
            dta = self.solver.mjw_data
            ncon = min(int(dta.nacon.numpy()[0]), dta.contact.dist.shape[0])
            geom = dta.contact.geom[:ncon].numpy().reshape(ncon, 2)
            dist = dta.contact.dist[:ncon].numpy()
            world = dta.contact.worldid[:ncon].numpy()
        else:
            raise WorldError(f"robot_contacts() reads MuJoCo's contacts; backend {self.backend!r} has none")
        if ncon == 0:
            return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
        geom_body, mjc_to_newton = self._contact_body_maps
        newton_body = mjc_to_newton[world[:, None], geom_body[geom]]
        robot = np.where(newton_body >= 0, self.layout.robot_of_body[np.maximum(newton_body, 0)], -1)
        both = (robot[:, 0] >= 0) & (robot[:, 1] >= 0) & (robot[:, 0] != robot[:, 1])
        return robot[both, 0], robot[both, 1], dist[both]
