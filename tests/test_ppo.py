# SPDX-License-Identifier: Apache-2.0
"""PPO baseline (rsl-rl): the environment's observations, reward = minus the navigation loss, per-robot resets,
two PPO iterations, the evaluation driver, and the CLI. One 4-robot position-exchange world serves the module."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytest.importorskip("rsl_rl", reason="the ppo extra (rsl-rl-lib) is not installed")

from warpswarm.camera import NORMALIZE_FAR, NORMALIZE_NEAR  # noqa: E402
from warpswarm.losses import NAV_LOSS_TERMS, NavLossConfig, navigation_loss_registry  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
N = 4
STEPS = 8


@pytest.fixture(scope="module")
def trainer():
    """A PPOTrainer over one position_exchange environment of 4 robots (committed locomotion policy)."""
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.nav_train import build_scenes
    from warpswarm.ppo import PPOTrainConfig, PPOTrainer

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the PPO update is ~60x slower when torch's threads fight MuJoCo for 2 cores
    cfg = PPOTrainConfig(scene="position_exchange", robots_per_env=N, steps_per_env=STEPS, iterations=2)
    yield PPOTrainer(cfg, build_scenes(cfg.scene, 1), "cpu", loco=load_loco_policy())
    torch.set_num_threads(threads)


def _step(env, actions=None):
    actions = torch.zeros(env.num_envs, env.num_actions) if actions is None else actions
    with torch.inference_mode():  # as rsl-rl's rollout calls it
        return env.step(actions)


def test_observations_have_the_navigation_layout(trainer):
    from rsl_rl.env import VecEnv

    env = trainer.env
    assert isinstance(env, VecEnv)
    assert env.num_envs == N and env.num_actions == 4 and env.max_episode_length == 300
    for obs in (env.get_observations(), _step(env)[0]):
        assert set(obs.keys()) == {"depth", "nav"}
        depth, nav = obs["depth"], obs["nav"]
        assert depth.shape == (N, 1, 12, 16) and nav.shape == (N, 9)
        assert torch.isfinite(depth).all() and torch.isfinite(nav).all()
        assert depth.min() >= 3.0 / NORMALIZE_FAR - 0.6 - 1e-5 and depth.max() <= 3.0 / NORMALIZE_NEAR - 0.6 + 1e-5
        lo, hi = env.config.max_speed_range
        assert ((nav[:, 2] >= lo) & (nav[:, 2] <= hi)).all()  # max_speed
        assert (nav[:, :2].norm(dim=-1) <= nav[:, 2] + 1e-5).all()  # target velocity capped at max_speed
        assert (nav[:, 8] > 0.9).all()  # up_body: the robots stand
    # the image is the one our navigation policy gets
    depth, nav = env.driver.nav_inputs()
    assert depth.shape == env.get_observations()["depth"].shape


def test_reward_is_minus_the_navigation_loss_on_a_scripted_state(trainer):
    from warpswarm.bridge import NavigationSurrogate
    from warpswarm.nav_train import scene_obstacles_xy
    from warpswarm.world import CONTROL_DT

    env = trainer.env
    # scripted state: robots 0 and 1 side by side 0.55 m apart (centre distance < 2 x 0.3 m: in contact range),
    # 2 and 3 far apart; all at rest with no previous command
    xy = torch.tensor([[0.0, -0.275], [0.0, 0.275], [-2.5, 3.0], [2.5, -3.0]]).numpy()
    env.world.reset_robots([0, 1, 2, 3], xy=xy, yaw=torch.zeros(4).numpy())  # explicit spawns keep the goals
    env.driver.reset([0, 1, 2, 3])
    env.cmd_history.zero_()
    actions = torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.5, -0.2, 0.1, 0.3], [-1.0, 0.5, -0.4, 0.0], [2.0, 0.0, 0.0, -1.0]])
    _, reward, _, _ = _step(env, actions)
    last = env.last_step
    assert (last["clearance"][:, :2] < 0.0).all() and (last["clearance"][:, 2:] > 0.0).all()

    # 1. per robot: reward = -(weights . terms), the terms by their formulas
    loss_cfg = NavLossConfig()
    w = torch.tensor([loss_cfg.weights()[k] for k in NAV_LOSS_TERMS])
    assert torch.allclose(reward, -(w[:, None] * last["terms"]).sum(0), rtol=1e-5, atol=1e-6)
    t = dict(zip(NAV_LOSS_TERMS, last["terms"], strict=True))
    tgt, cmd, f = last["target"], last["cmd"], last["heading"]
    assert torch.allclose(t["velocity"], ((tgt - cmd) ** 2).sum(-1), atol=1e-6)
    assert torch.allclose(t["acceleration"], (cmd / (4 * CONTROL_DT)).pow(2).sum(-1), rtol=1e-5)
    assert torch.allclose(t["time"], -torch.log(cmd.norm(dim=-1) + loss_cfg.time_eps), atol=1e-5)
    assert t["speed"][0] == 0.0 and abs(float(t["direction"][0]) - 1.0) < 1e-6  # a zero command
    assert t["collision"][:2].sum() >= 0.0 and (t["obstacle"] >= 0.0).all()

    # 2. over the robots: the mean is our method's loss on the same window (a separate surrogate + the registry)
    sur = NavigationSurrogate(num_robots=N, num_control_steps=1, decimation=4, dt=CONTROL_DT, robots_per_env=N,
                              loss=loss_cfg, device="cpu", use_graph=False)
    cyl, boxes = scene_obstacles_xy(env.world.scene)
    sur.set_obstacles(cylinders=[cyl], boxes=[boxes])
    pos = last["positions"].clone()
    pos[..., 2] = 0.0
    sur.set_episode(positions=pos, initial_velocity=torch.zeros(N, 2), command_history=last["command_history"],
                    delay=torch.ones(N, dtype=torch.int32), alpha=torch.zeros(N), target_velocity=tgt[None])
    out = sur(cmd[None], f[None])
    ours = navigation_loss_registry(loss_cfg)(out)
    assert math.isclose(float(reward.mean()), -float(ours.total), rel_tol=1e-4, abs_tol=1e-5)
    assert torch.allclose(last["terms"].mean(1), out.terms, rtol=1e-4, atol=1e-6)


def test_done_robots_are_reset(trainer):
    env = trainer.env
    env.pop_stats()
    # robot 0 at its last step before the 20 s timeout; robot 1 placed inside its goal region
    env.episode_length_buf[0] = env.max_episode_length - 1
    env.episode_length_buf[1:] = 0
    goal = env.world.goal_xy[1:2].copy()
    env.world.reset_robots([1], xy=goal, yaw=torch.zeros(1).numpy())
    assert env.world.reached_goal()[1]
    before = env.world.robot_state.pos.numpy()[:, :2].copy()
    _, reward, done, extras = _step(env, torch.randn(N, 4))
    assert torch.isfinite(reward).all()
    assert done[0] and done[1] and not done[2:].any()
    assert extras["time_outs"][0] == 1.0 and extras["time_outs"][1] == 0.0
    assert (env.episode_length_buf[:2] == 0).all() and (env.episode_length_buf[2:] == 1).all()
    assert (env.cmd_history[:, :2] == 0).all() and (env.driver.cmd_vel_yaw[:2] == 0).all()
    after = env.world.robot_state.pos.numpy()[:, :2]
    assert not env.world.reached_goal()[1] and ((after[1] - before[1]) ** 2).sum() > 1.0  # a fresh spawn
    stats = env.pop_stats()
    assert (stats["finished"], stats["success"], stats["timeout"], stats["turnover"]) == (2, 1, 1, 0)
    assert stats["robot_steps"] == N * 4


def test_two_ppo_iterations_update_the_policy_and_evaluate(trainer, tmp_path):
    from warpswarm.evaluate import record_episode
    from warpswarm.ppo import PPODriver, load_ppo_actor, main

    actor, critic = trainer.alg.actor, trainer.alg.critic
    before = [p.detach().clone() for p in [*actor.parameters(), *critic.parameters()]]
    conv = actor.cnns["depth"][0].weight
    conv_before = conv.detach().clone()
    samples0 = trainer.samples
    records = [trainer.iteration() for _ in range(2)]
    after = [*actor.parameters(), *critic.parameters()]
    changed = [not torch.equal(a.detach(), b) for a, b in zip(after, before, strict=True)]
    assert sum(changed) >= len(changed) - 1  # every tensor moves (the std may stay put for an update or two)
    assert not torch.equal(conv.detach(), conv_before)  # gradients reach the CNN
    assert trainer.samples - samples0 == 2 * STEPS * N * 4
    for key in ("iteration", "samples", "wall_s", "reward_per_step", "episodes/finished", "episodes/success",
                "episodes/collision", "episodes/timeout", "episodes/turnover", "ppo/value", "ppo/surrogate",
                "ppo/entropy", "perf/robot_steps_per_s"):
        assert key in records[-1]
    assert all(math.isfinite(r["reward_per_step"]) and math.isfinite(r["ppo/value"]) for r in records)

    # the evaluation hook: the saved actor drives the world through warpswarm.evaluate.record_episode
    path = trainer.save(tmp_path / "model.pt")
    loaded, config = load_ppo_actor(path)
    assert config["robots_per_env"] == N
    obs = trainer.env.get_observations()
    with torch.no_grad():
        assert torch.allclose(loaded(obs), trainer.alg.get_policy()(obs))
    # the actor alone (train/ppo.py --export-actor) loads to the same actor, and is smaller
    small = tmp_path / "actor.pt"
    assert main(["--export-actor", str(path), str(small)]) == 0
    again, _ = load_ppo_actor(small)
    with torch.no_grad():
        assert torch.equal(again(obs), loaded(obs))
    assert small.stat().st_size < path.stat().st_size / 2
    assert main(["--export-actor", str(tmp_path / "missing.pt"), str(tmp_path / "x.pt")]) == 2
    assert not (tmp_path / "x.pt").exists()
    driver = PPODriver.from_checkpoint(trainer.env.world, path, loco=trainer.env.driver.loco,
                                       sensor=trainer.env.driver.sensor)
    rec = record_episode(trainer.env.world, driver, 8, progress=False, stop_when_done=False)
    assert rec.pos.shape == (8, N, 2) and torch.isfinite(torch.as_tensor(rec.pos)).all()


def test_cli_test_run_writes_metrics_and_checkpoints(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "ppo.py"), "--scene", "position_exchange", "--n", "2",
                          "--test", "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    run = tmp_path / "ppo-test"
    lines = [json.loads(x) for x in (run / "ppo_metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in lines] == [1, 2]
    assert lines[-1]["samples"] == 2 * 8 * 2 * 4 and lines[-1]["wall_s"] > lines[0]["wall_s"] > 0
    assert lines[-1]["elapsed_s"] >= lines[-1]["wall_s"]
    for name in ("model_latest.pt", "model_1.pt", "model_2.pt"):
        assert (run / "checkpoints" / name).is_file()
    assert (run / "config.json").is_file()


@pytest.mark.parametrize("args, message", [(["--scene", "no_such_scene", "--test"], "no_such_scene"),
                                           (["--scene", "gap_0.5", "--n", "50"], "at most")])
def test_bad_requests_fail_clearly(tmp_path, args, message):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "ppo.py"), *args, "--runs-root", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and message in out.stderr
    assert not any(tmp_path.iterdir())


def test_turnover_costs_the_rest_of_the_episode(trainer, monkeypatch):
    env = trainer.env
    assert env.config.ppo.turnover_cost == "remaining"
    env.episode_length_buf[:] = 100
    flagged = torch.zeros(N, dtype=torch.bool)
    flagged[2] = True
    monkeypatch.setattr(env.world, "turned_over", lambda: flagged.numpy().copy())
    _, reward, done, extras = _step(env)
    loss = env.last_step["loss"]
    assert done[2] and extras["time_outs"][2] == 0.0
    left = env.max_episode_length - 101
    assert torch.isclose(reward[2], -loss[2] * (1 + left), rtol=1e-5)
    others = torch.arange(N) != 2
    assert torch.allclose(reward[others], -loss[others], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("loss", [NavLossConfig(obstacle_robot_scale=0.5), NavLossConfig(obstacle_robot_margin=0.5)])
def test_config_refuses_robots_weighed_apart(loss):
    """The PPO reward has one obstacle term for robots and static obstacles alike; a split must not pass silently."""
    from warpswarm.ppo import PPOTrainConfig

    with pytest.raises(ValueError, match="obstacle_robot_scale"):
        PPOTrainConfig(scene="position_exchange", loss=loss)
    PPOTrainConfig(scene="position_exchange", loss=NavLossConfig(obstacle_robot_margin=1.0))  # equal: not apart
