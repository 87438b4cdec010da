# SPDX-License-Identifier: Apache-2.0
"""The surrogates' forward states equal the Newton-simulated states at every step (the detached residual does its
job), on short Newton rollouts of the swarm: rigid body (locomotion) and point mass (navigation)."""

import torch

from warpswarm.config import LocoTrainConfig, NavTrainConfig


def test_rigid_body_surrogate_tracks_a_newton_rollout():
    from warpswarm.loco_train import LocoTrainer

    trainer = LocoTrainer(LocoTrainConfig(robots_per_env=3, opt_steps=4), "cpu")
    with torch.no_grad():
        for p in trainer.policy.parameters():
            p.add_(0.05 * torch.randn_like(p))  # non-trivial joint targets, robots moving
    joint_target, w = trainer.rollout()
    trainer.load_window(w)
    out = trainer.surrogate(joint_target)
    torch.testing.assert_close(out.positions, w["pos"], atol=1e-6, rtol=0)
    torch.testing.assert_close(out.velocities, w["vel"], atol=1e-5, rtol=0)
    torch.testing.assert_close(out.angular_velocities, w["ang_vel"], atol=1e-5, rtol=0)
    # quaternions up to sign
    dots = (out.orientations * w["quat"]).sum(-1).abs()
    torch.testing.assert_close(dots, torch.ones_like(dots), atol=1e-5, rtol=0)
    # the residual is what the model misses: non-zero, so the pinning is doing work
    assert trainer.surrogate.residuals()["velocity"].abs().max() > 1e-3


def test_point_mass_surrogate_tracks_a_newton_rollout():
    from warpswarm.nav_train import NavTrainer, build_scenes

    cfg = NavTrainConfig(envs=1, robots_per_env=4, opt_steps=2, sim_steps_per_opt_step=16, scene="position_exchange")
    trainer = NavTrainer(cfg, build_scenes(cfg.scene, cfg.envs), "cpu")
    cmd, heading, w = trainer.rollout()
    pos = w["positions"].clone()
    pos[..., 2] = 0.0
    trainer.surrogate.set_episode(positions=pos, initial_velocity=trainer.v_lag, command_history=trainer.cmd_history,
                                  delay=trainer.delay, alpha=trainer.alpha, target_velocity=w["targets"])
    out = trainer.surrogate(cmd, heading)
    torch.testing.assert_close(out.positions, pos, atol=1e-6, rtol=0)
    assert trainer.surrogate.residuals().abs().max() > 0.0
