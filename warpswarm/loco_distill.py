# SPDX-License-Identifier: Apache-2.0
"""Initialise the locomotion MLP from the model-based trot controller (:class:`warpswarm.trot.TrotController`).

From a freshly initialised MLP, surrogate-gradient training with the paper's loss coefficients does not discover
stepping here (the action and torque terms cost more than lifting a foot saves in the swing term; session notes in
the README). ``train/loco.py --init heuristic`` therefore first distils the trot controller into the MLP with
DAgger on the same swarm: each window, every robot is driven either by the controller (probability ``beta``,
annealed from 1 to 0 over the first half) or by the current MLP, the controller's joint targets at every visited
state are the labels, and the MLP regresses them (mean squared error on the offsets from the stance pose, AdamW).
The surrogate-gradient training then starts from the distilled MLP with fresh optimizer state.
"""

from __future__ import annotations

import time

import torch


def controller_targets(trainer, controller) -> torch.Tensor:
    """The trot controller's joint targets [n, 12] for the trainer's robots, commands and gait clocks."""
    return controller.act(trainer.gait, trainer.robot, trainer.cmd.vel_yaw, trainer.cmd.yaw_rate,
                          trainer.cmd.heading)


def default_controller(device, **overrides) -> "TrotController":  # noqa: F821
    """The controller settings used for ``--init heuristic`` (tuned on 8 robots at 0-1 m/s; the stance feedback
    lead of 0.05 s from ``benchmarks/teacher_sweep.py``, results/loco/teacher_sweep.md); ``overrides`` replace
    any of them (e.g. ``slow_yaw_gain``, :class:`warpswarm.trot.TrotController`)."""
    from warpswarm.trot import TrotController

    settings = dict(stance_push=0.03, apex_height=0.13, gain=0.17, x_shift=None, vel_gain=0.5, yaw_gain=1.0,
                    lead=0.03, stance_lead=0.05, anchor=0.2, attitude_gain=2.0, max_dv=0.3)
    return TrotController(**{**settings, **overrides}, device=device)


def distill(trainer, iters: int, *, controller=None, lr: float = 1e-3, updates_per_iter: int = 8,
            batch: int = 2048, buffer_size: int = 200_000, progress=None) -> list[dict]:
    """DAgger distillation of ``controller`` into ``trainer.policy`` (module docstring); returns per-iteration
    metrics (``distill/mse``, ``distill/beta``, ``rate/fall``)."""

    dev = trainer.device
    ctl = controller or default_controller(dev)
    policy = trainer.policy
    opt = torch.optim.AdamW(policy.parameters(), lr=lr, betas=(0.9, 0.999))
    gen = trainer.gen
    obs_buf = torch.zeros(buffer_size, 35, device=dev)
    lab_buf = torch.zeros(buffer_size, 12, device=dev)
    filled, head = 0, 0
    stance = policy.stance.to(dev)
    history = []
    T = trainer.cfg.sim_steps_per_opt_step
    for it in range(iters):
        t0 = time.perf_counter()
        beta = max(0.0, 1.0 - it / max(1.0, 0.5 * iters))
        teacher = (torch.rand(trainer.n, generator=gen) < beta).to(dev)
        for _ in range(T):
            obs = trainer.observation()
            obs = torch.where(torch.isfinite(obs), obs, torch.zeros_like(obs))
            trainer.advance_heading()
            label = controller_targets(trainer, ctl)
            with torch.no_grad():
                own = policy.joint_targets(policy(obs))
            q = torch.where(teacher[:, None], label, own)
            k = obs.shape[0]
            idx = (torch.arange(k, device=dev) + head) % buffer_size
            obs_buf[idx] = obs
            lab_buf[idx] = label - stance
            head = (head + k) % buffer_size
            filled = min(buffer_size, filled + k)
            trainer.sim_step(q)
        fallen = trainer.end_window()
        mse = 0.0
        for _ in range(updates_per_iter):
            pick = torch.randint(0, filled, (min(batch, filled),), generator=gen).to(dev)
            loss = torch.nn.functional.mse_loss(policy(obs_buf[pick]), lab_buf[pick])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            mse += float(loss.detach()) / updates_per_iter
        m = {"distill/mse": mse, "distill/beta": beta, "rate/fall": float(fallen.float().mean()),
             "perf/wall_s": time.perf_counter() - t0}
        history.append(m)
        if progress is not None:
            progress(it, m)
    return history
