# SPDX-License-Identifier: Apache-2.0
"""Navigation training: one iteration on 2 environments x 4 robots, gradients into the CNN, CLI runs."""

import subprocess
import sys
from pathlib import Path

import torch

from warpswarm.config import NavTrainConfig

ROOT = Path(__file__).resolve().parents[1]


def test_one_iteration_changes_parameters_and_reaches_the_cnn():
    from warpswarm.nav_train import NavTrainer, build_scenes

    cfg = NavTrainConfig(envs=2, robots_per_env=4, opt_steps=5, sim_steps_per_opt_step=16, scene="position_exchange")
    trainer = NavTrainer(cfg, build_scenes(cfg.scene, cfg.envs), "cpu")
    before = [p.detach().clone() for p in trainer.policy.parameters()]
    cmd, heading, window = trainer.rollout()
    assert cmd.shape == (4, 8, 3) and window["positions"].shape == (17, 8, 3)
    pos = window["positions"].clone()
    pos[..., 2] = 0.0
    trainer.surrogate.set_episode(positions=pos, initial_velocity=trainer.v_lag, command_history=trainer.cmd_history,
                                  delay=trainer.delay, alpha=trainer.alpha, target_velocity=window["targets"])
    loss = trainer.registry(trainer.surrogate(cmd, heading)).total
    loss.backward()
    first_conv = trainer.policy.conv[0].weight if hasattr(trainer.policy, "conv") else next(
        m for m in trainer.policy.modules() if isinstance(m, torch.nn.Conv2d)).weight
    assert first_conv.grad is not None and first_conv.grad.abs().sum() > 0
    m = trainer.train_step()
    assert torch.isfinite(torch.tensor(m["loss/total"]))
    changed = [not torch.equal(p, b) for p, b in zip(trainer.policy.parameters(), before)]
    assert all(changed)


def test_nav_cli_test_run_on_maze_with_256(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--scene", "maze", "--n", "256", "--test",
                          "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "nav-test" / "checkpoints" / "latest.pt").is_file()


def test_unknown_scene_fails_clearly(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--scene", "no_such_scene", "--test",
                          "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "no_such_scene" in out.stderr
    assert not (tmp_path / "nav-test").exists()


def test_too_many_robots_fails_clearly(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--scene", "gap_0.5", "--n", "50",
                          "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "at most" in out.stderr
    assert not (tmp_path / "nav").exists()
