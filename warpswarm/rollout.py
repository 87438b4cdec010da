# SPDX-License-Identifier: Apache-2.0
"""Closed-loop rollouts: the navigation policy (15 Hz) commands the locomotion policy (60 Hz), which drives the
Newton swarm. Shared by evaluation, recording and the training loops.

All per-robot quantities are torch tensors on the world's device, read zero-copy from the world's Warp arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from warpswarm.world import CONTROL_DT, STANCE_Q, SwarmWorld

FOOT_BODY_OFFSETS = (4, 8, 12, 16)
"""Offsets of the FL, FR, RL, RR foot bodies inside each robot's block of 17 Newton bodies."""

NAV_EVERY = 4
"""The navigation policy runs every 4th control step: 15 Hz against the 60 Hz locomotion policy."""


@dataclass
class RobotTensors:
    """Torch views (no copies) of :class:`warpswarm.world.RobotState` plus derived quantities."""

    pos: torch.Tensor  # [n, 3] env frame [m]
    quat: torch.Tensor  # [n, 4] xyzw
    lin_vel: torch.Tensor  # [n, 3] world [m/s]
    ang_vel_body: torch.Tensor  # [n, 3] [rad/s]
    rpy: torch.Tensor  # [n, 3] [rad]
    leg_q: torch.Tensor  # [n, 12] [rad]
    leg_qd: torch.Tensor  # [n, 12] [rad/s]

    @property
    def yaw(self) -> torch.Tensor:
        return self.rpy[:, 2]


def robot_tensors(world: SwarmWorld) -> RobotTensors:
    """Zero-copy torch views of the world's batched robot state (refreshed in place by every step)."""
    rs = world.robot_state
    return RobotTensors(
        pos=wp.to_torch(rs.pos), quat=wp.to_torch(rs.quat), lin_vel=wp.to_torch(rs.lin_vel),
        ang_vel_body=wp.to_torch(rs.ang_vel_body), rpy=wp.to_torch(rs.rpy), leg_q=wp.to_torch(rs.leg_q),
        leg_qd=wp.to_torch(rs.leg_qd),
    )


def foot_positions(world: SwarmWorld) -> torch.Tensor:
    """[n, 4, 3] foot-sphere centres in each robot's environment frame [m] (copied from ``state.body_q``)."""
    from warpswarm.policies import device_constant, quat_rotate

    lay = world.layout
    body_q = wp.to_torch(world.state.body_q).view(world.n_robots, lay.bodies_per_robot, 7)
    feet = body_q[:, device_constant(FOOT_BODY_OFFSETS, torch.int64, body_q.device), :]
    offset = device_constant((-0.002, 0.0, 0.0), body_q.dtype, body_q.device).expand(feet.shape[0], 4, 3)
    centre = feet[..., :3] + quat_rotate(feet[..., 3:], offset)
    # each robot's environment origin, from the device copies the world keeps for its state kernels
    origin = wp.to_torch(world.env_origin_wp)[wp.to_torch(world.robot_env_wp).long()]
    return centre - origin[:, None, :]


def heading_commands(velocity: torch.Tensor, heading: torch.Tensor, yaw: torch.Tensor):
    """The locomotion commands for a world-frame velocity [n, 2] and a heading [n] of robots at ``yaw`` [n]:
    (velocity in each robot's yaw frame, the heading, yaw rate toward it clamped to +-1 rad/s)."""
    from warpswarm.policies import world_to_yaw_frame, wrap_angle

    return world_to_yaw_frame(velocity, yaw), heading, torch.clamp(wrap_angle(heading - yaw), -1.0, 1.0)


class PolicyDriver:
    """Runs the policy stack on a world: call :meth:`act` before every :meth:`SwarmWorld.step`.

    Args:
        world: the swarm.
        loco: a :class:`warpswarm.policies.LocoPolicy`, or ``None`` to hold the stance pose.
        nav: a :class:`warpswarm.policies.NavPolicy`, or ``None`` to command the straight target velocity.
        sensor: the :class:`warpswarm.sensor.DepthSensor` (built when ``nav`` is given and this is ``None``).
        max_speed: [n] per-robot maximum speed [m/s], or a scalar; default the scene's target speed.
        seed: seed of the gait clocks.
    """

    def __init__(self, world: SwarmWorld, *, loco=None, nav=None, sensor=None, max_speed=None, seed: int = 0,
                 gait_freq: tuple[float, float] = (1.7, 2.5)):
        from warpswarm.gait import TrotGait

        self.world = world
        self.device = torch.device(wp.device_to_torch(world.device))
        self.loco = loco.to(self.device).eval() if loco is not None else None
        self.nav = nav.to(self.device).eval() if nav is not None else None
        n = world.n_robots
        gen = torch.Generator(device=self.device)
        gen.manual_seed(seed)
        self.gait = TrotGait(n, freq_range=gait_freq, device=self.device, generator=gen)
        speed = max_speed if max_speed is not None else (world.scene.target_speed if world.scene else 1.0)
        self.max_speed = torch.as_tensor(speed, dtype=torch.float32, device=self.device).expand(n).clone()
        self.robot = robot_tensors(world)
        # zero-copy views of the world's goal arrays (refreshed in place by every reset)
        self._goal_xy = wp.to_torch(world.goal_xy_wp)
        self._target_dir = wp.to_torch(world.target_dir_wp)
        self._target_fixed = wp.to_torch(world.target_fixed_wp)  # int32, nonzero: fixed direction
        if self.nav is not None and sensor is None:
            sensor = make_sensor(world)
        self.sensor = sensor
        self.hidden = self.nav.init_hidden(n, device=self.device) if self.nav is not None else None
        self.cmd_vel_yaw = torch.zeros(n, 2, device=self.device)
        self.cmd_yaw_rate = torch.zeros(n, device=self.device)
        self.cmd_heading = self.robot.yaw.clone()
        self.frame = 0
        self.use_cuda_graph = True
        """On CUDA, run the locomotion policy step as a captured CUDA graph (:meth:`locomotion_step`)."""
        self._loco_graph: dict | None = None
        self.finished: torch.Tensor | None = None
        """[n] bool (or ``None``): robots that finished and walk on (:meth:`SwarmWorld.walk_on`): every navigation
        step commands them the straight target velocity instead of the navigator's command."""

    @classmethod
    def from_checkpoints(cls, world: SwarmWorld, *, nav: str | None = None, loco: str | None = None, **kw):
        """Load policies from checkpoint files (``loco`` defaults to the committed trained policy)."""
        from warpswarm.checkpoints import load_loco_policy, load_nav_policy

        loco_policy = load_loco_policy(loco)
        nav_policy = load_nav_policy(nav) if nav is not None else None
        return cls(world, loco=loco_policy, nav=nav_policy, **kw)

    # ------------------------------------------------------------------ pieces
    @property
    def goal_xy(self) -> torch.Tensor:
        """[n, 2] goal points [m]: a zero-copy view of the world's goal array, refreshed in place by every reset."""
        return self._goal_xy

    def target_velocity(self) -> torch.Tensor:
        """[n, 2] world-frame target velocity: toward the goal (slowing within ``max_speed`` m of it), or the
        scene's fixed direction, at the robot's maximum speed.

        :meth:`warpswarm.scenes.schema.Episode.target_direction`'s rule, evaluated on the device from the world's
        goal arrays (no host round trip, so the rollout never waits for the GPU here)."""
        goal = self._goal_xy
        delta = goal - self.robot.pos[:, :2]
        dist = torch.linalg.vector_norm(delta, dim=-1)
        toward = torch.where((dist > 1e-9).unsqueeze(-1), delta / dist.clamp_min(1e-9).unsqueeze(-1), self._target_dir)
        direction = torch.where((self._target_fixed != 0).unsqueeze(-1), self._target_dir, toward)
        speed = torch.minimum(dist, self.max_speed)
        return direction * speed.unsqueeze(-1)

    def nav_inputs(self):
        """(depth [n,1,12,16] normalised, obs [n,9]) for the navigation policy."""
        from warpswarm.camera import NORMALIZE_FAR, NORMALIZE_NEAR
        from warpswarm.policies import device_constant, nav_observation, quat_rotate_inverse

        depth = wp.to_torch(self.sensor.render(self.world.state)).unsqueeze(1)
        # warpswarm.camera.normalize_depth's formula, applied to the zero-copy torch view
        depth_n = 3.0 / torch.clamp(depth, min=NORMALIZE_NEAR, max=NORMALIZE_FAR) - 0.6
        r = self.robot
        z_axis = device_constant((0.0, 0.0, 1.0), torch.float32, self.device)
        up = quat_rotate_inverse(r.quat, z_axis.expand(r.quat.shape[0], 3))
        yaw_rate = r.ang_vel_body[:, 2]
        obs = nav_observation(self.target_velocity(), self.max_speed, r.lin_vel, r.yaw, yaw_rate, up)
        return depth_n, obs

    def loco_inputs(self, phase=None, cmd_vel_yaw=None, cmd_yaw_rate=None, cmd_heading=None) -> torch.Tensor:
        """[n, 35] locomotion observation for the current commands and gait phase (or the ones given)."""
        from warpswarm.policies import loco_observation, wrap_angle

        r = self.robot
        phase = self.gait.phase if phase is None else phase
        cmd_vel_yaw = self.cmd_vel_yaw if cmd_vel_yaw is None else cmd_vel_yaw
        cmd_yaw_rate = self.cmd_yaw_rate if cmd_yaw_rate is None else cmd_yaw_rate
        cmd_heading = self.cmd_heading if cmd_heading is None else cmd_heading
        return loco_observation(phase, cmd_vel_yaw, cmd_yaw_rate, wrap_angle(cmd_heading - r.yaw), r.ang_vel_body,
                                r.rpy[:, :2], r.leg_q, r.leg_qd)

    def straight_command(self) -> None:
        """Command the target velocity directly (no navigation policy), heading along it."""
        tv = self.target_velocity()
        self.cmd_vel_yaw, self.cmd_heading, self.cmd_yaw_rate = heading_commands(
            tv, torch.atan2(tv[:, 1], tv[:, 0]), self.robot.yaw)

    @torch.no_grad()
    def act(self) -> None:
        """Compute this control step's leg targets (and, every 4th step, new navigation commands)."""
        if self.frame % NAV_EVERY == 0:
            self.navigation_command()
            if self.finished is not None and bool(self.finished.any()):
                self._walk_on_command()
        self.locomotion_step()
        self.frame += 1

    def navigation_command(self) -> None:
        """Set the velocity, yaw-rate and heading commands of every robot (15 Hz): the navigation policy's, or the
        straight target velocity without one. Subclasses put another navigator here."""
        if self.nav is not None:
            from warpswarm.policies import nav_command

            depth, obs = self.nav_inputs()
            out, self.hidden = self.nav(depth, obs, self.hidden)
            cmd = nav_command(out, self.robot.yaw, self.max_speed)
            self.cmd_vel_yaw, self.cmd_yaw_rate, self.cmd_heading = cmd.vel_yaw_frame, cmd.yaw_rate, cmd.heading
        else:
            self.straight_command()

    def _walk_on_command(self) -> None:
        """Robots in :attr:`finished` walk straight along their target velocity, whatever the navigator said."""
        f = self.finished
        tv = self.target_velocity()[f]
        self.cmd_vel_yaw[f], self.cmd_heading[f], self.cmd_yaw_rate[f] = heading_commands(
            tv, torch.atan2(tv[:, 1], tv[:, 0]), self.robot.yaw[f])

    @torch.no_grad()
    def locomotion_step(self) -> None:
        """Set this control step's leg targets from the current commands (the locomotion policy, or the stance pose
        without one) and advance the gait clock.

        On CUDA (with :attr:`use_cuda_graph`) the locomotion policy's observation, forward pass and target write
        run as one captured CUDA graph (captured at the first call): the commands and gait phase are copied into
        the graph's input buffers, and the graph writes the world's leg targets in place. On the CPU, or with
        ``use_cuda_graph = False``, the same operations run eagerly."""
        if self.loco is not None and self.use_cuda_graph and self.device.type == "cuda":
            self._loco_graph_step()
        else:
            if self.loco is not None:
                targets = self.loco.joint_targets(self.loco(self.loco_inputs()))
            else:
                targets = torch.as_tensor(STANCE_Q, device=self.device).expand(self.world.n_robots, 12)
            self.world.set_leg_targets(wp.from_torch(targets.contiguous().float()))
        self.gait.advance(CONTROL_DT, self.cmd_vel_yaw.norm(dim=-1))

    def _loco_graph_step(self) -> None:
        g = self._loco_graph
        if g is None or g["policy"] is not self.loco:
            g = self._capture_loco_graph()
        g["phase"].copy_(self.gait.phase)
        g["cmd_vel_yaw"].copy_(self.cmd_vel_yaw)
        g["cmd_yaw_rate"].copy_(self.cmd_yaw_rate)
        g["cmd_heading"].copy_(self.cmd_heading)
        g["graph"].replay()

    def _capture_loco_graph(self) -> dict:
        """Capture observation -> locomotion MLP -> leg targets (written into ``world.leg_targets``) as a CUDA
        graph reading static input buffers; the robot-state views it reads are the world's own arrays."""
        leg_targets = wp.to_torch(self.world.leg_targets)
        g = {"policy": self.loco, "phase": self.gait.phase.clone(), "cmd_vel_yaw": self.cmd_vel_yaw.clone(),
             "cmd_yaw_rate": self.cmd_yaw_rate.clone(), "cmd_heading": self.cmd_heading.clone()}

        def body():
            obs = self.loco_inputs(g["phase"], g["cmd_vel_yaw"], g["cmd_yaw_rate"], g["cmd_heading"])
            leg_targets.copy_(self.loco.joint_targets(self.loco(obs)))

        side = torch.cuda.Stream(self.device)
        side.wait_stream(torch.cuda.current_stream(self.device))
        with torch.cuda.stream(side):  # warm-up off the capture (cuBLAS handles, workspace), as torch advises
            for _ in range(2):
                body()
        torch.cuda.current_stream(self.device).wait_stream(side)
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph):
            body()
        g["graph"] = graph
        self._loco_graph = g
        return g

    def state_dict(self) -> dict:
        """Policy-side state of a running episode (gait clocks, commands, GRU state, depth-noise frame), for
        :func:`warpswarm.evaluate.record_episode`'s snapshots."""
        out = {"gait": self.gait.state_dict(), "cmd_vel_yaw": self.cmd_vel_yaw.clone(),
               "cmd_yaw_rate": self.cmd_yaw_rate.clone(), "cmd_heading": self.cmd_heading.clone(),
               "max_speed": self.max_speed.clone(), "frame": self.frame}
        if self.gait.generator is not None:
            out["gait_rng"] = self.gait.generator.get_state()
        if self.hidden is not None:
            out["hidden"] = self.hidden.clone()
        if self.sensor is not None:
            out["sensor_frame"] = int(self.sensor.frame_counter.numpy()[0])
        if self.finished is not None:
            out["finished"] = self.finished.clone()
        return out

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output into a driver built for the same world."""
        self.gait.load_state_dict(state["gait"])
        if "gait_rng" in state:
            self.gait.generator.set_state(state["gait_rng"])
        for name in ("cmd_vel_yaw", "cmd_yaw_rate", "cmd_heading", "max_speed", "hidden"):
            if name in state:
                current = getattr(self, name)
                if current is None or current.shape != state[name].shape:
                    raise ValueError(f"driver state {name!r} does not fit this driver")
                current.copy_(state[name].to(current.device))
        self.frame = int(state["frame"])
        self.finished = state["finished"].to(self.device).clone() if "finished" in state else None
        if "sensor_frame" in state:
            self.sensor.reset_noise(state["sensor_frame"])

    def reset(self, robots: np.ndarray) -> None:
        """Reset policy-side state (GRU, gait clock, commands) of the given robots after a world reset."""
        idx = torch.as_tensor(np.flatnonzero(robots) if np.asarray(robots).dtype == bool else robots,
                              dtype=torch.long, device=self.device)
        if idx.numel() == 0:
            return
        if self.hidden is not None:
            self.hidden[idx] = 0.0
        self.gait.reset(idx)
        self.cmd_vel_yaw[idx] = 0.0
        self.cmd_yaw_rate[idx] = 0.0
        self.cmd_heading[idx] = self.robot.yaw[idx]


def make_sensor(world: SwarmWorld, camera=None):
    """A :class:`warpswarm.sensor.DepthSensor` for every robot of ``world`` (static geometry from its scenes)."""
    from warpswarm.camera import POLICY_CAMERA
    from warpswarm.sensor import DepthSensor

    lay = world.layout
    static = [s.static_primitives() if s is not None else None for s in world.scenes]
    return DepthSensor(world.model, lay.trunk_body, lay.robot_env, lay.robot_of_body, static,
                       camera=camera or POLICY_CAMERA, device=str(world.device), env_origin=lay.env_origin)
