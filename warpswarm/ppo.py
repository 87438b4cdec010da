# SPDX-License-Identifier: Apache-2.0
"""PPO baseline (the paper's comparison against model-free RL, issue 7), trained with rsl-rl (``pip install
-e ".[ppo]"``, rsl-rl-lib 5.5.1).

The environment is our navigation training environment, unchanged: the same :class:`warpswarm.world.SwarmWorld`
scenes, the same frozen locomotion policy (by default the committed ``loco_go2.pt``), the same depth camera
(``warpswarm.camera.POLICY_CAMERA``, 16 x 12), the same 9 navigation observations, the same command map
(:func:`warpswarm.policies.nav_command`) at the same 15 Hz (4 simulation steps of 60 Hz per environment step), the
same per-robot resets and per-robot parameter draws as :class:`warpswarm.nav_train.NavTrainer`. Only the
optimiser differs: PPO on a reward instead of first-order gradients through the surrogate.

API decisions (rsl-rl 5.x):

* **One rsl-rl environment per robot.** :class:`SwarmNavVecEnv` is one :class:`rsl_rl.env.VecEnv` whose
  ``num_envs`` is every robot of every scene environment (``envs x robots_per_env``): the policy is decentralised
  and shared, each robot its own agent, exactly as our method trains one policy on every robot's data.
* **Observations** are a ``TensorDict`` with two groups: ``"depth"`` ``[n, 1, 12, 16]`` (the normalised inverse depth
  :meth:`warpswarm.rollout.PolicyDriver.nav_inputs` gives our policy) and ``"nav"`` ``[n, 9]``
  (:data:`warpswarm.policies.NAV_OBS_FIELDS`). Actor and critic see both (no privileged critic: the baseline
  gets the robot's own information only). The model is rsl-rl's ``CNNModel``, which fits: it encodes every 4-D
  group with a CNN, concatenates the 1-D groups and runs an MLP. Its CNN repeats the convolution stack of our
  :class:`warpswarm.policies.NavPolicy` (32 k2 s2, 64 k3, 128 k3 -> 128 x 2 x 4 = 1024 features), so the image
  encoder is not the difference. It is **feed-forward**: rsl-rl 5.5.1's ``RNNModel`` takes 1-D groups only and
  ``CNNModel`` has no recurrence, so a CNN + GRU actor would need a model class of our own. Our method's policy
  has a GRU; the baseline sees the current image and odometry only. That is a real difference, stated here rather
  than hidden.
* **Action** = the 4 raw navigation outputs (Gaussian, rsl-rl's ``GaussianDistribution``), interpreted by
  :func:`warpswarm.policies.nav_command` exactly as our policy's outputs (bounded speed, yaw rate, heading).
* **Reward** = minus the per-step navigation loss: the same 8 terms (:data:`warpswarm.losses.NAV_LOSS_TERMS`) with
  the same coefficients (:class:`warpswarm.losses.NavLossConfig`), evaluated on the real simulated state, without
  gradient. The clearance and approach speed come from the same Warp proximity kernels, run through a forward-only
  :class:`warpswarm.bridge.NavigationSurrogate` of one control step pinned to the simulated trunk positions (its
  forward pass is then exactly the simulation); the command terms use the commanded velocity and heading, as our
  loss does. Averaged over the 20 steps of an 80-frame window and over the robots, the reward is minus our
  method's window loss (``tests/test_ppo.py`` checks the per-robot terms against the surrogate's kernel terms).
  Only ``velocity_form = "squared"`` (the default) is supported, with other robots weighed like static obstacles.
* **Done** on goal reached, turnover, the 20 s timeout (``extras["time_outs"]``, bootstrapped by rsl-rl) or a
  non-finite state; the robot is reset at once (fresh spawn and goal, gait clock, commands, maximum speed, gait
  frequency), as NavTrainer resets its robots at the end of a window.
* **Samples** are counted as robot-steps at 60 Hz (4 per robot per environment step), the unit of
  ``perf/robot_steps_per_s`` in our trainers. ``wall_s`` is the cumulative rollout + update time (the work
  :class:`warpswarm.nav_train.NavTrainer`'s ``perf/robot_steps_per_s`` times); ``elapsed_s`` (``train/ppo.py``)
  is the time since the first iteration began, checkpoint writes and logging included. World build and model
  construction are in neither (printed once).
* **Metrics** (one ``ppo_metrics.jsonl`` line per iteration): ``reward_per_step`` (mean over the iteration's
  robot-steps of the policy), ``loss/*`` (the navigation terms, same names as our trainer's), ``episodes/*``
  (counts of the episodes that ended in the iteration: success, timeout, turnover, non-finite; ``collision`` =
  ended episodes with a clearance below 0 at some step) and ``rate/*`` (those counts over the ended episodes,
  ``null`` when none ended), ``rate/robot_contact`` (share of robot-steps in contact range), ``ppo/*`` (rsl-rl's
  value, surrogate and entropy losses, learning rate, action std).
* **Training loop**: :class:`PPOTrainer` builds rsl-rl's ``OnPolicyRunner`` (algorithm, models, storage) without a
  log directory and drives its PPO with the same four calls as ``OnPolicyRunner.learn`` (``act``,
  ``process_env_step``, ``compute_returns``, ``update``), one iteration at a time, so that every iteration's
  losses, episode outcomes, samples and wall-clock land in ``ppo_metrics.jsonl`` and the project's progress bar
  runs; ``learn`` keeps the loss dictionary to itself and prints a console report every iteration. Checkpoints
  are ``OnPolicyRunner.save`` files (written to a temporary file and renamed) whose ``infos`` hold the resolved
  configs, so :func:`load_ppo_actor` and :class:`PPODriver` can rebuild the actor for evaluation.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import torch
import torch.nn.functional as F
import warp as wp

from warpswarm.camera import POLICY_CAMERA, CameraConfig
from warpswarm.config import SimConfig
from warpswarm.losses import NAV_LOSS_TERMS, NavLossConfig
from warpswarm.policies import NAV_ACTION_DIM, NAV_DEPTH_SHAPE, NAV_OBS_DIM
from warpswarm.rollout import NAV_EVERY, PolicyDriver
from warpswarm.world import CONTROL_DT

try:
    from rsl_rl.env import VecEnv
except ImportError as _err:  # the baseline is an optional extra
    raise ImportError("warpswarm.ppo needs rsl-rl: pip install -e '.[ppo]' (rsl-rl-lib==5.5.1)") from _err

__all__ = [
    "OBS_GROUPS",
    "PPOConfig",
    "PPOTrainConfig",
    "PPODriver",
    "PPOTrainer",
    "SwarmNavVecEnv",
    "example_observations",
    "export_ppo_actor",
    "load_ppo_actor",
    "rsl_rl_config",
    "step_loss_terms",
    "main",
]

OBS_GROUPS = {"actor": ["depth", "nav"], "critic": ["depth", "nav"]}
"""rsl-rl observation sets -> groups: actor and critic both see the depth image and the 9 navigation inputs."""

METRICS_FILE = "ppo_metrics.jsonl"
"""One JSON object per PPO iteration, in the run folder."""


@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """rsl-rl PPO hyperparameters and models (defaults: rsl-rl 5.5.1's PPO defaults, legged_gym's)."""

    learning_rate: float = 1.0e-3
    """Adam learning rate at the start (adapted by the KL schedule) [-]."""
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    """Learning-rate schedule: adapt to keep the KL divergence near desired_kl, or fixed."""
    desired_kl: float = 0.01
    """Target KL divergence per update for the adaptive schedule [-]."""
    gamma: float = 0.99
    """Discount per environment step (15 Hz: a 6.7 s horizon) [-]."""
    lam: float = 0.95
    """GAE lambda [-]."""
    clip_param: float = 0.2
    """PPO ratio clip (also the value clip) [-]."""
    entropy_coef: float = 0.01
    """Entropy bonus weight [-]."""
    value_loss_coef: float = 1.0
    """Value-loss weight [-]."""
    num_learning_epochs: int = 5
    """Passes over each rollout [-]."""
    num_mini_batches: int = 4
    """Mini-batches per pass [-]."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip [-]."""
    init_std: float = 1.0
    """Initial standard deviation of the Gaussian over the raw navigation outputs [-]."""
    actor_hidden_dims: tuple[int, ...] = (256, 128)
    """MLP widths after the CNN features and the 9 inputs, actor [-]."""
    critic_hidden_dims: tuple[int, ...] = (256, 128)
    """MLP widths, critic [-]."""
    activation: str = "elu"
    """Activation of the CNN and the MLPs (rsl-rl name: elu, relu, lrelu, tanh, ...)."""
    cnn_channels: tuple[int, ...] = (32, 64, 128)
    """Output channels per convolution (NavPolicy's stack) [-]."""
    cnn_kernels: tuple[int, ...] = (2, 3, 3)
    """Kernel size per convolution [px]."""
    cnn_strides: tuple[int, ...] = (2, 1, 1)
    """Stride per convolution [px]."""
    share_cnn: bool = False
    """Actor and critic share one CNN encoder (rsl-rl's share_cnn_encoders)."""
    use_clipped_value_loss: bool = True
    """Clip the value update to clip_param around the old value (in reward units, like rsl-rl's default)."""
    reward_scale: float = 1.0
    """Factor on the reward handed to rsl-rl (1: exactly minus the navigation loss; the logged reward and loss
    are always unscaled) [-]."""
    turnover_cost: Literal["none", "remaining"] = "remaining"
    """What a turnover costs PPO: ``remaining`` charges the step's loss once for every step left to the episode's
    timeout (falling is then never cheaper than standing there until the timeout), ``none`` only the step's loss.
    With ``none`` and an all-negative reward, ending the episode early is rewarded, and the first run here
    (1,000 iterations, position exchange) learned to fall: every training episode and 48 of 48 evaluation robots
    ended in a turnover. The logged reward stays minus the per-step loss either way."""

    def __post_init__(self) -> None:
        for name in ("learning_rate", "desired_kl", "clip_param", "num_learning_epochs", "num_mini_batches",
                     "max_grad_norm", "init_std", "reward_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PPOConfig.{name} must be > 0, got {getattr(self, name)}")
        if not (0.0 < self.gamma <= 1.0 and 0.0 <= self.lam <= 1.0):
            raise ValueError(f"need 0 < gamma <= 1 and 0 <= lam <= 1, got {self.gamma}, {self.lam}")
        if not len(self.cnn_channels) == len(self.cnn_kernels) == len(self.cnn_strides) >= 1:
            raise ValueError("cnn_channels, cnn_kernels and cnn_strides need one entry per convolution")


@dataclass(frozen=True, kw_only=True)
class PPOTrainConfig:
    """PPO baseline training on the navigation environment (the navigation fields mirror NavTrainConfig's)."""

    run_name: str = "ppo"
    """Run folder name under the runs root."""
    seed: int = 0
    """Seed of python, numpy and torch, the spawn sampler and the per-robot parameter draws [-]."""
    scene: str = "position_exchange"
    """Scene name (a ``scenes/<name>.usda``), a path to a ``.usda`` file, or ``training`` (the PPO comparison's
    training scenes cycled over the environments; CPU only)."""
    envs: int = 1
    """Independent scene environments [-]."""
    robots_per_env: int = 16
    """Robots per environment [-]; every robot is one rsl-rl environment."""
    iterations: int = 1500
    """PPO iterations (rollout + update) [-]."""
    steps_per_env: int = 24
    """Environment steps per robot per iteration (15 Hz policy steps; 24 = 96 simulation steps) [-]."""
    episode_timeout: float = 20.0
    """Episode length before a robot is reset (the paper's 20 s) [s]."""
    max_speed_range: tuple[float, float] = (0.51, 1.5)
    """Per-robot maximum speed drawn uniformly from this range at every reset [m/s]."""
    max_yaw_rate: float = 1.0
    """Yaw-rate command bound [rad/s]."""
    max_heading_offset: float = math.pi / 2
    """Bound of the planned heading relative to the current yaw [rad]."""
    loco_checkpoint: str | None = "default"
    """Frozen locomotion policy: ``default`` (the committed one), a path, or ``none`` (robots hold their stance)."""
    save_every: int = 250
    """Write a periodic checkpoint every this many iterations (``model_latest.pt`` every iteration; ~9 MB each with
    the optimiser state) [-]."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """rsl-rl PPO and model settings."""
    loss: NavLossConfig = field(default_factory=NavLossConfig)
    """Navigation loss coefficients; the reward is minus their weighted sum per step."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Forward simulation."""
    camera: CameraConfig = field(default_factory=lambda: POLICY_CAMERA)
    """Depth camera and its noise model."""

    def __post_init__(self) -> None:
        for name in ("envs", "robots_per_env", "iterations", "steps_per_env", "episode_timeout", "max_yaw_rate",
                     "max_heading_offset", "save_every"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PPOTrainConfig.{name} must be > 0, got {getattr(self, name)}")
        lo, hi = self.max_speed_range
        if not 0.0 <= lo <= hi:
            raise ValueError(f"max_speed_range must be (min, max) with 0 <= min <= max, got {self.max_speed_range}")
        if self.loss.velocity_form != "squared":
            raise ValueError("the PPO reward supports loss.velocity_form = 'squared' only")
        if self.loss.robots_apart:
            raise ValueError("the PPO reward weighs other robots like static obstacles: leave "
                             "loss.obstacle_robot_scale at 1 and loss.obstacle_robot_margin unset")
        if abs(self.sim.control_hz - 60.0) > 1e-9:
            raise ValueError("the navigation environment runs at sim.control_hz = 60 (4 frames per 15 Hz step)")

    @property
    def robots(self) -> int:
        """Total robots = rsl-rl environments [-]."""
        return self.envs * self.robots_per_env

    @property
    def max_episode_steps(self) -> int:
        """Environment steps of a full episode (300 for 20 s at 15 Hz) [-]."""
        return int(round(self.episode_timeout / (NAV_EVERY * CONTROL_DT)))


# ---------------------------------------------------------------------------------------------------------------
# Reward: the navigation loss per robot and step
# ---------------------------------------------------------------------------------------------------------------


def _soft_cosine(a: torch.Tensor, b: torch.Tensor, eps: float) -> torch.Tensor:
    na = torch.sqrt((a * a).sum(-1) + eps * eps)
    nb = torch.sqrt((b * b).sum(-1) + eps * eps)
    return (a * b).sum(-1) / (na * nb)


def step_loss_terms(cmd: torch.Tensor, prev_cmd: torch.Tensor, heading: torch.Tensor, target: torch.Tensor,
                    clearance: torch.Tensor, approach_speed: torch.Tensor, loss: NavLossConfig,
                    control_dt: float = NAV_EVERY * CONTROL_DT) -> torch.Tensor:
    """The unweighted navigation terms of one control step, per robot (``warpswarm_kernels.losses_nav``'s formulas:
    their mean over robots is what the surrogate's kernels accumulate for a one-step window).

    Args:
        cmd: [n, 2] planned (commanded) velocity v_p, world frame [m/s].
        prev_cmd: [n, 2] the previous step's command (zero after a reset) [m/s].
        heading: [n, 2] planned forward direction f (unit) [-].
        target: [n, 2] target velocity v_tgt at command time [m/s].
        clearance: [K, n] clearance d after each of the step's K simulation steps [m].
        approach_speed: [K, n] approach speed v_obs toward the nearest obstacle [m/s].
        loss: options (margin, sharpness, epsilons).
        control_dt: control period [s].

    Returns:
        [8, n] terms in :data:`NAV_LOSS_TERMS` order.
    """
    err = target - cmd
    acc = (cmd - prev_cmd) / control_dt
    gap = torch.clamp(loss.obstacle_margin - clearance, min=0.0)
    terms = {
        "velocity": (err * err).sum(-1),
        "obstacle": (approach_speed * gap * gap).mean(0),
        "collision": (approach_speed * F.softplus(-loss.collision_sharpness * clearance)).mean(0),
        "speed": (cmd * cmd).sum(-1),
        "acceleration": (acc * acc).sum(-1),
        "direction": 1.0 - _soft_cosine(heading, cmd, loss.cosine_eps),
        "target_direction": 1.0 - _soft_cosine(heading, target, loss.cosine_eps),
        "time": -torch.log(torch.linalg.vector_norm(cmd, dim=-1) + loss.time_eps),
    }
    return torch.stack([terms[name] for name in NAV_LOSS_TERMS])


# ---------------------------------------------------------------------------------------------------------------
# Environment
# ---------------------------------------------------------------------------------------------------------------


def _zero_stats(device: torch.device) -> dict[str, Any]:
    return {"robot_steps": 0, "env_steps": 0, "reward_sum": 0.0, "terms_sum": torch.zeros(len(NAV_LOSS_TERMS),
            dtype=torch.float64, device=device), "contact_steps": 0, "finished": 0, "success": 0, "timeout": 0,
            "turnover": 0, "nonfinite": 0, "collision": 0}


class SwarmNavVecEnv(VecEnv):
    """The navigation training environment as an rsl-rl vectorised environment (module docstring: the decisions).

    Args:
        cfg: the run's configuration (navigation fields, loss, simulation, camera).
        scenes: one :class:`warpswarm.scenes.schema.Scene` per environment.
        device: Warp/torch device.
        loco: the frozen :class:`warpswarm.policies.LocoPolicy` (``None``: robots hold their stance).
    """

    def __init__(self, cfg: PPOTrainConfig, scenes: list, device: str, loco=None):
        from warpswarm.bridge import NavigationSurrogate
        from warpswarm.config import config_to_dict
        from warpswarm.nav_train import environment_generators, scene_obstacles_xy
        from warpswarm.rollout import make_sensor
        from warpswarm.world import SwarmWorld

        self.config = cfg
        self.cfg = config_to_dict(cfg)
        self.world = SwarmWorld(scenes, n_envs=len(scenes), robots_per_env=cfg.robots_per_env, device=device,
                                seed=cfg.seed, **cfg.sim.world_kwargs())
        self.device = torch.device(wp.device_to_torch(self.world.device))
        n = self.world.n_robots
        self.num_envs = n
        self.num_actions = NAV_ACTION_DIM
        self.max_episode_length = cfg.max_episode_steps
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        self.driver = PolicyDriver(self.world, loco=loco, nav=None, seed=cfg.seed,
                                   sensor=make_sensor(self.world, cfg.camera))
        # per-environment generators, seeded as NavTrainer's: the same first robot parameters as our method's run
        self.env_gens = environment_generators(cfg.seed, len(scenes))
        self.delay = torch.ones(n, dtype=torch.int32, device=self.device)
        self.alpha = torch.zeros(n, device=self.device)
        # one pinned control step, forward only: the proximity kernels evaluated on the simulated positions
        self.surrogate = NavigationSurrogate(num_robots=n, num_control_steps=1, decimation=NAV_EVERY, dt=CONTROL_DT,
                                             robots_per_env=cfg.robots_per_env, grad_decay=None, loss=cfg.loss,
                                             device=self.device, use_graph=False)
        obstacles = [scene_obstacles_xy(s) for s in scenes]
        self.surrogate.set_obstacles(cylinders=[o[0] for o in obstacles], boxes=[o[1] for o in obstacles])
        weights = cfg.loss.weights()
        self.weights = torch.tensor([weights[k] for k in NAV_LOSS_TERMS], device=self.device)
        self.active_terms = [k for k in NAV_LOSS_TERMS if weights[k] != 0.0]
        self.cmd_history = torch.zeros(2, n, 2, device=self.device)
        self.collided = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.last_step: dict[str, torch.Tensor] = {}
        self.stats = _zero_stats(self.device)
        self.total_robot_steps = 0
        with torch.inference_mode(False), torch.no_grad():
            self.draw_robot_parameters(torch.arange(n))
            self._obs = self._observe()

    # ------------------------------------------------------------------ pieces
    def draw_robot_parameters(self, ids: torch.Tensor) -> None:
        """Per-robot maximum speed and gait frequency (and the point-mass response, drawn to keep the generators
        in step with NavTrainer's) from each robot's environment generator."""
        from warpswarm.nav_train import draw_robot_parameters

        draw_robot_parameters(ids, driver=self.driver, env_gens=self.env_gens,
                              robots_per_env=self.config.robots_per_env,
                              max_speed_range=self.config.max_speed_range, delay=self.delay, alpha=self.alpha)

    def _observe(self):
        from tensordict import TensorDict

        depth, obs = self.driver.nav_inputs()
        return TensorDict({"depth": depth, "nav": obs}, batch_size=[self.num_envs], device=self.device)

    def proximity(self, positions: torch.Tensor, cmd: torch.Tensor, heading: torch.Tensor, target: torch.Tensor):
        """Run the one-step surrogate (forward only) on the step's simulated positions.

        Args:
            positions: [K+1, n, 3] simulated trunk positions before and after each simulation step [m].
            cmd, heading, target: [n, 2] the step's command, planned direction and target velocity.

        Returns:
            The surrogate's :class:`warpswarm.bridge.NavOutputs` (``terms`` = robot means of the 8 terms).
        """
        pos = positions.clone()
        pos[..., 2] = 0.0  # the point mass moves in the ground plane
        self.surrogate.set_episode(positions=pos, initial_velocity=torch.zeros(self.num_envs, 2, device=self.device),
                                   command_history=self.cmd_history, delay=self.delay, alpha=self.alpha,
                                   target_velocity=target.unsqueeze(0))
        return self.surrogate(cmd.unsqueeze(0), heading.unsqueeze(0))

    # ------------------------------------------------------------------ VecEnv
    def get_observations(self):
        """The current observations (after the last step's resets)."""
        return self._obs

    def step(self, actions: torch.Tensor):
        """One 15 Hz navigation step: command, 4 simulation steps, reward, done, per-robot resets.

        Args:
            actions: [n, 4] raw navigation outputs.

        Returns:
            (observations after resets, reward [n], done [n] bool, extras with ``time_outs`` [n] and ``log``).
        """
        # the runner rolls out under inference_mode; the driver's state must stay ordinary tensors, which reset()
        # later writes into in place
        with torch.inference_mode(False), torch.no_grad():
            return self._step(actions.detach().clone().to(self.device, torch.float32))

    def _step(self, actions: torch.Tensor):
        from warpswarm.policies import nav_command

        drv, world, cfg = self.driver, self.world, self.config
        n = self.num_envs
        target = drv.target_velocity()
        cmd = nav_command(actions, drv.robot.yaw, drv.max_speed, max_yaw_rate=cfg.max_yaw_rate,
                          max_heading_offset=cfg.max_heading_offset)
        heading = torch.stack([torch.cos(cmd.heading), torch.sin(cmd.heading)], dim=-1)
        drv.cmd_vel_yaw, drv.cmd_yaw_rate, drv.cmd_heading = cmd.vel_yaw_frame, cmd.yaw_rate, cmd.heading
        positions = [drv.robot.pos.clone()]
        for _ in range(NAV_EVERY):
            drv.locomotion_step()
            world.step()
            positions.append(drv.robot.pos.clone())
        positions = torch.stack(positions)
        out = self.proximity(positions, cmd.vel_world, heading, target)
        terms = step_loss_terms(cmd.vel_world, self.cmd_history[-1], heading, target, out.clearance,
                                out.approach_speed, cfg.loss)
        loss = (self.weights[:, None] * terms).sum(0)
        bad = ~torch.isfinite(loss) | ~torch.isfinite(positions).all(dim=-1).all(dim=0)
        reward = torch.where(bad, torch.zeros_like(loss), -loss)
        scaled = reward * cfg.ppo.reward_scale if cfg.ppo.reward_scale != 1.0 else reward
        contact = (out.clearance < 0.0).any(dim=0) & ~bad
        self.collided |= contact
        self.last_step = {"positions": positions, "cmd": cmd.vel_world, "heading": heading, "target": target,
                          "command_history": self.cmd_history, "clearance": out.clearance, "terms": terms,
                          "surrogate_terms": out.terms, "loss": loss}
        self.cmd_history = torch.stack([self.cmd_history[-1], cmd.vel_world])

        self.episode_length_buf += 1
        success = torch.as_tensor(world.reached_goal(), device=self.device) & ~bad
        turnover = torch.as_tensor(world.turned_over(), device=self.device) & ~success & ~bad
        timeout = (self.episode_length_buf >= self.max_episode_length) & ~success & ~turnover & ~bad
        done = success | turnover | timeout | bad
        if cfg.ppo.turnover_cost == "remaining":
            left = (self.max_episode_length - self.episode_length_buf).clamp(min=0).to(scaled.dtype)
            scaled = torch.where(turnover, scaled - left * loss.detach() * cfg.ppo.reward_scale, scaled)

        s = self.stats
        good = ~bad
        s["robot_steps"] += n * NAV_EVERY
        s["env_steps"] += n
        s["reward_sum"] += float(reward.sum())
        s["terms_sum"] += torch.where(good[None], terms, torch.zeros_like(terms)).sum(1).double()
        s["contact_steps"] += int(contact.sum())
        s["finished"] += int(done.sum())
        s["success"] += int(success.sum())
        s["turnover"] += int(turnover.sum())
        s["timeout"] += int(timeout.sum())
        s["nonfinite"] += int(bad.sum())
        s["collision"] += int((self.collided & done).sum())
        self.total_robot_steps += n * NAV_EVERY

        extras = {"time_outs": timeout.float(),
                  "log": {"/nav/loss": loss.mean(), "/episodes/success": success.float().sum(),
                          "/episodes/collision": (self.collided & done).float().sum()}}
        ids = done.nonzero().squeeze(-1)
        if ids.numel():
            self.reset_robots(ids)
        self._obs = self._observe()
        return self._obs, scaled, done, extras

    def reset_robots(self, ids: torch.Tensor) -> None:
        """Reset robots individually (NavTrainer's resets): world, driver state, parameters, command history."""
        idx = ids.cpu().numpy()
        self.world.reset_robots(idx)
        self.driver.reset(idx)
        self.draw_robot_parameters(ids)
        self.cmd_history[:, ids] = 0.0
        self.collided[ids] = False
        self.episode_length_buf[ids] = 0

    def pop_stats(self) -> dict[str, Any]:
        """Counters since the last call (reward and term sums over robot env-steps, finished-episode outcomes)."""
        s, self.stats = self.stats, _zero_stats(self.device)
        return s


def example_observations(n: int = 1, device: str | torch.device = "cpu"):
    """A zero observation ``TensorDict`` of the environment's layout (for building models without a world)."""
    from tensordict import TensorDict

    return TensorDict({"depth": torch.zeros(n, *NAV_DEPTH_SHAPE, device=device),
                       "nav": torch.zeros(n, NAV_OBS_DIM, device=device)}, batch_size=[n], device=device)


# ---------------------------------------------------------------------------------------------------------------
# rsl-rl configuration, training
# ---------------------------------------------------------------------------------------------------------------


def rsl_rl_config(cfg: PPOTrainConfig) -> dict:
    """The rsl-rl 5.x train configuration (a plain dict, as ``OnPolicyRunner`` takes it)."""
    p = cfg.ppo
    cnn = {"output_channels": list(p.cnn_channels), "kernel_size": list(p.cnn_kernels), "stride": list(p.cnn_strides),
           "activation": p.activation, "flatten": True}

    def model(hidden: tuple[int, ...]) -> dict:
        return {"class_name": "rsl_rl.models:CNNModel", "hidden_dims": list(hidden), "activation": p.activation,
                "obs_normalization": False, "cnn_cfg": dict(cnn)}

    return {
        "num_steps_per_env": cfg.steps_per_env,
        "save_interval": cfg.save_every,
        "check_for_nan": True,
        "run_name": cfg.run_name,
        "obs_groups": {k: list(v) for k, v in OBS_GROUPS.items()},
        "actor": {**model(p.actor_hidden_dims),
                  "distribution_cfg": {"class_name": "rsl_rl.modules:GaussianDistribution", "init_std": p.init_std,
                                       "std_type": "scalar"}},
        "critic": model(p.critic_hidden_dims),
        "algorithm": {"class_name": "rsl_rl.algorithms:PPO", "learning_rate": p.learning_rate,
                      "schedule": p.schedule, "desired_kl": p.desired_kl, "gamma": p.gamma, "lam": p.lam,
                      "clip_param": p.clip_param, "entropy_coef": p.entropy_coef,
                      "value_loss_coef": p.value_loss_coef, "num_learning_epochs": p.num_learning_epochs,
                      "num_mini_batches": p.num_mini_batches, "max_grad_norm": p.max_grad_norm,
                      "use_clipped_value_loss": p.use_clipped_value_loss, "share_cnn_encoders": p.share_cnn},
    }


def _rate(count: int, total: int) -> float | None:
    return count / total if total else None


class PPOTrainer:
    """rsl-rl PPO on :class:`SwarmNavVecEnv`, one iteration per :meth:`iteration` call.

    On a CPU shared with MuJoCo call ``torch.set_num_threads(1)`` first (``train/ppo.py`` does): on this 2-core
    machine the PPO update of 4 robots took 11.4 s with torch's 2 threads and 0.18 s with one.

    Args:
        cfg: the run configuration.
        scenes: one scene per environment.
        device: Warp/torch device.
        loco: the frozen locomotion policy.
    """

    def __init__(self, cfg: PPOTrainConfig, scenes: list, device: str, loco=None):
        import contextlib
        import io

        from rsl_rl.runners import OnPolicyRunner

        self.cfg = cfg
        self.env = SwarmNavVecEnv(cfg, scenes, device, loco=loco)
        torch.manual_seed(cfg.seed)  # initial weights
        self.train_cfg = rsl_rl_config(cfg)
        # the runner prints its models and observation sets; keep them for the run folder instead of the console
        self.construction_log = io.StringIO()
        with contextlib.redirect_stdout(self.construction_log):
            self.runner = OnPolicyRunner(self.env, self.train_cfg, log_dir=None, device=str(self.env.device))
        self.alg = self.runner.alg
        self.obs = self.env.get_observations().to(self.runner.device)
        self.alg.train_mode()
        self.iterations_done = 0
        self.samples = 0
        self.wall_s = 0.0

    def iteration(self) -> dict[str, Any]:
        """One rollout of ``steps_per_env`` steps per robot and one PPO update; returns the metrics record."""
        from rsl_rl.utils import check_nan

        alg, env = self.alg, self.env
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(self.cfg.steps_per_env):
                actions = alg.act(self.obs)
                obs, rewards, dones, extras = env.step(actions.to(env.device))
                check_nan(obs, rewards, dones)
                self.obs = obs.to(self.runner.device)
                alg.process_env_step(self.obs, rewards.to(self.runner.device), dones.to(self.runner.device), extras)
            alg.compute_returns(self.obs)
        t1 = time.perf_counter()
        losses = alg.update()
        t2 = time.perf_counter()
        self.iterations_done += 1
        self.runner.current_learning_iteration = self.iterations_done
        s = env.pop_stats()
        self.samples += s["robot_steps"]
        self.wall_s += t2 - t0
        steps = max(s["env_steps"], 1)
        valid = max(s["env_steps"] - s["nonfinite"], 1)
        rec: dict[str, Any] = {
            "iteration": self.iterations_done,
            "samples": self.samples,
            "wall_s": round(self.wall_s, 4),
            "collect_s": round(t1 - t0, 4),
            "learn_s": round(t2 - t1, 4),
            "reward_per_step": s["reward_sum"] / steps,
            "loss/total": -s["reward_sum"] / steps,
        }
        terms = (s["terms_sum"] / valid).tolist()
        for name, value in zip(NAV_LOSS_TERMS, terms, strict=True):
            if name in env.active_terms:
                rec[f"loss/{name}"] = value
        finished = s["finished"]
        rec["episodes/finished"] = finished
        for key in ("success", "collision", "timeout", "turnover", "nonfinite"):
            rec[f"episodes/{key}"] = s[key]
            rec[f"rate/{key}"] = _rate(s[key], finished)
        rec["rate/robot_contact"] = s["contact_steps"] / steps
        rec["perf/robot_steps_per_s"] = s["robot_steps"] / max(t2 - t0, 1e-9)
        for key, value in losses.items():
            rec[f"ppo/{key}"] = float(value)
        rec["ppo/learning_rate"] = float(alg.learning_rate)
        rec["ppo/action_std"] = float(alg.get_policy().output_std.detach().mean())
        return rec

    def save(self, path: str | Path) -> Path:
        """Write an ``OnPolicyRunner.save`` checkpoint atomically (temporary file + rename); ``infos`` holds the
        configs :func:`load_ppo_actor` needs."""
        from warpswarm.config import config_to_dict

        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        infos = {"config": config_to_dict(self.cfg), "rsl_rl": self.train_cfg, "samples": self.samples,
                 "wall_s": self.wall_s}
        self.runner.save(str(tmp), infos=infos)
        os.replace(tmp, path)
        return path


# ---------------------------------------------------------------------------------------------------------------
# Evaluation hook
# ---------------------------------------------------------------------------------------------------------------


def _read_ppo_checkpoint(path: str | Path) -> dict:
    from warpswarm.runs import CheckpointMismatchError, CheckpointNotFoundError

    p = Path(path)
    if not p.is_file():
        raise CheckpointNotFoundError(f"no PPO checkpoint at {p}")
    payload = torch.load(p, map_location="cpu", weights_only=True)
    infos = payload.get("infos") or {}
    if "actor_state_dict" not in payload or "rsl_rl" not in infos or "config" not in infos:
        raise CheckpointMismatchError(f"{p} is not a checkpoint of train/ppo.py (no actor or configs)")
    return payload


def load_ppo_actor(path: str | Path, device: str | torch.device = "cpu"):
    """The trained rsl-rl actor of a ``train/ppo.py`` checkpoint, in eval mode, and the run's config dict.

    Returns:
        (actor, config): the ``CNNModel`` (call it on an observation ``TensorDict``; without ``stochastic_output``
        it returns the Gaussian's mean) and ``config_to_dict`` of the run's :class:`PPOTrainConfig`.
    """
    from rsl_rl.utils import resolve_class

    payload = _read_ppo_checkpoint(path)
    train_cfg = payload["infos"]["rsl_rl"]
    actor_class, actor_kwargs = resolve_class(train_cfg["actor"])
    actor = actor_class(example_observations(1), train_cfg["obs_groups"], "actor", NAV_ACTION_DIM, **actor_kwargs)
    actor.load_state_dict(payload["actor_state_dict"])
    return actor.to(device).eval(), payload["infos"]["config"]


def export_ppo_actor(checkpoint: str | Path, out: str | Path) -> Path:
    """Write the actor of a ``train/ppo.py`` checkpoint alone (no critic, no optimiser: ~1/6 of the size), loadable
    by :func:`load_ppo_actor` and ``train/eval.py --ppo``; atomic (temporary file + rename)."""
    from warpswarm.runs import torch_save_atomic

    payload = _read_ppo_checkpoint(checkpoint)
    return torch_save_atomic({k: payload[k] for k in ("actor_state_dict", "iter", "infos")}, out)


class PPODriver(PolicyDriver):
    """A trained PPO actor in place of the navigation policy: usable wherever a :class:`PolicyDriver` is
    (:func:`warpswarm.evaluate.record_episode`, recording). Acts deterministically (the Gaussian's mean).

    Args:
        world: the swarm.
        actor: the rsl-rl actor (:func:`load_ppo_actor`).
        loco: the locomotion policy (``None``: stance).
        sensor: depth sensor (default: one with ``camera``).
        camera: camera of the default sensor (default :data:`warpswarm.camera.POLICY_CAMERA`).
        max_yaw_rate, max_heading_offset: the command bounds the actor was trained with.
        max_speed, seed: as :class:`PolicyDriver`.
    """

    def __init__(self, world, actor, *, loco=None, sensor=None, camera: CameraConfig | None = None,
                 max_yaw_rate: float = 1.0, max_heading_offset: float = math.pi / 2, max_speed=None, seed: int = 0):
        from warpswarm.rollout import make_sensor

        super().__init__(world, loco=loco, nav=None, sensor=sensor or make_sensor(world, camera), max_speed=max_speed,
                         seed=seed)
        self.actor = actor.to(self.device).eval()
        self.max_yaw_rate = float(max_yaw_rate)
        self.max_heading_offset = float(max_heading_offset)

    @classmethod
    def from_config(cls, world, actor, config: dict, *, loco=None, sensor=None, **kw) -> PPODriver:
        """A driver for ``actor`` with the camera and command bounds of its run's stored config (the second value
        :func:`load_ppo_actor` returns); ``kw`` as the constructor (``max_speed``, ``seed``)."""
        from warpswarm.config import config_from_dict

        cfg = config_from_dict(PPOTrainConfig, config)
        return cls(world, actor, loco=loco, sensor=sensor, camera=cfg.camera, max_yaw_rate=cfg.max_yaw_rate,
                   max_heading_offset=cfg.max_heading_offset, **kw)

    @classmethod
    def from_checkpoint(cls, world, path: str | Path, *, loco=None, sensor=None, **kw) -> PPODriver:
        """Load the actor of a ``train/ppo.py`` checkpoint (:meth:`from_config` with its stored config)."""
        actor, config = load_ppo_actor(path)
        return cls.from_config(world, actor, config, loco=loco, sensor=sensor, **kw)

    @torch.no_grad()
    def navigation_command(self) -> None:
        """The actor's command (every 4th control step, from :meth:`PolicyDriver.act`)."""
        from tensordict import TensorDict

        from warpswarm.policies import nav_command

        depth, obs = self.nav_inputs()
        n = self.world.n_robots
        out = self.actor(TensorDict({"depth": depth, "nav": obs}, batch_size=[n], device=self.device))
        cmd = nav_command(out, self.robot.yaw, self.max_speed, max_yaw_rate=self.max_yaw_rate,
                          max_heading_offset=self.max_heading_offset)
        self.cmd_vel_yaw, self.cmd_yaw_rate, self.cmd_heading = cmd.vel_yaw_frame, cmd.yaw_rate, cmd.heading


# ---------------------------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------------------------


def _write_line(f, record: dict) -> None:
    import json

    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in record.items()}
    f.write(json.dumps(clean) + "\n")
    f.flush()


def main(argv=None) -> int:
    """``train/ppo.py``: returns the exit status (2 on a bad request, nothing written)."""
    import argparse
    import dataclasses
    import sys

    from warpswarm.config import add_dataclass_args, config_from_namespace
    from warpswarm.loco_train import resolve_device
    from warpswarm.nav_train import build_scenes
    from warpswarm.runs import RunDir, seed_everything, setup_or_discard
    from warpswarm.scenes import SceneError
    from warpswarm.world import WorldError

    parser = argparse.ArgumentParser(prog="train/ppo.py", allow_abbrev=False,
                                     description="Train the PPO baseline (rsl-rl) on the navigation environment.")
    add_dataclass_args(parser, PPOTrainConfig)
    group = parser.add_argument_group("run")
    group.add_argument("--runs-root", default="runs", help="folder holding run folders (default: %(default)s)")
    group.add_argument("--force", action="store_true", help="delete an existing run of the same name first")
    parser.add_argument("--n", type=int, default=None, help="robots per environment (alias of --robots-per-env)")
    parser.add_argument("--test", action="store_true",
                        help="smoke run for CI: 1 environment of --n robots, 2 iterations of 8 steps per robot")
    parser.add_argument("--export-actor", nargs=2, metavar=("CKPT", "OUT"), default=None,
                        help="write the actor of checkpoint CKPT alone to OUT (for train/eval.py --ppo) and exit")
    args = parser.parse_args(argv)
    if args.export_actor is not None:
        from warpswarm.runs import CheckpointMismatchError, CheckpointNotFoundError

        try:
            out = export_ppo_actor(*args.export_actor)
        except (CheckpointNotFoundError, CheckpointMismatchError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"wrote {out}")
        return 0
    try:
        cfg = config_from_namespace(PPOTrainConfig, args)
        if args.n is not None:
            cfg = dataclasses.replace(cfg, robots_per_env=args.n)
        if args.test:
            cfg = dataclasses.replace(cfg, envs=1, iterations=2, steps_per_env=8, save_every=1,
                                      run_name=cfg.run_name + "-test")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    device = resolve_device(cfg.sim.device)
    if device == "cpu":
        torch.set_num_threads(1)
        print(f"warpswarm: no GPU in use, training on the CPU ({cfg.sim.cpu_engine()}); use a small --n",
              file=sys.stderr)
    try:
        scenes = build_scenes(cfg.scene, cfg.envs)
        for s in scenes:
            if cfg.robots_per_env > s.max_robots:
                raise WorldError(f"scene {s.name!r} can spawn at most {s.max_robots} robots, asked for "
                                 f"{cfg.robots_per_env}")
    except (SceneError, WorldError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    loco = None
    if cfg.loco_checkpoint not in (None, "none"):
        from warpswarm.checkpoints import load_loco_policy

        loco = load_loco_policy(cfg.loco_checkpoint)
    run = RunDir.create(args.runs_root, cfg.run_name, cfg, force=args.force or args.test)
    seed_everything(cfg.seed)
    t_setup = time.perf_counter()
    trainer = setup_or_discard(run, False, lambda: PPOTrainer(cfg, scenes, device, loco=loco), (WorldError,))
    (run.path / "rsl_rl_models.txt").write_text(trainer.construction_log.getvalue())
    print(f"built {trainer.env.num_envs} robots ({cfg.envs} x {cfg.robots_per_env}, {cfg.scene}) and the rsl-rl "
          f"models in {time.perf_counter() - t_setup:.1f} s", file=sys.stderr)
    bar = run.progress(cfg.iterations, desc="ppo")
    t_start = time.perf_counter()
    with open(run.path / METRICS_FILE, "w", encoding="utf-8") as f:
        for it in bar:
            rec = trainer.iteration()
            rec["elapsed_s"] = round(time.perf_counter() - t_start, 4)
            _write_line(f, {"step": it + 1, "time": time.time(), **rec})
            bar.set_postfix(reward=f"{rec['reward_per_step']:.3f}", done=rec["episodes/finished"],
                            success=rec["episodes/success"])
            trainer.save(run.checkpoint_dir / "model_latest.pt")
            if (it + 1) % cfg.save_every == 0 or it + 1 == cfg.iterations:
                trainer.save(run.checkpoint_dir / f"model_{it + 1}.pt")
    bar.close()
    rate = trainer.samples / max(trainer.wall_s, 1e-9)
    print(f"done: {run.path} ({trainer.samples} robot-steps in {trainer.wall_s:.1f} s, {rate:.0f} robot-steps/s; "
          f"checkpoint {run.checkpoint_dir / 'model_latest.pt'})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    import sys

    from warpswarm.runs import run_cli

    sys.exit(run_cli(main))
