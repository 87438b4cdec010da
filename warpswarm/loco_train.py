# SPDX-License-Identifier: Apache-2.0
"""Locomotion training (paper Supp. Table 1 and section 3): Newton simulates the full Go2 forward; the loss is
differentiated through the single-rigid-body surrogate pinned to the simulated base by detached residuals.

One optimisation step = ``sim_steps_per_opt_step`` (20) control steps of every robot at 60 Hz; the graph is cut at
each step. Commands (velocity in the yaw frame, yaw rate, heading) are resampled per robot on reset and every few
seconds; fallen robots (roll or pitch beyond 0.5 rad, trunk too low) and robots past the episode timeout reset
individually.
"""

from __future__ import annotations

import math
import pickle
import time
from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from warpswarm.checkpoints import world_state_from_tensors, world_state_to_tensors
from warpswarm.config import LocoTrainConfig
from warpswarm.rollout import foot_positions, robot_tensors
from warpswarm.world import CONTROL_DT, SwarmWorld

CONTACT_HEIGHT = 0.022 + 0.015
"""A foot whose sphere centre is below this height [m] counts as on the ground."""

GRAD_CLIP = 1.0
"""Gradients are clipped to this global norm before each AdamW step (back-propagation through time through a
contact surrogate produces occasional large gradients; the paper does not state its clipping)."""

COMMAND_PERIOD = (2.0, 6.0)
"""Commands are resampled after a uniform random time in this range [s]."""


def loss_config(cfg: LocoTrainConfig):
    """The surrogate's loss configuration: the training config's, with the bridge's own swing term switched off
    (warpswarm evaluates the swing-leg loss on the *commanded* feet, :func:`swing_loss`)."""
    import dataclasses

    return dataclasses.replace(cfg.loss, swing=0.0)




def commanded_feet(q_target: torch.Tensor, pos: torch.Tensor, quat: torch.Tensor) -> torch.Tensor:
    """Foot-sphere centres the joint targets command (:func:`warpswarm.trot.leg_fk`), placed on the (detached)
    simulated trunk pose.

    Args:
        q_target: [..., 12] joint targets [rad].
        pos: [..., 3] trunk position [m]; quat: [..., 4] trunk orientation xyzw.

    Returns:
        [..., 4, 3] foot positions in the same frame as ``pos`` [m].
    """
    from warpswarm.policies import quat_rotate
    from warpswarm.trot import leg_fk

    foot_trunk = leg_fk(q_target)
    quat4 = quat.unsqueeze(-2).expand(*foot_trunk.shape[:-1], 4)
    return pos.unsqueeze(-2) + quat_rotate(quat4, foot_trunk)


def swing_loss(q_target: torch.Tensor, window: dict) -> torch.Tensor:
    """Swing-leg loss ``||p_leg - p_leg_ref||^2`` over swing feet, on the feet the targets command.

    The residual-pinned variant (foot = simulated foot, gradient through the commanded kinematics) never sees the
    PD lag close, so its gradient keeps pushing the targets outward; in training here that grew the joint offsets
    past 1 rad within 150 steps and the robots fell. Evaluated on the commanded feet the term has a finite optimum:
    targets that put the commanded foot on the quadratic swing reference.

    Args:
        q_target: [T, n, 12] joint targets [rad] (differentiable).
        window: the rollout window (``pos``/``quat`` [T+1, n, ...], ``swing`` [T, n, 4], ``foot_ref`` [T, n, 4, 3]).
    """
    feet = commanded_feet(q_target, window["pos"][1:], window["quat"][1:])
    err = ((feet - window["foot_ref"]) ** 2).sum(-1) * window["swing"]
    return err.sum(-1).mean()


def robot_snapshot(robot) -> dict[str, torch.Tensor]:
    """Copies of the trunk and joint state a locomotion window records (``RobotTensors`` views change every step)."""
    return {"pos": robot.pos.clone(), "quat": robot.quat.clone(), "vel": robot.lin_vel.clone(),
            "ang_vel": robot.ang_vel_body.clone(), "q": robot.leg_q.clone(), "qd": robot.leg_qd.clone()}


def load_window(surrogate, w: dict) -> None:
    """Hand a recorded window (simulated states and references, detached) to the rigid-body surrogate."""
    surrogate.set_episode(base_pos=w["pos"], base_quat=w["quat"], base_vel=w["vel"], base_ang_vel=w["ang_vel"],
                          joint_q=w["q"], joint_qd=w["qd"], stance=w["stance"], swing=w["swing"],
                          foot_ref=w["foot_ref"], v_ref=w["v_ref"], yaw_ref=w["yaw_ref"],
                          yaw_rate_ref=w["yaw_rate_ref"])


def anchor_loss(anchor, joint_target: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """Mean over robots and frames of the squared joint-target difference to the ``anchor`` policy on the same
    observations (0 without one)."""
    if anchor is None:
        return joint_target.new_zeros(())
    with torch.no_grad():
        ref = anchor.joint_targets(anchor(obs))
    return ((joint_target - ref) ** 2).sum(-1).mean()


@dataclass
class Commands:
    """Per-robot locomotion commands (all [n] or [n, 2] torch tensors)."""

    vel_yaw: torch.Tensor  # [n, 2] commanded velocity in the yaw frame [m/s]
    yaw_rate: torch.Tensor  # [n] [rad/s]
    heading: torch.Tensor  # [n] planned heading [rad]
    max_speed: torch.Tensor  # [n] [m/s]
    next_resample: torch.Tensor  # [n] sim time of the next resample [s]


class LocoTrainer:
    """Trains :class:`warpswarm.policies.LocoPolicy` on a flat-ground swarm.

    Args:
        cfg: training configuration.
        device: Warp/torch device (``cpu`` or ``cuda:0``).
        policy: an existing policy to continue from (default: a fresh one).
    """

    def __init__(self, cfg: LocoTrainConfig, device: str, policy=None):
        from warpswarm.bridge import LocomotionSurrogate
        from warpswarm.gait import TrotGait
        from warpswarm.losses import locomotion_loss_registry
        from warpswarm.policies import LocoPolicy
        from warpswarm.runs import NanGuard

        self.cfg = cfg
        self.world = SwarmWorld(None, n_envs=cfg.envs, robots_per_env=cfg.robots_per_env, device=device,
                                grid_spacing=cfg.grid_spacing, seed=cfg.seed, **cfg.sim.world_kwargs())
        self.device = torch.device(wp.device_to_torch(self.world.device))
        n = self.world.n_robots
        self.n = n
        self.gen = torch.Generator(device="cpu")
        self.gen.manual_seed(cfg.seed)
        self.policy = (policy or LocoPolicy()).to(self.device)
        self.optimizer = torch.optim.AdamW(self.policy.parameters(), lr=cfg.lr, betas=cfg.betas,
                                           weight_decay=cfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(self.optimizer, T_max=cfg.opt_steps,
                                                                    eta_min=cfg.lr_min)
        self.gait = TrotGait(n, freq_range=cfg.gait_freq_range, swing_ratio=cfg.swing_ratio,
                             apex_height=cfg.swing_apex_height, device=self.device, generator=self.gen
                             if self.device.type == "cpu" else None)
        self.loss_cfg = loss_config(cfg)
        self.registry = locomotion_loss_registry(self.loss_cfg)
        self.swing_weight = cfg.loss.swing
        self.surrogate = LocomotionSurrogate(num_robots=n, num_steps=cfg.sim_steps_per_opt_step, dt=CONTROL_DT,
                                             loss=self.loss_cfg, device=self.device,
                                             use_graph=self.device.type == "cuda")
        self.guard = NanGuard()
        # the distilled policy the training is anchored to (set by set_anchor; a placeholder to load into on resume)
        self.anchor = None
        if cfg.init == "heuristic" and cfg.anchor_weight > 0:
            self.anchor = LocoPolicy().to(self.device).requires_grad_(False)
        self.robot = robot_tensors(self.world)
        self.episode_start = torch.zeros(n, device=self.device)
        self.cmd = Commands(torch.zeros(n, 2, device=self.device), torch.zeros(n, device=self.device),
                            self.robot.yaw.clone(), torch.ones(n, device=self.device),
                            torch.zeros(n, device=self.device))
        self.sim_time = 0.0
        self.step_count = 0
        self.falls = 0
        self.pushes = 0  # pushes in the current window (rate/pushed)
        self.resample_commands(torch.arange(n, device=self.device))
        self.gait.reset(foot_pos=foot_positions(self.world), random_phase=cfg.reset_random_phase)

    # ------------------------------------------------------------------ commands and resets
    def _rand(self, k: int) -> torch.Tensor:
        return torch.rand(k, generator=self.gen).to(self.device)

    def resample_commands(self, ids: torch.Tensor) -> None:
        """Draw new commands: maximum speed in ``max_speed_range``, a speed up to it in a random direction
        (forward-biased), a yaw rate in ``[-max_yaw_rate, max_yaw_rate]`` (zero for a third of the robots)."""
        k = ids.numel()
        if k == 0:
            return
        lo, hi = self.cfg.max_speed_range
        max_speed = lo + (hi - lo) * self._rand(k)
        scale = min(1.0, self.step_count / self.cfg.command_warmup) if self.cfg.command_warmup else 1.0
        fraction = self._rand(k)
        if self.cfg.full_speed_share > 0.0:
            fraction = torch.where(self._rand(k) < self.cfg.full_speed_share, torch.ones_like(fraction), fraction)
        speed = max_speed * fraction * scale
        # half the robots walk forward (+-30 deg), the rest in any direction
        forward = self._rand(k) < 0.5
        angle = torch.where(forward, (self._rand(k) - 0.5) * (math.pi / 3), (self._rand(k) * 2 - 1) * math.pi)
        standing = self._rand(k) < 0.1
        speed = torch.where(standing, torch.zeros_like(speed), speed)
        yaw_rate = (self._rand(k) * 2 - 1) * self.cfg.max_yaw_rate * scale
        yaw_rate = torch.where(self._rand(k) < 1 / 3, torch.zeros_like(yaw_rate), yaw_rate)
        self.cmd.vel_yaw[ids] = torch.stack([speed * torch.cos(angle), speed * torch.sin(angle)], dim=-1)
        self.cmd.yaw_rate[ids] = yaw_rate
        self.cmd.heading[ids] = self.robot.yaw[ids]
        self.cmd.max_speed[ids] = max_speed
        a, b = COMMAND_PERIOD
        self.cmd.next_resample[ids] = self.sim_time + a + (b - a) * self._rand(k)

    def fallen(self) -> torch.Tensor:
        r = self.robot
        return ((r.rpy[:, 0].abs() > self.cfg.fall_roll) | (r.rpy[:, 1].abs() > self.cfg.fall_pitch)
                | (r.pos[:, 2] < self.cfg.fall_min_height))

    def reset(self, ids: torch.Tensor) -> None:
        """Reset robots individually (world pose, gait clock, commands) without rebuilding the model."""
        if ids.numel() == 0:
            return
        self.world.reset_robots(ids.cpu().numpy())
        self.gait.reset(ids, foot_pos=foot_positions(self.world)[ids], random_phase=self.cfg.reset_random_phase)
        self.episode_start[ids] = self.sim_time
        self.resample_commands(ids)

    # ------------------------------------------------------------------ one optimisation step
    def observation(self) -> torch.Tensor:
        from warpswarm.policies import loco_observation, wrap_angle

        r = self.robot
        return loco_observation(self.gait.phase, self.cmd.vel_yaw, self.cmd.yaw_rate,
                                wrap_angle(self.cmd.heading - r.yaw), r.ang_vel_body, r.rpy[:, :2], r.leg_q,
                                r.leg_qd)

    def _snapshot(self) -> dict[str, torch.Tensor]:
        return robot_snapshot(self.robot)

    def rollout(self):
        """Simulate one window; returns (joint targets with grad [T,n,12], detached window data)."""
        from warpswarm.gait import hip_positions

        T = self.cfg.sim_steps_per_opt_step
        snaps, targets, foot_ref, v_ref, yaw_ref, yaw_rate_ref = [self._snapshot()], [], [], [], [], []
        observations, contact, swing = [], [], []
        for _ in range(T):
            obs = self.observation()
            bad = ~torch.isfinite(obs).all(dim=1)
            obs = torch.where(bad[:, None], torch.zeros_like(obs), obs)
            observations.append(obs)
            q_target = self.policy.joint_targets(self.policy(obs))
            targets.append(q_target)
            # the surrogate's ground-reaction forces come from the feet actually on the ground in the simulation
            # (foot-sphere centre within 1.5 cm of its resting height); the gait's swing mask drives the swing loss
            contact.append((foot_positions(self.world)[..., 2] < CONTACT_HEIGHT).float())
            # references for step k+1: the heading advances with the yaw-rate command, kept within
            # max_heading_offset of the actual yaw (the navigation policy's planned-heading bound)
            v_world = self.advance_heading()
            yaw_ref.append(self.cmd.heading.clone())
            yaw_rate_ref.append(self.cmd.yaw_rate.clone())
            v_ref.append(torch.cat([v_world, torch.zeros_like(v_world[:, :1])], dim=-1))
            self.sim_step(q_target)
            r = self.robot
            foot_ref.append(self.gait.swing_reference(hip_positions(r.pos, r.quat), r.lin_vel, v_world))
            # the swing mask of the same instant as the reference (after the clock advanced): a foot that has just
            # touched down gets its lift-off point as reference, which must not count as a swing target
            swing.append(self.gait.swing.float())
            snaps.append(self._snapshot())
        window = {key: torch.stack([s[key] for s in snaps]) for key in snaps[0]}
        window.update(stance=torch.stack(contact), swing=torch.stack(swing), foot_ref=torch.stack(foot_ref),
                      v_ref=torch.stack(v_ref),
                      yaw_ref=torch.stack(yaw_ref), yaw_rate_ref=torch.stack(yaw_rate_ref),
                      obs=torch.stack(observations))
        return torch.stack(targets), window

    def sim_step(self, q_target: torch.Tensor) -> None:
        """Apply joint targets, step the simulation one control frame, advance the clock and the gait (frequencies
        following the commanded speeds) and latch the lift-off points of feet that entered swing."""
        self.world.set_leg_targets(wp.from_torch(q_target.detach().contiguous()))
        if self.cfg.push_interval > 0.0:
            self.random_pushes()
        self.world.step()
        self.sim_time += CONTROL_DT
        events = self.gait.advance(CONTROL_DT, self.cmd.vel_yaw.norm(dim=-1))
        self.gait.latch_liftoff(foot_positions(self.world), events.lifted)

    def random_pushes(self) -> None:
        """Push each robot with probability ``CONTROL_DT / push_interval`` this frame: a horizontal velocity change
        uniform in ``[-push_velocity, push_velocity]`` per axis (drawn from the training generator)."""
        hit = torch.rand(self.n, generator=self.gen) < CONTROL_DT / self.cfg.push_interval
        dv = (torch.rand(self.n, 2, generator=self.gen) * 2.0 - 1.0) * self.cfg.push_velocity
        if hit.any():
            dv = torch.cat([dv * hit[:, None], torch.zeros(self.n, 1)], dim=1)
            self.world.push(dv.numpy())
            self.pushes += int(hit.sum())

    def train_step(self) -> dict[str, float]:
        """One optimisation step; returns the metrics of this step."""
        t0 = time.perf_counter()
        self.pushes = 0
        joint_target, w = self.rollout()
        w, bad_window = sanitize_window(w)
        self.load_window(w)
        out = self.surrogate(joint_target)
        result = self.registry(out)
        swing = swing_loss(joint_target, w)
        result.terms["swing"] = swing.detach()
        total = result.total + self.swing_weight * swing
        if self.anchor is not None:
            anchor = self.anchor_loss(joint_target, w["obs"])
            result.terms["anchor"] = anchor.detach()
            total = total + self.cfg.anchor_weight * anchor
        result = type(result)(total=total, terms=result.terms)
        self.optimizer.zero_grad(set_to_none=True)
        result.total.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.policy.parameters(), GRAD_CLIP)
        per_robot = [w["pos"].transpose(0, 1), w["q"].transpose(0, 1), w["qd"].transpose(0, 1)]
        guard = self.guard.step(self.optimizer, result.total, per_robot=per_robot)
        self.scheduler.step()
        # tracking error of the simulated robots against the command, in the yaw frame
        vel_err = (w["vel"][1:, :, :2] - w["v_ref"][:, :, :2]).norm(dim=-1)
        bad = bad_window.clone()
        bad[guard.bad_robots.to(self.device)] = True
        if guard.reset_all:
            bad[:] = True
        fallen = self.end_window(bad)
        self.step_count += 1
        dt = time.perf_counter() - t0
        metrics = {f"loss/{k}": float(v) for k, v in result.terms.items()}
        metrics.update({
            "loss/total": float(result.total.detach()),
            "track/vel_err_mean": float(vel_err.mean()),
            "rate/fall": float(fallen.float().mean()),
            "rate/nan_skipped": float(not guard.updated),
            "rate/nan_robots": float(bad_window.float().mean()),
            "perf/robot_steps_per_s": self.n * self.cfg.sim_steps_per_opt_step / dt,
            "lr": self.scheduler.get_last_lr()[0],
            "grad_norm": float(grad_norm),
        })
        if self.cfg.push_interval > 0.0:
            metrics["rate/pushed"] = self.pushes / self.n  # pushes this window per robot
        return metrics

    def set_anchor(self) -> None:
        """Freeze a copy of the current policy as the anchor of the ``anchor_weight`` term."""
        if self.anchor is not None:
            self.anchor.load_state_dict(self.policy.state_dict())

    def anchor_loss(self, joint_target: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Mean over robots and frames of the squared offset difference to the anchor policy (0 without one)."""
        return anchor_loss(self.anchor, joint_target, obs)

    def end_window(self, bad: torch.Tensor | None = None) -> torch.Tensor:
        """Reset fallen, timed-out and ``bad`` robots individually and resample due commands; returns the [n] fallen
        mask."""
        fallen = self.fallen()
        timeout = (self.sim_time - self.episode_start) > self.cfg.episode_timeout
        reset = fallen | timeout
        if bad is not None:
            reset = reset | bad
        self.falls += int(fallen.sum())
        self.reset(reset.nonzero().squeeze(-1))
        due = (self.cmd.next_resample <= self.sim_time) & ~reset
        self.resample_commands(due.nonzero().squeeze(-1))
        return fallen

    def advance_heading(self) -> torch.Tensor:
        """Advance the planned heading by the yaw-rate command for the next frame (kept within
        ``max_heading_offset`` of the actual yaw); returns the commanded velocity in world coordinates [n, 2]."""
        from warpswarm.policies import wrap_angle, yaw_frame_to_world

        lim = self.cfg.max_heading_offset
        ahead = wrap_angle(self.cmd.heading + self.cmd.yaw_rate * CONTROL_DT - self.robot.yaw)
        self.cmd.heading = self.robot.yaw + ahead.clamp(-lim, lim)
        return yaw_frame_to_world(self.cmd.vel_yaw, self.cmd.heading)

    def window_loss(self, window: dict, obs: torch.Tensor) -> torch.Tensor:
        """Surrogate loss of a recorded window with the joint targets recomputed from its observations by the
        current policy (a fixed batch: used to check that an update decreases the loss)."""
        joint_target = self.policy.joint_targets(self.policy(obs))
        self.load_window(window)
        return (self.registry(self.surrogate(joint_target)).total
                + self.swing_weight * swing_loss(joint_target, window)
                + self.cfg.anchor_weight * self.anchor_loss(joint_target, obs))

    def load_window(self, w: dict) -> None:
        """Hand a recorded window (simulated states and references, detached) to the rigid-body surrogate."""
        load_window(self.surrogate, w)

    def state_objects(self) -> dict:
        """Everything a checkpoint must hold to resume this trainer."""
        models = {"loco": self.policy}
        if self.anchor is not None:
            models["anchor"] = self.anchor
        return {"models": models, "optimizers": {"loco": self.optimizer},
                "schedulers": {"loco": self.scheduler}, "generators": {"train": self.gen}}


def sanitize_window(window: dict) -> tuple[dict, torch.Tensor]:
    """Replace every robot whose window data hold a NaN/inf (a blown-up simulation state) by a benign standing
    robot, so its values never reach the loss or the gradients; returns the cleaned window and the [n] bool mask
    of those robots (the caller resets them)."""
    n = window["pos"].shape[1]
    bad = torch.zeros(n, dtype=torch.bool, device=window["pos"].device)
    for key, value in window.items():
        if key == "obs":
            continue
        bad |= ~torch.isfinite(value.transpose(0, 1).reshape(n, -1)).all(dim=1)
    if not bad.any():
        return window, bad
    clean = dict(window)
    for key, value in window.items():
        v = value.clone()
        v[:, bad] = 0.0
        if key == "quat":
            v[:, bad, 3] = 1.0
        if key == "pos":
            v[:, bad, 2] = 0.295
        clean[key] = v
    return clean, bad


# ---------------------------------------------------------------------------------------------------------------
# checkpoint state beyond models/optimizers: the simulation, gait clocks and commands


def trainer_extra_state(tr: LocoTrainer) -> dict:
    c = tr.cmd
    return {"world": world_state_to_tensors(tr.world), "gait": tr.gait.state_dict(),
            "cmd": {"vel_yaw": c.vel_yaw, "yaw_rate": c.yaw_rate, "heading": c.heading, "max_speed": c.max_speed,
                    "next_resample": c.next_resample},
            "episode_start": tr.episode_start, "sim_time": tr.sim_time, "falls": tr.falls, "step_count": tr.step_count}


def load_trainer_extra_state(tr: LocoTrainer, extra: dict) -> None:
    world_state_from_tensors(tr.world, extra["world"])
    tr.gait.load_state_dict(extra["gait"])
    for k, v in extra["cmd"].items():
        getattr(tr.cmd, k).copy_(v.to(tr.device))
    tr.episode_start.copy_(extra["episode_start"].to(tr.device))
    tr.sim_time = extra["sim_time"]
    tr.falls = extra["falls"]
    tr.step_count = extra["step_count"]


# ---------------------------------------------------------------------------------------------------------------
# CLI: python train/loco.py [--flags] | --test | --eval CKPT


def initialise_from_controller(trainer: LocoTrainer, run, iters: int) -> None:
    """``--init heuristic``: distil the trot controller into the policy (commands capped at
    ``distill_max_speed``), log it to ``distill.jsonl`` and save ``distilled.pt`` in the run folder."""
    import dataclasses
    import json

    from warpswarm.loco_distill import distill
    from warpswarm.runs import torch_save_atomic

    cfg = trainer.cfg
    lo, hi = cfg.max_speed_range
    cap = cfg.distill_max_speed
    share = cfg.full_speed_share if cfg.distill_full_speed_share is None else cfg.distill_full_speed_share
    trainer.cfg = dataclasses.replace(cfg, max_speed_range=(min(lo, cap), min(hi, cap)), full_speed_share=share)
    trainer.resample_commands(torch.arange(trainer.n, device=trainer.device))
    bar = run.progress(iters, desc="distil")
    log_path = run.path / "distill.jsonl"
    with open(log_path, "w") as log:
        def progress(i, m):
            log.write(json.dumps({"iter": i + 1, **m}) + "\n")
            log.flush()
            bar.update(1)
            bar.set_postfix(mse=f"{m['distill/mse']:.4f}", falls=f"{m['rate/fall']:.3f}")

        from warpswarm.loco_distill import default_controller

        teacher = default_controller(trainer.device, slow_yaw_gain=cfg.teacher_slow_yaw_gain,
                                     slow_stance_lead=cfg.teacher_slow_stance_lead,
                                     slow_forward_only=cfg.teacher_slow_forward_only)
        distill(trainer, iters, controller=teacher, updates_per_iter=cfg.distill_updates_per_iter,
                progress=progress)
    bar.close()
    trainer.cfg = cfg
    trainer.resample_commands(torch.arange(trainer.n, device=trainer.device))
    trainer.set_anchor()
    torch_save_atomic({"model": trainer.policy.state_dict()}, run.path / "distilled.pt")


def resolve_device(name: str) -> str:
    """``"auto"`` -> :func:`warpswarm.world.default_device`, anything else unchanged."""
    from warpswarm.world import default_device

    return default_device() if name == "auto" else name


def main(argv=None) -> int:
    import argparse
    import dataclasses
    import sys

    from warpswarm.config import add_dataclass_args, config_from_namespace
    from warpswarm.runs import RunDir, add_run_args, seed_everything, setup_or_discard
    from warpswarm.world import WorldError

    parser = argparse.ArgumentParser(prog="train/loco.py", allow_abbrev=False,
                                     description="Train the Go2 trot policy through the rigid-body surrogate.")
    add_dataclass_args(parser, LocoTrainConfig)
    add_run_args(parser)
    parser.add_argument("--test", action="store_true",
                        help="CI smoke run: 4 robots, 3 optimisation steps, into <runs-root>/<run-name>-test")
    parser.add_argument("--distilled", metavar="CKPT", default=None,
                        help="skip the distillation: start the gradient stage from this locomotion policy (another "
                             "run's distilled.pt, e.g. one distilled on the CPU before a GPU run), copied into the "
                             "run folder as distilled.pt; not read with --resume. config.json's distill_* settings "
                             "are not checked against it")
    parser.add_argument("--eval", metavar="CKPT", default=None,
                        help="evaluate a checkpoint instead of training (see warpswarm.loco_eval)")
    parser.add_argument("--eval-out", default="results/loco", help="folder for the evaluation JSON and plot")
    parser.add_argument("--eval-seconds", type=float, default=20.0)
    parser.add_argument("--eval-speeds", type=float, nargs="+", default=[0.5, 1.0, 1.5],
                        help="commanded speeds of the evaluation [m/s]")
    parser.add_argument("--eval-conditions", nargs="+", default=["forward", "sideways", "turning"],
                        choices=["forward", "sideways", "turning"], help="commands of the evaluation")
    args = parser.parse_args(argv)
    try:  # a setting out of range (LocoTrainConfig.__post_init__) is a usage error, not a traceback
        cfg = config_from_namespace(LocoTrainConfig, args)
    except ValueError as e:
        parser.error(str(e))
    if args.eval:
        from warpswarm.loco_eval import evaluate_checkpoint
        from warpswarm.runs import CheckpointNotFoundError

        try:
            evaluate_checkpoint(args.eval, args.eval_out, device=resolve_device(cfg.sim.device),
                                robots=cfg.robots_per_env, seconds=args.eval_seconds,
                                speeds=tuple(args.eval_speeds), conditions=tuple(args.eval_conditions),
                                substeps=cfg.sim.substeps)
        except (CheckpointNotFoundError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        return 0
    if args.test:
        cfg = dataclasses.replace(cfg, robots_per_env=4, opt_steps=3, checkpoint_every=2,
                                  run_name=cfg.run_name + "-test")
    distilled_from = None
    if args.distilled and args.resume:  # the run holds its copy already (a resumable script passes both)
        print(f"warpswarm: --resume continues the run; --distilled {args.distilled} is not read", file=sys.stderr)
    elif args.distilled:
        from warpswarm.checkpoints import load_loco_policy
        from warpswarm.runs import RunError

        if cfg.init != "heuristic":
            print("error: --distilled replaces the distillation of init 'heuristic'; it cannot be combined with "
                  "--init none", file=sys.stderr)
            return 2
        try:  # read before the run folder exists: a bad file leaves nothing behind
            distilled_from = load_loco_policy(args.distilled).state_dict()
        except (RunError, RuntimeError, ValueError, pickle.UnpicklingError) as e:  # missing, not a policy, corrupt
            print(f"error: cannot use --distilled {args.distilled}: {e}", file=sys.stderr)
            return 2
    device = resolve_device(cfg.sim.device)
    if device == "cpu":
        torch.set_num_threads(1)  # 2-core machines: one torch thread leaves the other core to MuJoCo
        print(f"warpswarm: no GPU in use, training on the CPU ({cfg.sim.cpu_engine()})", file=sys.stderr)
    run = RunDir.create(args.runs_root, cfg.run_name, cfg, resume=args.resume, force=args.force or args.test)
    seed_everything(cfg.seed)
    trainer = setup_or_discard(run, args.resume, lambda: LocoTrainer(cfg, device), (WorldError,))
    start = 0
    distilled = run.path / "distilled.pt"
    if args.resume and not run.latest_path.is_file() and cfg.init == "heuristic" and distilled.is_file():
        # stopped after the distillation but before the first checkpoint: start the gradient stage from
        # distilled.pt instead of distilling again (the robots start from fresh resets, so not bit-for-bit)
        from warpswarm.checkpoints import load_loco_policy

        trainer.policy.load_state_dict(load_loco_policy(distilled).state_dict())
        trainer.set_anchor()
        print(f"warpswarm: no checkpoint yet, the gradient stage starts from {distilled}", file=sys.stderr)
    elif args.resume:
        ckpt = run.load_latest(**trainer.state_objects())
        start = ckpt.step
        load_trainer_extra_state(trainer, ckpt.extra)
    elif distilled_from is not None:
        from warpswarm.runs import torch_save_atomic

        trainer.policy.load_state_dict(distilled_from)
        trainer.set_anchor()
        torch_save_atomic({"model": distilled_from}, run.path / "distilled.pt")
        print(f"warpswarm: no distillation, the gradient stage starts from {args.distilled}", file=sys.stderr)
    elif cfg.init == "heuristic":
        initialise_from_controller(trainer, run, iters=2 if args.test else cfg.distill_iters)
    with run.metrics(start_step=start) as log:
        bar = run.progress(cfg.opt_steps, initial=start, desc="loco")
        for step in range(start, cfg.opt_steps):
            m = trainer.train_step()
            m.update(trainer.guard.metrics())
            log.log(step + 1, m)
            bar.update(1)
            bar.set_postfix(loss=f"{m['loss/total']:.3f}", vel_err=f"{m['track/vel_err_mean']:.3f}",
                            falls=f"{m['rate/fall']:.3f}")
            periodic = (step + 1) % cfg.checkpoint_every == 0 or step + 1 == cfg.opt_steps
            if periodic or args.test:
                run.save_checkpoint(step + 1, periodic=periodic, extra=trainer_extra_state(trainer),
                                    config=cfg, **trainer.state_objects())
        bar.close()
    print(f"done: {run.path} (latest checkpoint {run.latest_path})")
    return 0
