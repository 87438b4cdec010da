# SPDX-License-Identifier: Apache-2.0
"""Navigation training: one iteration on 2 environments x 4 robots, gradients into the CNN, CLI runs."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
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


def test_nav_cli_test_run_of_the_training_mix_has_one_environment_per_scene(tmp_path):
    import json

    from warpswarm.nav_train import TRAINING_SCENES

    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--scene", "training", "--n", "2", "--test",
                          "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    config = json.loads((tmp_path / "nav-test" / "config.json").read_text())
    assert config["envs"] == len(TRAINING_SCENES) and config["robots_per_env"] == 2


def test_scene_list_cycles_its_scenes_over_the_environments(tmp_path):
    from warpswarm.nav_train import TRAINING_SCENES, build_scenes, scene_mix
    from warpswarm.scenes import SceneError, find_scene

    assert scene_mix("maze") == ("maze",)
    assert scene_mix("training") == TRAINING_SCENES
    assert scene_mix("training,ring_exits_wide") == (*TRAINING_SCENES, "ring_exits_wide")
    assert [s.name for s in build_scenes("ring_exits_wide, ring_exits_skew", 5)] == [
        "ring_exits_wide", "ring_exits_skew"] * 2 + ["ring_exits_wide"]
    odd = tmp_path / "a,b.usda"  # a file whose name holds a comma is one scene
    odd.write_text(find_scene("gap_0.5").read_text())
    assert scene_mix(str(odd)) == (str(odd),)
    with pytest.raises(SceneError, match="empty scene name"):
        scene_mix("maze,")
    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--scene", "maze,no_such_scene", "--test",
                          "--n", "2", "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "no_such_scene" in out.stderr
    assert not (tmp_path / "nav-test").exists()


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


def test_setting_out_of_range_is_a_usage_error(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--lr-min", "1", "--test",
                          "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "error: lr_min" in out.stderr and "Traceback" not in out.stderr
    assert not any(tmp_path.iterdir())


def test_missing_init_checkpoint_fails_clearly(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--scene", "position_exchange", "--n", "2",
                          "--test", "--init-checkpoint", str(tmp_path / "nope.pt"), "--runs-root", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "nope.pt" in out.stderr
    assert not (tmp_path / "nav-test").exists()


def test_world_too_big_for_memory_fails_clearly_and_leaves_no_run(tmp_path, monkeypatch, capsys):
    import warpswarm.world as world_mod
    from warpswarm.nav_train import main
    from warpswarm.runs import run_cli

    monkeypatch.setattr(world_mod, "available_memory", lambda: 0.4e9)
    rc = run_cli(main, ["--scene", "position_exchange", "--n", "2", "--test", "--runs-root", str(tmp_path)])
    assert rc == 2 and "GB of memory" in capsys.readouterr().err
    assert not (tmp_path / "nav-test").exists()


def test_init_checkpoint_starts_from_the_given_policy(tmp_path):
    """--init-checkpoint default: the run's policy starts at the committed weights (a learning rate of 1e-12 keeps
    the two --test updates from moving them measurably), not at a fresh initialisation."""
    from warpswarm.checkpoints import load_nav_policy

    out = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), "--scene", "position_exchange", "--n", "2",
                          "--test", "--init-checkpoint", "default", "--lr", "1e-12", "--lr-min", "1e-13",
                          "--runs-root", str(tmp_path), "--dump-params", str(tmp_path / "p")],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    dumped = torch.load(tmp_path / "p.rank0.pt")
    committed = load_nav_policy("default").state_dict()
    assert dumped.keys() == committed.keys()
    for k, v in committed.items():
        assert torch.allclose(dumped[k], v, atol=1e-6), k


def test_joint_locomotion_training_updates_both_policies():
    """--no-freeze-loco (Algorithm 1): every S_l = 20 frames the locomotion policy takes one step through the
    rigid-body surrogate; the navigation policy still updates; the anchor stays the starting policy."""
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.nav_train import NavTrainer, build_scenes

    cfg = NavTrainConfig(envs=1, robots_per_env=4, opt_steps=5, sim_steps_per_opt_step=40, scene="position_exchange",
                         freeze_loco=False)
    trainer = NavTrainer(cfg, build_scenes(cfg.scene, cfg.envs), "cpu", loco=load_loco_policy())
    loco = trainer.joint.policy
    assert loco is trainer.driver.loco
    loco_before = [p.detach().clone() for p in loco.parameters()]
    nav_before = [p.detach().clone() for p in trainer.policy.parameters()]
    m = trainer.train_step()
    assert m["loco/updates"] == 2.0 and m["loco/skipped"] == 0.0
    assert torch.isfinite(torch.tensor([m["loco/total"], m["loco/velocity"], m["loss/total"]])).all()
    assert all(not torch.equal(p, b) for p, b in zip(loco.parameters(), loco_before))
    assert any(not torch.equal(p, b) for p, b in zip(trainer.policy.parameters(), nav_before))
    assert all(torch.equal(p, b) for p, b in zip(trainer.joint.anchor.parameters(), loco_before))
    objs = trainer.state_objects()
    assert set(objs["models"]) == {"nav", "loco", "loco_anchor"} and "loco" in objs["optimizers"]
    # a frozen run keeps the locomotion policy as it was
    frozen = NavTrainer(NavTrainConfig(envs=1, robots_per_env=4, opt_steps=5, sim_steps_per_opt_step=40,
                                       scene="position_exchange"), build_scenes(cfg.scene, 1), "cpu",
                        loco=load_loco_policy())
    before = [p.detach().clone() for p in frozen.driver.loco.parameters()]
    assert frozen.joint is None and "loco/updates" not in frozen.train_step()
    assert all(torch.equal(p, b) for p, b in zip(frozen.driver.loco.parameters(), before))


@pytest.mark.parametrize("backend", ["mujoco_cpu", "mujoco_warp"])
def test_robots_in_contact_reads_mujoco_contacts_between_robots(backend):
    from warpswarm.joint_loco import robots_in_contact
    from warpswarm.world import SwarmWorld

    for spacing, touching in ((0.25, True), (1.0, False)):  # side by side 0.25 m apart the hips overlap
        world = SwarmWorld(None, robots_per_env=2, grid_spacing=spacing, device="cpu", seed=0, backend=backend)
        world.step()
        assert robots_in_contact(world).tolist() == [touching, touching]
    if backend == "mujoco_warp":  # separate worlds: contacts map back to each world's own robots
        world = SwarmWorld(None, n_envs=2, robots_per_env=2, grid_spacing=0.25, device="cpu", seed=0,
                           backend=backend, layout="worlds")
        world.step()
        a, b, _ = world.robot_contacts()
        assert sorted({tuple(sorted(p)) for p in zip(a.tolist(), b.tolist())}) == [(0, 1), (2, 3)]


@pytest.mark.parametrize("touched", [True, False])
def test_skip_contact_leaves_touched_robots_out_of_the_locomotion_gradient(monkeypatch, touched):
    """--loco-skip-contact: a robot that touched another robot in the window gives the locomotion policy no
    gradient (here every robot is declared touched, or none); the others train as before."""
    import warpswarm.joint_loco as joint_loco
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.nav_train import NavTrainer, build_scenes

    monkeypatch.setattr(joint_loco, "robots_in_contact",
                        lambda world: torch.full((world.n_robots,), touched, dtype=torch.bool))
    cfg = NavTrainConfig(envs=1, robots_per_env=4, opt_steps=5, sim_steps_per_opt_step=20, scene="position_exchange",
                         freeze_loco=False, freeze_nav=True, init_checkpoint="default", loco_skip_contact=True)
    trainer = NavTrainer(cfg, build_scenes(cfg.scene, cfg.envs), "cpu", loco=load_loco_policy())
    m = trainer.train_step()
    assert m["loco/updates"] == 1.0 and m["loco/contact_excluded"] == float(touched)
    grads = [p.grad for p in trainer.joint.policy.parameters()]
    # the anchor term is zero at the start (policy = anchor), so with every robot touched nothing is left to train
    norm = sum(float(g.norm()) for g in grads if g is not None)
    assert (norm == 0.0) if touched else (norm > 0.0)


def test_freeze_nav_trains_only_the_locomotion_policy():
    """--freeze-nav --no-freeze-loco: the locomotion policy takes its S_l steps in the navigation scene while the
    navigation policy, run without gradients, keeps every weight; the navigation losses are still reported."""
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.nav_train import NavTrainer, build_scenes

    cfg = NavTrainConfig(envs=1, robots_per_env=4, opt_steps=5, sim_steps_per_opt_step=40, scene="position_exchange",
                         freeze_loco=False, freeze_nav=True, init_checkpoint="default")
    trainer = NavTrainer(cfg, build_scenes(cfg.scene, cfg.envs), "cpu", loco=load_loco_policy())
    loco_before = [p.detach().clone() for p in trainer.joint.policy.parameters()]
    nav_before = [p.detach().clone() for p in trainer.policy.parameters()]
    m = trainer.train_step()
    assert m["loco/updates"] == 2.0 and m["grad_norm"] == 0.0
    assert torch.isfinite(torch.tensor([m["loss/total"], m["loco/total"]])).all() and m["loss/total"] > 0.0
    assert all(torch.equal(p, b) for p, b in zip(trainer.policy.parameters(), nav_before))
    assert all(p.grad is None for p in trainer.policy.parameters())
    assert any(not torch.equal(p, b) for p, b in zip(trainer.joint.policy.parameters(), loco_before))


def test_freeze_nav_needs_a_trained_locomotion_run_and_a_checkpoint():
    with pytest.raises(ValueError, match="--no-freeze-loco"):
        NavTrainConfig(freeze_nav=True, init_checkpoint="default")
    with pytest.raises(ValueError, match="--init-checkpoint"):
        NavTrainConfig(freeze_nav=True, freeze_loco=False)
    with pytest.raises(ValueError, match="--init-checkpoint"):
        NavTrainConfig(freeze_nav=True, freeze_loco=False, init_checkpoint="none")
    NavTrainConfig(freeze_nav=True, freeze_loco=False, init_checkpoint="default")


def test_loco_window_must_divide_the_navigation_window():
    import pytest

    with pytest.raises(ValueError, match="must divide"):
        NavTrainConfig(sim_steps_per_opt_step=80, loco_sim_steps_per_opt_step=30, freeze_loco=False)
    NavTrainConfig(sim_steps_per_opt_step=8)  # a frozen locomotion policy has no locomotion window


@pytest.mark.slow
def test_training_scene_mix_runs_in_separate_worlds():
    """``--scene training`` on MuJoCo-Warp (the GPU's engine, here on Warp's CPU): one world per environment, each
    with its own scene; every robot's depth image at the spawn equals the one of the shared-world layout (the C
    engine), so no robot sees another world's obstacles; one update trains."""
    import dataclasses

    import warp as wp

    from warpswarm.camera import POLICY_CAMERA
    from warpswarm.nav_train import TRAINING_SCENES, NavTrainer, build_scenes
    from warpswarm.rollout import make_sensor
    from warpswarm.sensor import DepthSensor
    from warpswarm.world import SwarmWorld

    scenes = build_scenes("training", 4)
    assert [s.name for s in scenes] == list(TRAINING_SCENES)
    cfg = NavTrainConfig(envs=4, robots_per_env=2, opt_steps=2, sim_steps_per_opt_step=8, scene="training")
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, solver="mujoco_warp", constraint_solver="cg"))
    trainer = NavTrainer(cfg, scenes, "cpu")
    assert trainer.world.layout_kind == "worlds" and trainer.world.model.world_count == 4
    shared = SwarmWorld(scenes, n_envs=4, robots_per_env=2, device="cpu", seed=cfg.seed)
    assert shared.layout_kind == "shared"
    np.testing.assert_allclose(trainer.world.spawn_xy, shared.spawn_xy)
    depth = [wp.to_torch(make_sensor(w).render(w.state)).clone() for w in (trainer.world, shared)]
    lay = trainer.world.layout
    swapped = DepthSensor(trainer.world.model, lay.trunk_body, lay.robot_env, lay.robot_of_body,
                          [s.static_primitives() for s in scenes[1:] + scenes[:1]], camera=POLICY_CAMERA,
                          device="cpu", env_origin=lay.env_origin)
    wrong = wp.to_torch(swapped.render(trainer.world.state))
    assert ((wrong - depth[0]).abs().flatten(1).amax(1) > 0.05).any()  # the images depend on each world's scene
    torch.testing.assert_close(depth[0], depth[1], atol=1e-4, rtol=0)
    before = [p.detach().clone() for p in trainer.policy.parameters()]
    m = trainer.train_step()
    assert torch.isfinite(torch.tensor(m["loss/total"]))
    assert any(not torch.equal(p, b) for p, b in zip(trainer.policy.parameters(), before))
