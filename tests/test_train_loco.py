# SPDX-License-Identifier: Apache-2.0
"""Locomotion training: observation layout, one update on a fixed batch, CLI smoke run, exact resume, NaN
containment."""

import contextlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import warp as wp

from warpswarm.config import LocoTrainConfig

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def trainer():
    from warpswarm.loco_train import LocoTrainer

    torch.manual_seed(0)
    return LocoTrainer(LocoTrainConfig(robots_per_env=4, opt_steps=10), "cpu")


def test_commanded_feet_match_newton_kinematics():
    import newton

    from warpswarm.loco_train import commanded_feet
    from warpswarm.rollout import foot_positions
    from warpswarm.world import SwarmWorld

    world = SwarmWorld(None, robots_per_env=2, device="cpu")
    q = world.state.joint_q.numpy().reshape(2, 19)
    rng = np.random.default_rng(3)
    q[:, 7:] += rng.uniform(-0.3, 0.3, (2, 12))
    quat = np.array([0.1, 0.05, 0.3, 0.95])
    q[1, 3:7] = quat / np.linalg.norm(quat)
    world.state.joint_q.assign(q.reshape(-1))
    newton.eval_fk(world.model, world.state.joint_q, world.state.joint_qd, world.state)
    world.read_state()
    expected = foot_positions(world)
    pos = torch.tensor(q[:, :3]) - torch.tensor(world.layout.env_origin[world.layout.robot_env], dtype=torch.float32)
    got = commanded_feet(torch.tensor(q[:, 7:]), pos, torch.tensor(q[:, 3:7]))
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=0)


def test_observation_layout(trainer):
    from warpswarm.policies import LOCO_OBS_DIM, LOCO_OBS_SLICES

    obs = trainer.observation()
    assert obs.shape == (4, LOCO_OBS_DIM) == (4, 35)
    r = trainer.robot
    torch.testing.assert_close(obs[:, LOCO_OBS_SLICES["roll_pitch"]], r.rpy[:, :2])
    torch.testing.assert_close(obs[:, LOCO_OBS_SLICES["target_velocity"]][:, :2], trainer.cmd.vel_yaw)


@contextlib.contextmanager
def _restored(trainer, *tensors):
    """Give the shared trainer back as it was: config, RNG, commands and the given tensors."""
    cfg, gen_state = trainer.cfg, trainer.gen.get_state()
    live = list(tensors) + [v for v in vars(trainer.cmd).values() if isinstance(v, torch.Tensor)]
    saved = [t.clone() for t in live]
    try:
        yield
    finally:
        trainer.cfg = cfg
        trainer.gen.set_state(gen_state)
        for dst, src in zip(live, saved):
            dst.copy_(src)


def test_full_speed_share_commands_the_maximum_speed(trainer):
    import dataclasses

    cfg = trainer.cfg
    ids = torch.arange(trainer.n)
    with _restored(trainer):
        ratios = {}
        for share in (0.0, 1.0):
            trainer.cfg = dataclasses.replace(cfg, full_speed_share=share)
            draws = []
            for _ in range(40):
                trainer.resample_commands(ids)
                draws.append(trainer.cmd.vel_yaw.norm(dim=-1) / trainer.cmd.max_speed)
            ratios[share] = torch.cat(draws)
        moving = ratios[1.0] > 0  # a tenth of the commands stand still at any share
        torch.testing.assert_close(ratios[1.0][moving], torch.ones(int(moving.sum())))
        assert 0.5 < moving.float().mean() < 1.0
        uniform = ratios[0.0][ratios[0.0] > 0]
        assert (uniform < 1.0).all() and 0.3 < float(uniform.mean()) < 0.7
    with pytest.raises(ValueError, match="full_speed_share"):
        LocoTrainConfig(full_speed_share=1.5)
    with pytest.raises(ValueError, match="distill_full_speed_share"):
        LocoTrainConfig(distill_full_speed_share=-0.1)


def test_grid_spacing_sets_the_start_spots():
    from warpswarm.loco_train import LocoTrainer

    t = LocoTrainer(LocoTrainConfig(robots_per_env=4, opt_steps=1, grid_spacing=1.25), "cpu")
    xy = t.world.spawn_xy
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1)[~np.eye(4, dtype=bool)]
    np.testing.assert_allclose(gaps.min(), 1.25, atol=1e-9)
    with pytest.raises(ValueError, match="grid_spacing"):
        LocoTrainConfig(grid_spacing=0.5)


def test_push_changes_only_the_pushed_robots_velocity():
    from warpswarm.world import SwarmWorld

    w = SwarmWorld([None], n_envs=1, robots_per_env=3, device="cpu", seed=0)
    w.step()
    before = w.robot_state.lin_vel.numpy().copy()
    w.push(np.array([[0.0, 0.0, 0.0], [0.4, -0.3, 0.0], [0.0, 0.0, 0.0]]))
    after = w.robot_state.lin_vel.numpy()
    np.testing.assert_allclose(after - before, [[0, 0, 0], [0.4, -0.3, 0], [0, 0, 0]], atol=1e-6)
    w.step()  # the pushed robot carries the push into the simulation
    assert w.robot_state.lin_vel.numpy()[1, 0] > before[1, 0] + 0.2


def test_random_pushes_follow_the_interval_and_are_logged():
    from warpswarm.loco_train import LocoTrainer

    t = LocoTrainer(LocoTrainConfig(robots_per_env=4, opt_steps=1, sim_steps_per_opt_step=4, push_interval=0.05,
                                    push_velocity=0.5), "cpu")
    m = t.train_step()
    # each robot is pushed with probability 1/60 / 0.05 = 1/3 per frame: 16 draws
    assert 0 < t.pushes < 16 and m["rate/pushed"] == t.pushes / 4
    with pytest.raises(ValueError, match="push_interval"):
        LocoTrainConfig(push_interval=-1.0)


def test_reset_restarts_the_gait_at_phase_zero_or_at_a_random_phase(trainer):
    import dataclasses

    cfg, g = trainer.cfg, trainer.gait
    ids = torch.tensor([1, 3])
    with _restored(trainer, g.phase, g.freq, g.liftoff_pos, trainer.episode_start):
        g.phase.fill_(0.25)
        trainer.reset(ids)
        torch.testing.assert_close(g.phase[ids], torch.zeros(2))
        torch.testing.assert_close(g.phase[torch.tensor([0, 2])], torch.full((2,), 0.25))  # the others untouched
        trainer.cfg = dataclasses.replace(cfg, reset_random_phase=True)
        phases = []
        for _ in range(10):
            trainer.reset(ids)
            phases.append(g.phase[ids].clone())
        phases = torch.cat(phases)
        assert ((phases >= 0) & (phases < 1)).all()
        assert len(set(phases.tolist())) == len(phases) and 0.2 < float(phases.mean()) < 0.8


def test_one_update_decreases_the_loss_on_a_fixed_batch(trainer):
    with torch.no_grad():
        for p in trainer.policy.parameters():
            p.add_(0.02 * torch.randn_like(p))
    _, window = trainer.rollout()
    opt = torch.optim.SGD(trainer.policy.parameters(), lr=1e-3)
    before = trainer.window_loss(window, window["obs"])
    opt.zero_grad()
    before.backward()
    opt.step()
    after = trainer.window_loss(window, window["obs"])
    assert torch.isfinite(before) and after < before


def test_nan_in_one_robot_is_contained(trainer):
    params = [p.detach().clone() for p in trainer.policy.parameters()]
    qd = wp.to_torch(trainer.world.robot_state.leg_qd)
    qd[2, 4] = float("nan")  # a blown-up state read for robot 2
    m = trainer.train_step()
    assert np.isfinite(m["loss/total"])
    assert m["rate/nan_robots"] == pytest.approx(0.25)
    for p, p0 in zip(trainer.policy.parameters(), params):
        assert torch.isfinite(p).all()
        assert not torch.equal(p, p0)  # the update went ahead for the healthy robots
    assert torch.isfinite(trainer.robot.leg_qd).all()  # robot 2 was reset


def test_cli_test_run_and_exact_resume(tmp_path):
    from warpswarm.loco_train import main

    args = ["--test", "--runs-root", str(tmp_path)]
    assert main(args) == 0
    ckpts = tmp_path / "loco-test" / "checkpoints"
    full = torch.load(ckpts / "step_0000003.pt", weights_only=True)["models"]["loco"]
    # "kill" after step 2: make it the latest checkpoint and resume
    (ckpts / "latest.pt").write_bytes((ckpts / "step_0000002.pt").read_bytes())
    (ckpts / "step_0000003.pt").unlink()
    assert main(args + ["--resume"]) == 0
    resumed = torch.load(ckpts / "latest.pt", weights_only=True)
    assert resumed["step"] == 3
    for k, v in full.items():
        assert torch.equal(v, resumed["models"]["loco"][k]), k


def test_resume_after_distillation_starts_from_distilled(tmp_path):
    """Stopped after the distillation but before the first checkpoint: --resume starts the gradient stage from the
    run's distilled.pt (here the committed policy put in its place) instead of failing or distilling again."""
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.loco_train import main

    args = ["--test", "--runs-root", str(tmp_path)]
    assert main(args) == 0
    run = tmp_path / "loco-test"
    for f in (run / "checkpoints").iterdir():
        f.unlink()
    committed = load_loco_policy("default").state_dict()
    torch.save({"model": committed}, run / "distilled.pt")
    assert main(args + ["--resume"]) == 0
    trained = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    assert trained["step"] == 3
    # three AdamW steps at lr 1e-3 move each weight by at most ~3e-3; a fresh initialisation is ~0.1 away
    for k, v in committed.items():
        assert (trained["models"]["loco"][k] - v).abs().max() < 0.01, k


def test_train_loco_script_runs_as_subprocess(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "loco.py"), "--test", "--runs-root", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "loco-test" / "checkpoints" / "latest.pt").is_file()
    assert (tmp_path / "loco-test" / "config.json").is_file()


def test_setting_out_of_range_is_a_usage_error(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "loco.py"), "--grid-spacing", "0.5", "--test",
                          "--runs-root", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "error: grid_spacing" in out.stderr and "Traceback" not in out.stderr
    assert not any(tmp_path.iterdir())


def test_missing_checkpoint_fails_clearly(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "train" / "loco.py"), "--resume", "--runs-root", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "error:" in out.stderr and "resume" in out.stderr


def test_evaluation_writes_json_whose_rmse_splits_into_bias_and_fluctuation(tmp_path):
    from warpswarm.loco_eval import evaluate_checkpoint

    out = tmp_path / "eval"
    report = evaluate_checkpoint(None, str(out), robots=2, seconds=3.0, speeds=(1.0,), conditions=("forward",),
                                 substeps=2)
    saved = json.loads((out / "loco_eval.json").read_text())
    assert saved["substeps"] == 2  # the physics rate it was measured at (train/loco.py --eval --sim.substeps)
    assert (out / "loco_tracking.png").stat().st_size > 5_000
    r = saved["results"]["forward_1"]
    assert r == report["results"]["forward_1"]
    assert r["falls"] == 0 and r["robots"] == 2 and r["command"]["vx"] == 1.0
    # the committed policy walks forward: the realised mean velocity points along the command
    assert 0.3 < r["velocity_mean_mps"][0] < 1.5
    assert r["tracking_bias_mps"] == pytest.approx(math.hypot(r["velocity_mean_mps"][0] - 1.0,
                                                              r["velocity_mean_mps"][1]))
    assert r["tracking_rmse_mps"] ** 2 == pytest.approx(r["tracking_bias_mps"] ** 2
                                                        + r["tracking_fluctuation_mps"] ** 2, rel=1e-6)
    assert r["tracking_fluctuation_mps"] ** 2 == pytest.approx(r["tracking_robot_spread_mps"] ** 2
                                                               + r["tracking_sway_mps"] ** 2, rel=1e-6)


def test_evaluation_starts_each_robot_at_its_own_gait_phase(monkeypatch):
    import warpswarm.world
    from warpswarm.loco_eval import evaluate_policy
    from warpswarm.policies import STANCE_JOINT_POS

    built = []

    class RecordingWorld(warpswarm.world.SwarmWorld):  # the evaluation's world, with the physics rate it was given
        def __init__(self, *args, **kwargs):
            built.append(kwargs.get("substeps"))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(warpswarm.world, "SwarmWorld", RecordingWorld)

    class Standing:  # holds the stance pose and records the gait phases it is shown
        phases = []

        def act(self, gait, robot, cmd_v, cmd_w, heading):
            self.phases.append(gait.phase.clone())
            return torch.tensor(STANCE_JOINT_POS).expand(gait.n_robots, 12).contiguous()

    stub = Standing()
    evaluate_policy(stub, robots=3, seconds=2.1, speeds=(1.0,), conditions=("forward",), substeps=3)
    assert built == [3]
    first = stub.phases[0]
    # distinct starting phases, so the robots are distinct samples rather than one trajectory replayed
    assert len(set(first.tolist())) == 3
    assert ((first >= 0) & (first < 1)).all()


def test_robot_spread_measures_how_far_each_robots_mean_lies_from_the_swarms():
    from warpswarm.loco_eval import robot_spread

    # robot 0 walks at 1.2 m/s throughout; robot 1 sways 0.6 / 1.0 m/s around its mean of 0.8 m/s; robot 2 fell at
    # once (no samples). Swarm mean over the counted samples: 1.0 m/s. Each robot's mean is 0.2 m/s from it.
    v = np.zeros((4, 3, 2))
    v[:, 0, 0] = 1.2
    v[:, 1, 0] = [0.6, 1.0, 0.6, 1.0]
    v[:, 2, 0] = 9.0
    ok = np.ones((4, 3), dtype=bool)
    ok[:, 2] = False
    assert robot_spread(v, ok, np.array([1.0, 0.0])) == pytest.approx(0.2)
    # a robot counted in fewer samples weighs less: robot 1 only in its first two
    ok[2:, 1] = False
    mean = np.array([(4 * 1.2 + 0.6 + 1.0) / 6, 0.0])
    want = math.sqrt((4 * (1.2 - mean[0]) ** 2 + 2 * (0.8 - mean[0]) ** 2) / 6)
    assert robot_spread(v, ok, mean) == pytest.approx(want)
    assert math.isnan(robot_spread(v, np.zeros((4, 3), dtype=bool), mean))


def test_evaluating_a_missing_checkpoint_exits_2_and_writes_nothing(tmp_path, capsys):
    from warpswarm.loco_train import main

    out = tmp_path / "eval"
    assert main(["--eval", str(tmp_path / "nope.pt"), "--eval-out", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert not out.exists()
    assert main(["--eval", "default", "--eval-out", str(out), "--eval-seconds", "1"]) == 2
    assert not out.exists()


def test_evaluation_cli_runs_only_the_asked_commands(tmp_path):
    from warpswarm.loco_train import main

    out = tmp_path / "eval"
    assert main(["--eval", "default", "--eval-out", str(out), "--robots-per-env", "2", "--eval-seconds", "2.5",
                 "--eval-speeds", "1.0", "--eval-conditions", "forward"]) == 0
    saved = json.loads((out / "loco_eval.json").read_text())
    assert list(saved["results"]) == ["forward_1"]
    assert saved["checkpoint"] == "warpswarm/assets/policies/loco_go2.pt"


def test_distilled_flag_skips_the_distillation_and_starts_from_the_given_policy(tmp_path):
    """--distilled CKPT: a new run whose gradient stage starts from CKPT (a distillation made elsewhere, e.g. on the
    CPU before a GPU run) without distilling again; the policy is copied into the run as distilled.pt."""
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.loco_train import main

    committed = load_loco_policy("default").state_dict()
    src = tmp_path / "elsewhere.pt"
    torch.save({"model": committed}, src)
    args = ["--test", "--runs-root", str(tmp_path), "--distilled", str(src)]
    assert main(args) == 0
    run = tmp_path / "loco-test"
    assert not (run / "distill.jsonl").exists()  # no distillation ran
    copied = torch.load(run / "distilled.pt", weights_only=True)["model"]
    trained = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)["models"]["loco"]
    for k, v in committed.items():
        assert torch.equal(copied[k], v), k
        assert (trained[k] - v).abs().max() < 0.01, k  # three small AdamW steps from it, not a fresh network
    # a resumable script passes the same flags again with --resume: the run continues, the file is not read
    src.unlink()
    (run / "checkpoints" / "latest.pt").write_bytes((run / "checkpoints" / "step_0000002.pt").read_bytes())
    assert main(args + ["--resume"]) == 0
    assert torch.load(run / "checkpoints" / "latest.pt", weights_only=True)["step"] == 3


def test_distilled_flag_with_a_bad_file_exits_2_and_writes_nothing(tmp_path, capsys):
    from warpswarm.loco_train import main

    bad = tmp_path / "not_a_policy.pt"
    bad.write_bytes(b"not a checkpoint")
    for ckpt in (tmp_path / "missing.pt", bad):
        assert main(["--test", "--runs-root", str(tmp_path / "runs"), "--distilled", str(ckpt)]) == 2
        assert "error: cannot use --distilled" in capsys.readouterr().err
    assert main(["--test", "--runs-root", str(tmp_path / "runs"), "--distilled", str(bad), "--init", "none"]) == 2
    assert not (tmp_path / "runs").exists()
