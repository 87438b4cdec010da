# SPDX-License-Identifier: Apache-2.0
"""Hand-designed velocity-command baselines of the paper's behaviour comparison (Fig. 5), batched in numpy.

Every controller maps a :class:`ControllerInput` (the whole swarm at once) to world-frame velocity commands and
headings; :class:`ControllerDriver` runs one in place of the navigation policy at 15 Hz and the locomotion policy
(or the stance) at 60 Hz.

- :class:`StraightController`: the target velocity only.
- :class:`FlockingController`: Reynolds' boids (separation, alignment, cohesion within a radius, from the TRUE
  states of the robots of the same environment) plus goal attraction and repulsion from the static geometry.
- :class:`DepthBinController`: the depth image's 16 columns are split into angular bins; the nearest non-ground depth
  of each bin pushes the robot away along that bin's direction, added to the goal-directed velocity.
- :class:`GeodesicController` (``geodesic``, ``geodesic_flocking``, ``geodesic_queue``): a privileged reference,
  not a method of the paper: it knows the map and replaces the straight target velocity by the direction of the
  shortest obstacle-free path to the goal region (:class:`warpswarm.guidance.GeodesicGuide`, keeping the side a
  robot already walks round), then commands it straight, through flocking, or through :class:`QueueController`
  (slow down and stop behind the robot ahead). It shows what the simulated legs and contacts let a swarm do when
  every robot knows its way round (how many robots a fence's exits pass per second), apart from what a
  camera-only policy learns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from warpswarm.metrics import obstacle_distance
from warpswarm.rollout import PolicyDriver


@dataclass
class ControllerInput:
    """What a controller may read, one row per robot (environment frame, world-aligned axes).

    Attributes:
        pos: [n, 3] base positions [m].
        vel: [n, 2] horizontal base velocities [m/s].
        yaw: [n] headings [rad].
        target_vel: [n, 2] goal-directed target velocity [m/s] (:meth:`PolicyDriver.target_velocity`).
        max_speed: [n] maximum speed [m/s].
        robot_env: [n] environment of each robot.
        active: [n] bool, robots still navigating (finished robots are neither neighbours nor commanded).
        depth: [n, H, W] planar depth [m] of the forward camera, or ``None`` (only depth controllers need it).
    """

    pos: np.ndarray
    vel: np.ndarray
    yaw: np.ndarray
    target_vel: np.ndarray
    max_speed: np.ndarray
    robot_env: np.ndarray
    active: np.ndarray
    depth: np.ndarray | None = None
    goal_xy: np.ndarray | None = None
    """[n, 2] goal points [m] (environment frame), for the privileged :class:`GeodesicController`."""


def _mates(inp: ControllerInput) -> np.ndarray:
    """[n, n] bool: robot j is a neighbour robot i may react to (same environment, still navigating, not i)."""
    n = inp.pos.shape[0]
    return (inp.robot_env[:, None] == inp.robot_env[None, :]) & inp.active[None, :] & ~np.eye(n, dtype=bool)


def _clip_speed(v: np.ndarray, max_speed: np.ndarray) -> np.ndarray:
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, max_speed[:, None] / np.maximum(speed, 1e-9))


def _heading(v: np.ndarray, yaw: np.ndarray, min_speed: float = 0.05) -> np.ndarray:
    """Face along the command; keep the current heading when the command is (nearly) zero."""
    moving = np.linalg.norm(v, axis=-1) > min_speed
    return np.where(moving, np.arctan2(v[:, 1], v[:, 0]), yaw)


class StraightController:
    """Command the target velocity, heading along it."""

    needs_depth = False

    def __call__(self, inp: ControllerInput) -> tuple[np.ndarray, np.ndarray]:
        """Returns (velocity [n, 2] world frame [m/s], heading [n] [rad])."""
        v = _clip_speed(inp.target_vel, inp.max_speed)
        return v, _heading(v, inp.yaw)


@dataclass(frozen=True, kw_only=True)
class FlockingConfig:
    """Gains and radii of :class:`FlockingController`."""

    neighbour_radius: float = 2.5
    """Alignment and cohesion use robots within this distance [m]."""
    separation_radius: float = 1.2
    """Separation acts on robots closer than this (centre to centre) [m]."""
    separation: float = 1.5
    """Separation gain [m/s at contact]."""
    alignment: float = 0.3
    """Gain on (mean neighbour velocity - own velocity) [-]."""
    cohesion: float = 0.1
    """Gain on (neighbour centroid - own position) [1/s]."""
    goal: float = 1.0
    """Gain on the target velocity [-]."""
    obstacle_radius: float = 1.0
    """Obstacle repulsion acts within this distance of a surface [m]."""
    obstacle: float = 0.6
    """Obstacle repulsion gain [m/s at the robot radius]."""
    robot_radius: float = 0.3
    """Disc radius of a robot [m]."""


class FlockingController:
    """Reynolds flocking with goal attraction and obstacle repulsion, from true neighbour states.

    Args:
        cylinders: per environment, [C, 3] (cx, cy, r) in the environment frame
            (:func:`warpswarm.nav_train.scene_obstacles_xy`).
        boxes: per environment, [B, 5] (cx, cy, yaw, half_x, half_y).
        config: gains (default :class:`FlockingConfig`).
    """

    needs_depth = False

    def __init__(self, cylinders: list, boxes: list, config: FlockingConfig | None = None):
        self.cylinders = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in cylinders]
        self.boxes = [np.asarray(b, dtype=np.float64).reshape(-1, 5) for b in boxes]
        self.cfg = config or FlockingConfig()

    def boid_terms(self, inp: ControllerInput) -> dict[str, np.ndarray]:
        """The separation, alignment, cohesion and obstacle velocity terms [n, 2] (before gains on the boids)."""
        c = self.cfg
        p = inp.pos[:, :2].astype(np.float64)
        v = inp.vel.astype(np.float64)
        n = p.shape[0]
        delta = p[:, None, :] - p[None, :, :]  # [i, j] = p_i - p_j
        dist = np.linalg.norm(delta, axis=-1)
        mates = _mates(inp)
        near = mates & (dist < c.neighbour_radius)
        close = mates & (dist < c.separation_radius)
        # separation: linear ramp from 0 at separation_radius to 1 at contact (2 r), along p_i - p_j
        ramp = np.clip((c.separation_radius - dist) / (c.separation_radius - 2 * c.robot_radius), 0.0, 1.0)
        unit = delta / np.maximum(dist, 1e-9)[..., None]
        separation = np.sum(np.where(close[..., None], ramp[..., None] * unit, 0.0), axis=1)
        count = near.sum(axis=1, keepdims=True)
        has = count > 0
        mean_v = np.where(has, (near[..., None] * v[None, :, :]).sum(axis=1) / np.maximum(count, 1), v)
        centroid = np.where(has, (near[..., None] * p[None, :, :]).sum(axis=1) / np.maximum(count, 1), p)
        obstacle = np.zeros((n, 2))
        for e, (cyl, box) in enumerate(zip(self.cylinders, self.boxes, strict=True)):
            sel = np.flatnonzero(inp.robot_env == e)
            if sel.size == 0 or len(cyl) + len(box) == 0:
                continue
            d, grad = obstacle_distance(p[sel], cyl, box)
            gap = np.maximum(d - c.robot_radius, 0.05)
            # 1/gap - 1/range, scaled to 1 at a gap of 0.1 m, zero beyond obstacle_radius from the surface
            reach = c.obstacle_radius - c.robot_radius
            weight = np.where(gap < reach, (1.0 / gap - 1.0 / reach) / (1.0 / 0.1 - 1.0 / reach), 0.0)
            obstacle[sel] = np.sum(weight[..., None] * grad, axis=1)
        return {"separation": separation, "alignment": mean_v - v, "cohesion": centroid - p, "obstacle": obstacle}

    def __call__(self, inp: ControllerInput) -> tuple[np.ndarray, np.ndarray]:
        """Returns (velocity [n, 2] world frame [m/s], heading [n] [rad])."""
        c = self.cfg
        terms = self.boid_terms(inp)
        v = (c.goal * inp.target_vel + c.separation * terms["separation"] + c.alignment * terms["alignment"]
             + c.cohesion * terms["cohesion"] + c.obstacle * terms["obstacle"])
        v = np.where(inp.active[:, None], _clip_speed(v, inp.max_speed), 0.0)
        return v, _heading(v, inp.yaw)


@dataclass(frozen=True, kw_only=True)
class DepthBinConfig:
    """Bins, gains and camera geometry of :class:`DepthBinController` (camera figures: :class:`CameraConfig`)."""

    bins: int = 4
    """Angular bins over the image columns (must divide the image width)."""
    influence: float = 2.0
    """Depths nearer than this [m] repel."""
    gain: float = 0.5
    """Repulsion [m/s] of a hit at 1 m inside the influence range, growing as 1/d - 1/influence."""
    hfov_deg: float = 87.0
    """Horizontal field of view [deg]."""
    vfov_deg: float = 58.0
    """Vertical field of view [deg]."""
    camera_height_offset: float = 0.04
    """Camera height above the base [m] (``front_camera`` site)."""
    min_hit_height: float = 0.1
    """Hits below this height above the ground [m] are ground and ignored."""
    max_range: float = 10.0
    """The camera's far limit [m]; readings at it are misses."""


class DepthBinController:
    """Depth-binning potential field on the robot's own 16 x 12 depth image (no neighbour states).

    Per pixel the horizontal range of the hit is ``depth / cos(azimuth)`` (planar depth; column ``c`` of ``W`` looks
    at azimuth ``atan((1 - 2 (c + 0.5) / W) tan(hfov / 2))``, positive to the left); pixels whose hit lies below
    ``min_hit_height`` (the ground, camera pitch neglected) or at the far limit are dropped. Each bin of adjacent
    columns keeps its nearest range ``d`` and pushes the robot back along its mean azimuth with
    ``gain * (1/d - 1/influence)``; the sum, rotated to the world frame, is added to the target velocity.
    """

    needs_depth = True

    def __init__(self, config: DepthBinConfig | None = None):
        self.cfg = config or DepthBinConfig()

    def bin_ranges(self, depth: np.ndarray, base_height: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest non-ground horizontal range per bin.

        Args:
            depth: [n, H, W] planar depth [m].
            base_height: [n] base height above the ground [m].

        Returns:
            (range [n, bins] [m] (inf where nothing), bin azimuth [bins] [rad], positive left).
        """
        c = self.cfg
        n, H, W = depth.shape
        if W % c.bins:
            raise ValueError(f"{c.bins} bins do not divide the image width {W}")
        col = (1.0 - 2.0 * (np.arange(W) + 0.5) / W) * math.tan(math.radians(c.hfov_deg) / 2)
        row = (1.0 - 2.0 * (np.arange(H) + 0.5) / H) * math.tan(math.radians(c.vfov_deg) / 2)
        azimuth = np.arctan(col)
        hit_z = (base_height[:, None, None] + c.camera_height_offset) + depth * row[None, :, None]
        valid = (hit_z > c.min_hit_height) & (depth < c.max_range - 1e-3)
        horizontal = depth * np.sqrt(1.0 + col * col)[None, None, :]
        nearest_col = np.where(valid, horizontal, np.inf).min(axis=1)  # [n, W]
        per_bin = nearest_col.reshape(n, c.bins, W // c.bins).min(axis=-1)
        return per_bin, azimuth.reshape(c.bins, -1).mean(axis=-1)

    def __call__(self, inp: ControllerInput) -> tuple[np.ndarray, np.ndarray]:
        """Returns (velocity [n, 2] world frame [m/s], heading [n] [rad])."""
        if inp.depth is None:
            raise ValueError("DepthBinController needs the depth image (ControllerInput.depth)")
        c = self.cfg
        rng, az = self.bin_ranges(np.asarray(inp.depth, dtype=np.float64), inp.pos[:, 2])
        strength = np.where(rng < c.influence, c.gain * (1.0 / np.maximum(rng, 0.05) - 1.0 / c.influence), 0.0)
        push_body = -np.stack([np.sum(strength * np.cos(az), axis=1), np.sum(strength * np.sin(az), axis=1)], -1)
        cy, sy = np.cos(inp.yaw), np.sin(inp.yaw)
        push = np.stack([cy * push_body[:, 0] - sy * push_body[:, 1], sy * push_body[:, 0] + cy * push_body[:, 1]], -1)
        v = _clip_speed(inp.target_vel + push, inp.max_speed)
        v = np.where(inp.active[:, None], v, 0.0)
        # face the goal direction: turning toward the (possibly backward) command would blind the forward camera
        return v, _heading(inp.target_vel, inp.yaw)


@dataclass(frozen=True, kw_only=True)
class QueueConfig:
    """Gains of :class:`QueueController`."""

    stop_distance: float = 0.75
    """Centre distance to the nearest robot ahead at which a robot stops [m] (a Go2 is ~0.7 m long)."""
    slow_distance: float = 1.5
    """Centre distance from which it slows down, linearly to the stop [m]."""
    cone_deg: float = 35.0
    """Half angle of the cone about the target direction in which a robot counts as ahead [deg]."""


class QueueController:
    """Queue behind the robot ahead: the target velocity, scaled down to zero as the nearest robot of the same
    environment inside a cone about the target direction comes within ``stop_distance`` (true neighbour states).

    Args:
        config: distances and cone (default :class:`QueueConfig`).
    """

    needs_depth = False

    def __init__(self, config: QueueConfig | None = None) -> None:
        self.cfg = config or QueueConfig()

    def __call__(self, inp: ControllerInput) -> tuple[np.ndarray, np.ndarray]:
        """Returns (velocity [n, 2] world frame [m/s], heading [n] [rad])."""
        c = self.cfg
        p = inp.pos[:, :2].astype(np.float64)
        target = _clip_speed(inp.target_vel, inp.max_speed)
        unit = target / np.maximum(np.linalg.norm(target, axis=-1, keepdims=True), 1e-9)
        rel = p[None, :, :] - p[:, None, :]  # [i, j] = p_j - p_i
        dist = np.linalg.norm(rel, axis=-1)
        ahead = _mates(inp) & ((rel * unit[:, None, :]).sum(-1) > math.cos(math.radians(c.cone_deg)) * dist)
        free = np.where(ahead, dist, np.inf).min(axis=1)
        scale = np.clip((free - c.stop_distance) / (c.slow_distance - c.stop_distance), 0.0, 1.0)
        v = np.where(inp.active[:, None], target * scale[:, None], 0.0)
        return v, _heading(target, inp.yaw)


class GeodesicController:
    """Privileged map-aware reference: the shortest-path target velocity, then an inner controller.

    Where a robot's straight line to its goal is blocked, its target velocity becomes the direction of the shortest
    obstacle-free path to its goal region at the same speed (``--target-guidance committed`` of navigation training:
    a robot already walking round one side keeps it). The inner controller (straight, flocking or queue) then turns
    that target into the command.

    Args:
        world: the swarm (its scenes, spawn groups and layout).
        inner: the controller that receives the guided target velocity.
    """

    def __init__(self, world, inner) -> None:
        from warpswarm.guidance import GeodesicGuide

        self.world = world
        self.inner = inner
        self.needs_depth = getattr(inner, "needs_depth", False)
        self.guide = GeodesicGuide(world.scenes, world.layout.robots_per_env, "cpu")

    def __call__(self, inp: ControllerInput) -> tuple[np.ndarray, np.ndarray]:
        """Returns (velocity [n, 2] world frame [m/s], heading [n] [rad])."""
        import dataclasses

        if inp.goal_xy is None:
            raise ValueError("GeodesicController needs the goal points (ControllerInput.goal_xy)")
        self.guide.set_groups(self.world.group)  # resets may have changed a robot's spawn group
        f32 = torch.float32
        guided = self.guide.target_velocity(torch.as_tensor(inp.pos[:, :2], dtype=f32),
                                            torch.as_tensor(inp.target_vel, dtype=f32),
                                            torch.as_tensor(inp.goal_xy, dtype=f32),
                                            torch.as_tensor(inp.vel, dtype=f32))
        return self.inner(dataclasses.replace(inp, target_vel=guided.numpy().astype(np.float64)))


class GuidedPolicyDriver(PolicyDriver):
    """Privileged reference: the navigation policy, told the shortest way round instead of the straight line.

    Its observation's target velocity (the 9 inputs' goal part) is the :class:`GeodesicController`'s guided one
    (shortest obstacle-free path where the straight line is blocked, ``committed`` rule) instead of the straight
    line to the goal; depth, the policy and everything else are the :class:`PolicyDriver`'s. It shows what the
    learned policy does when the choice of way round is made for it, which no robot can see from its camera.

    Args:
        world: the swarm.
        inflate: the guide's obstacle growth [m] (:class:`warpswarm.guidance.GeodesicGuide`): how far its shortest
            paths keep from the geometry, e.g. from an exit's posts.
        **kw: :class:`PolicyDriver`'s arguments (``nav`` is required).
    """

    def __init__(self, world, *, inflate: float = 0.2, **kw) -> None:
        from warpswarm.guidance import GeodesicGuide

        super().__init__(world, **kw)
        if self.nav is None:
            raise ValueError("GuidedPolicyDriver needs a navigation policy")
        self.guide = GeodesicGuide(world.scenes, world.layout.robots_per_env, self.device, inflate=inflate)

    def target_velocity(self) -> torch.Tensor:
        self.guide.set_groups(self.world.group)  # resets may have changed a robot's spawn group
        r = self.robot
        return self.guide.target_velocity(r.pos[:, :2], super().target_velocity(), self.goal_xy, r.lin_vel[:, :2])


CONTROLLERS = ("straight", "flocking", "depth_bins", "queue", "geodesic", "geodesic_flocking", "geodesic_queue")
"""Names accepted by :func:`make_controller`."""


def check_controller_name(name: str) -> None:
    """Raise ``ValueError`` naming :data:`CONTROLLERS` unless ``name`` is one of them (before any world is built)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")


def make_controller(name: str, world):
    """The named controller for ``world`` (obstacles from its scenes).

    Raises:
        ValueError: unknown name (the message lists :data:`CONTROLLERS`).
    """
    check_controller_name(name)
    if name == "straight":
        return StraightController()
    if name == "queue":
        return QueueController()
    inner = {"geodesic": "straight", "geodesic_flocking": "flocking", "geodesic_queue": "queue"}.get(name)
    if inner is not None:
        return GeodesicController(world, make_controller(inner, world))
    if name == "flocking":
        from warpswarm.nav_train import scene_obstacles_xy

        geometry = [scene_obstacles_xy(s) for s in world.scenes]
        return FlockingController([g[0] for g in geometry], [g[1] for g in geometry])
    return DepthBinController()


class ControllerDriver(PolicyDriver):
    """A :class:`PolicyDriver` whose navigation commands come from a baseline controller.

    :meth:`PolicyDriver.act` calls :meth:`straight_command` every ``NAV_EVERY``-th frame (15 Hz) when it has no
    navigation policy; here that runs the controller. The locomotion policy (or the stance) runs every frame.

    Args:
        world: the swarm.
        controller: a callable ``(ControllerInput) -> (velocity [n, 2], heading [n])``.
        loco: the locomotion policy, or ``None`` to hold the stance.
        sensor: depth sensor for controllers with ``needs_depth`` (built when ``None``).
        max_speed: per-robot or scalar maximum speed [m/s]; default the scene's target speed.
        seed: seed of the gait clocks.
    """

    def __init__(self, world, controller, *, loco=None, sensor=None, max_speed=None, seed: int = 0):
        super().__init__(world, loco=loco, nav=None, sensor=None, max_speed=max_speed, seed=seed)
        self.controller = controller
        if getattr(controller, "needs_depth", False):
            from warpswarm.rollout import make_sensor

            self.sensor = sensor if sensor is not None else make_sensor(world)
        self.active = np.ones(world.n_robots, dtype=bool)
        self.last_velocity = np.zeros((world.n_robots, 2))

    def state_dict(self) -> dict:
        """:meth:`PolicyDriver.state_dict` plus which robots are still driven and the last commanded velocity."""
        return {**super().state_dict(), "active": torch.from_numpy(self.active.copy()),
                "last_velocity": torch.from_numpy(np.asarray(self.last_velocity, dtype=np.float64).copy())}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.active = state["active"].numpy().copy()
        self.last_velocity = state["last_velocity"].numpy().copy()

    def controller_input(self) -> ControllerInput:
        """Gather the swarm's state for the controller (numpy, on the host)."""
        import warp as wp

        r = self.robot
        depth = wp.to_torch(self.sensor.render(self.world.state)).cpu().numpy() if self.sensor is not None else None
        return ControllerInput(
            pos=r.pos.cpu().numpy().astype(np.float64), vel=r.lin_vel[:, :2].cpu().numpy().astype(np.float64),
            yaw=r.yaw.cpu().numpy().astype(np.float64), target_vel=self.target_velocity().cpu().numpy(),
            max_speed=self.max_speed.cpu().numpy().astype(np.float64), robot_env=self.world.layout.robot_env,
            active=self.active, depth=depth, goal_xy=self.goal_xy.cpu().numpy().astype(np.float64))

    def straight_command(self) -> None:
        """Run the controller and set the velocity, heading and yaw-rate commands (called at 15 Hz by ``act``)."""
        from warpswarm.policies import wrap_angle
        from warpswarm.rollout import heading_commands

        v, heading = self.controller(self.controller_input())
        self.last_velocity = v
        vt = torch.as_tensor(v, dtype=torch.float32, device=self.device)
        ht = torch.as_tensor(heading, dtype=torch.float32, device=self.device)
        self.cmd_vel_yaw, self.cmd_heading, self.cmd_yaw_rate = heading_commands(vt, wrap_angle(ht), self.robot.yaw)
