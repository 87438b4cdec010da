# SPDX-License-Identifier: Apache-2.0
"""Run folders, checkpoints (bit-for-bit resume), metrics, the NaN guard, and the config CLI/dict round trip."""

import dataclasses
import json
import os
import random
import typing

import numpy as np
import pytest
import torch
from torch import nn

from warpswarm import runs as R
from warpswarm.config import (
    LocoTrainConfig,
    NavTrainConfig,
    SimConfig,
    config_from_dict,
    config_to_dict,
    field_docs,
    parse_config,
)
from warpswarm.gait import TrotGait
from warpswarm.losses import LocoLossConfig, NavLossConfig

# ---------------------------------------------------------------------------------------------------------------
# Bit-for-bit resume
# ---------------------------------------------------------------------------------------------------------------


def _build():
    model = nn.Sequential(nn.Linear(4, 16), nn.ReLU(), nn.Dropout(0.2), nn.Linear(16, 1))
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2, betas=(0.5, 0.95))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=6, eta_min=1e-4)
    gen = torch.Generator().manual_seed(11)
    np_gen = np.random.default_rng(12)
    gait = TrotGait(3, generator=gen)
    return model, opt, sched, gen, np_gen, gait


def _train_step(model, opt, sched, gen, np_gen, gait):
    """Draws from every RNG a trainer uses: torch global (data, dropout), numpy, python, explicit generators."""
    x = torch.randn(8, 4)
    noise = torch.from_numpy(np.random.randn(8, 1).astype(np.float32))
    scale = random.random()
    extra = torch.randn(8, 1, generator=gen) + float(np_gen.standard_normal())
    gait.advance(1 / 60)
    gait.reset(torch.tensor([int(torch.randint(0, 3, (1,), generator=gen))]))
    y = x.sum(1, keepdim=True) * scale + noise + extra + gait.phase.sum()
    loss = ((model(x) - y) ** 2).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    sched.step()


def _objects(model, opt, sched, gen, np_gen, gait):
    return dict(models={"toy": model}, optimizers={"toy": opt}, schedulers={"toy": sched}, stateful={"gait": gait},
                generators={"gen": gen, "np_gen": np_gen})


@pytest.mark.parametrize("restore_rng", [True, False])
def test_resume_continues_bit_for_bit(tmp_path, restore_rng):
    cfg = LocoTrainConfig(run_name="toy")
    # uninterrupted reference: 3 steps
    R.seed_everything(0)
    ref = _build()
    for _ in range(3):
        _train_step(*ref)

    # interrupted: 2 steps, checkpoint, drop everything, resume, 1 step
    R.seed_everything(0)
    run = R.RunDir.create(tmp_path, "toy", cfg)
    objs = _build()
    for _ in range(2):
        _train_step(*objs)
    run.save_checkpoint(2, periodic=True, config=cfg, extra={"note": "two"}, **_objects(*objs))
    del objs
    R.seed_everything(999)  # a restarted process starts from other RNG states
    run = R.RunDir.create(tmp_path, "toy", cfg, resume=True)
    resumed = _build()
    if restore_rng:
        ckpt = run.load_latest(**_objects(*resumed))
    else:
        ckpt = run.load_latest(restore_rng=False, **{k: v for k, v in _objects(*resumed).items() if k != "generators"})
    assert ckpt.step == 2 and ckpt.extra == {"note": "two"} and ckpt.config == config_to_dict(cfg)
    _train_step(*resumed)

    same = all(torch.equal(a, b) for a, b in zip(ref[0].parameters(), resumed[0].parameters()))
    assert same == restore_rng  # and without the RNG restore the continuation differs: the test can fail
    if restore_rng:
        assert ref[2].get_last_lr() == resumed[2].get_last_lr()
        assert torch.equal(ref[5].phase, resumed[5].phase)
        for pa, pb in zip(ref[1].state_dict()["state"].values(), resumed[1].state_dict()["state"].values()):
            assert torch.equal(pa["exp_avg"], pb["exp_avg"]) and torch.equal(pa["exp_avg_sq"], pb["exp_avg_sq"])
    assert run.list_checkpoints() == [run.checkpoint_path(2)]


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    model = nn.Linear(2, 2)
    path = tmp_path / "ck" / "latest.pt"
    R.save_checkpoint(path, 1, models={"m": model})
    before = path.read_bytes()
    with torch.no_grad():
        model.weight.add_(1.0)

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(R.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        R.save_checkpoint(path, 2, models={"m": model})
    monkeypatch.undo()
    assert path.read_bytes() == before  # the old checkpoint survived the failed write
    assert sorted(p.name for p in path.parent.iterdir()) == ["latest.pt"]  # no temp file left behind
    assert R.read_checkpoint(path)["step"] == 1


def test_missing_checkpoint_is_a_clear_cli_error(tmp_path, capsys):
    missing = tmp_path / "nope.pt"
    with pytest.raises(R.CheckpointNotFoundError, match="nope.pt"):
        R.load_checkpoint(missing, models={"m": nn.Linear(1, 1)})

    def main(argv):
        R.load_checkpoint(missing)

    assert R.run_cli(main, []) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: checkpoint not found") and "nope.pt" in err
    assert R.run_cli(lambda argv: None, []) == 0


def test_checkpoint_missing_object_is_reported(tmp_path):
    path = tmp_path / "c.pt"
    R.save_checkpoint(path, 3, models={"nav": nn.Linear(1, 1)})
    with pytest.raises(R.CheckpointMismatchError, match="loco"):
        R.load_checkpoint(path, models={"loco": nn.Linear(1, 1)})


# ---------------------------------------------------------------------------------------------------------------
# Run folder
# ---------------------------------------------------------------------------------------------------------------


def test_run_dir_refuses_overwrite_unless_forced_or_resumed(tmp_path):
    cfg = NavTrainConfig(run_name="a", robots_per_env=8)
    run = R.RunDir.create(tmp_path, "a", cfg)
    assert json.loads(run.config_path.read_text()) == config_to_dict(cfg)
    assert run.read_config(NavTrainConfig) == cfg
    (run.path / "marker").write_text("x")
    with pytest.raises(R.RunExistsError, match="--resume"):
        R.RunDir.create(tmp_path, "a", cfg)
    R.RunDir.create(tmp_path, "a", cfg, resume=True)
    assert (run.path / "marker").exists()
    changed = dataclasses.replace(cfg, opt_steps=10)
    with pytest.raises(R.ConfigMismatchError, match="opt_steps"):
        R.RunDir.create(tmp_path, "a", changed, resume=True)
    R.RunDir.create(tmp_path, "a", changed, resume=True, allow_changes=["opt_steps"])
    assert run.read_config(NavTrainConfig).opt_steps == 10
    with pytest.raises(R.CheckpointNotFoundError, match="no checkpoint"):
        run.load_latest()
    R.RunDir.create(tmp_path, "a", cfg, force=True)
    assert not (run.path / "marker").exists()
    with pytest.raises(R.CheckpointNotFoundError, match="cannot resume"):
        R.RunDir.create(tmp_path, "b", cfg, resume=True)
    with pytest.raises(R.RunError):
        R.RunDir.create(tmp_path, "../x", cfg)


def test_resume_accepts_an_option_added_since_the_run_at_its_default(tmp_path):
    cfg = LocoTrainConfig(run_name="old")
    run = R.RunDir.create(tmp_path, "old", cfg)
    stored = json.loads(run.config_path.read_text())
    del stored["full_speed_share"], stored["sim"]["contact_gap"]  # as written before those options existed
    run.config_path.write_text(json.dumps(stored))
    R.RunDir.create(tmp_path, "old", cfg, resume=True)
    assert json.loads(run.config_path.read_text()) == config_to_dict(cfg)  # rewritten in full
    run.config_path.write_text(json.dumps(stored))
    with pytest.raises(R.ConfigMismatchError, match="full_speed_share: 0.0 -> 0.5"):
        R.RunDir.create(tmp_path, "old", dataclasses.replace(cfg, full_speed_share=0.5), resume=True)
    stored["robots_per_env"] = 7  # an option the run had, changed: still a mismatch
    run.config_path.write_text(json.dumps(stored))
    with pytest.raises(R.ConfigMismatchError, match="robots_per_env"):
        R.RunDir.create(tmp_path, "old", cfg, resume=True)


def test_metrics_flushed_per_write_and_trimmed_on_resume(tmp_path):
    run = R.RunDir.create(tmp_path, "m", LocoTrainConfig())
    log = run.metrics()
    for step in range(1, 6):
        log.log(step, {"loss": {"v": torch.tensor(step * 0.5), "h": step}, "rate": 10.0})
        # readable before close: a crash loses nothing already logged
        assert len(R.read_metrics(run.path / R.METRICS_FILE)) == step
    log.log(6, {"loss": float("nan")})
    log.close()
    records = R.read_metrics(run.path / R.METRICS_FILE)
    assert records[1]["loss.v"] == 1.0 and records[1]["loss.h"] == 2.0 and np.isnan(records[5]["loss"])
    assert any(p.name.startswith("events.out.tfevents") for p in (run.path / R.TENSORBOARD_DIR).iterdir())
    with run.metrics(start_step=3, tensorboard=False) as log:
        assert [r["step"] for r in R.read_metrics(run.path / R.METRICS_FILE)] == [1, 2, 3]
        log.log(4, {"loss": 1.0})
    assert [r["step"] for r in R.read_metrics(run.path / R.METRICS_FILE)] == [1, 2, 3, 4]


def test_progress_bar_and_rate_meter():
    bar = R.progress_bar(5, initial=2, disable=True)
    assert list(bar) == [2, 3, 4]
    meter = R.RateMeter(1000)
    assert meter.tick() > 0


# ---------------------------------------------------------------------------------------------------------------
# NaN guard
# ---------------------------------------------------------------------------------------------------------------


def test_nan_guard_skips_update_and_names_robots():
    torch.manual_seed(0)
    model = nn.Linear(3, 1)
    opt = torch.optim.AdamW(model.parameters(), lr=0.1)
    guard = R.NanGuard()
    x = torch.randn(5, 3)
    x[2, 1] = float("nan")  # robot 2's state blew up
    before = [p.detach().clone() for p in model.parameters()]
    per_robot = (model(x) ** 2).squeeze(-1)
    loss = per_robot.mean()
    opt.zero_grad()
    loss.backward()
    result = guard.step(opt, loss, per_robot=[per_robot])
    assert not result.updated and not result.reset_all
    assert result.bad_robots.tolist() == [2]
    assert all(torch.equal(a, b) for a, b in zip(before, model.parameters()))  # never trained on NaN
    assert all(p.grad is None for p in model.parameters())
    assert guard.metrics()["nan/skipped_updates"] == 1.0 and guard.metrics()["nan/robots_reset"] == 1.0

    # masking robot 2 out of the loss *after* its NaN entered the graph still poisons the weight gradient
    # (0 * NaN): the guard catches it
    keep = torch.isfinite(x).all(1)
    per_robot = (model(x) ** 2).squeeze(-1)
    loss = per_robot[keep].mean()
    opt.zero_grad()
    loss.backward()
    result = guard.step(opt, loss, per_robot=[per_robot])
    assert not result.updated and "gradients" in result.reason and result.bad_robots.tolist() == [2]
    assert guard.metrics()["nan/skipped_updates"] == 2.0

    # replacing the bad robot's inputs trains, and robot 2 is still flagged for reset
    clean = torch.where(keep[:, None], x, torch.zeros_like(x))
    per_robot = (model(clean) ** 2).squeeze(-1)
    loss = per_robot[keep].mean()
    opt.zero_grad()
    loss.backward()
    result = guard.step(opt, loss, per_robot=[x])
    assert result.updated and result.bad_robots.tolist() == [2]
    assert not all(torch.equal(a, b) for a, b in zip(before, model.parameters()))
    assert guard.metrics()["nan/skipped_updates"] == 2.0 and guard.metrics()["nan/robots_reset"] == 3.0


def test_nan_guard_on_gradients_only_resets_all():
    model = nn.Linear(2, 1)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    loss = model(torch.ones(4, 2)).sum()
    loss.backward()
    model.weight.grad[0, 0] = float("inf")
    before = model.weight.detach().clone()
    result = R.NanGuard().step(opt, loss, per_robot=[torch.zeros(4)])
    assert not result.updated and result.reset_all and result.bad_robots.numel() == 0
    assert "gradients" in result.reason
    assert torch.equal(model.weight, before)


# ---------------------------------------------------------------------------------------------------------------
# Config CLI and dict round trip
# ---------------------------------------------------------------------------------------------------------------


def test_defaults_match_supplementary_table_1():
    nav, loco = NavTrainConfig(), LocoTrainConfig()
    assert (nav.envs, nav.robots_per_env, nav.opt_steps, nav.sim_steps_per_opt_step) == (4, 96, 1250, 80)
    assert (nav.policy_hz, nav.lr, nav.lr_min, nav.betas, nav.max_speed_range) == (15.0, 1e-3, 1e-5, (0.5, 0.95),
                                                                                    (0.51, 1.5))
    assert nav.frames_per_policy_step == 4 and nav.episode_timeout == 20.0 and nav.robots == 384
    assert (loco.envs, loco.robots_per_env, loco.opt_steps, loco.sim_steps_per_opt_step) == (1, 96, 5000, 20)
    assert (loco.lr, loco.lr_min, loco.gait_freq_range, loco.swing_ratio) == (1e-3, 1e-4, (1.7, 2.5), 0.5)
    assert NavLossConfig().weights() == dict(velocity=1, obstacle=2, collision=2, speed=0.01, acceleration=0.01,
                                             direction=1, target_direction=0.5, time=0.2)
    assert LocoLossConfig().weights() == dict(velocity=5, orientation=2, angular_velocity=1, height=1e2, gravity=1,
                                              action=4, torque=1e-3, swing=1e2)
    sim = SimConfig()
    assert sim.control_hz == 60.0 and sim.dt == pytest.approx(1 / 240)


def test_parse_config_flags():
    cfg = parse_config(NavTrainConfig, [
        "--robots-per-env", "8", "--sim.substeps", "2", "--max-speed-range", "0.6", "1.2", "--no-freeze-loco",
        "--loss.obstacle", "3", "--sim.solver", "mujoco_cpu", "--loco-checkpoint", "runs/loco/checkpoints/latest.pt",
        "--no-camera.noise.enabled",
    ])
    assert cfg.robots_per_env == 8 and cfg.sim.substeps == 2 and cfg.max_speed_range == (0.6, 1.2)
    assert cfg.freeze_loco is False and cfg.loss.obstacle == 3.0 and cfg.sim.solver == "mujoco_cpu"
    assert cfg.loco_checkpoint.endswith("latest.pt") and cfg.camera.noise.enabled is False
    assert parse_config(NavTrainConfig, ["--loco-checkpoint", "none"]).loco_checkpoint is None
    assert parse_config(NavTrainConfig, []) == NavTrainConfig()


@pytest.mark.parametrize("argv", [
    ["--robots", "8"],  # abbreviation of --robots-per-env: refused
    ["--sim.solver", "bullet"],  # not a choice
    ["--max-speed-range", "2.0", "1.0"],  # min > max, rejected by validation
    ["--policy-hz", "7"],  # does not divide 60 Hz
    ["--envs", "x"],
])
def test_parse_config_rejects(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_config(NavTrainConfig, argv)
    assert exc.value.code == 2


@pytest.mark.parametrize("cls", [NavTrainConfig, LocoTrainConfig, SimConfig])
def test_config_dict_round_trip_through_json(cls):
    base = cls()
    d = config_to_dict(base)
    assert config_from_dict(cls, json.loads(json.dumps(d))) == base
    if cls is NavTrainConfig:
        custom = dataclasses.replace(base, betas=(0.4, 0.9), loco_checkpoint="x.pt",
                                     loss=NavLossConfig(obstacle=3.0), sim=SimConfig(substeps=2, solver="mujoco_cpu"))
        again = config_from_dict(cls, json.loads(json.dumps(config_to_dict(custom))))
        assert again == custom and isinstance(again.betas, tuple) and isinstance(again.sim, SimConfig)


def test_config_from_dict_is_strict():
    with pytest.raises(ValueError, match="unknown keys"):
        config_from_dict(NavTrainConfig, {"robots_per_world": 3})
    with pytest.raises(ValueError, match="SimConfig at sim: unknown keys"):
        config_from_dict(NavTrainConfig, {"sim": {"unknown": 1}})
    with pytest.raises(ValueError, match="substeps"):
        config_from_dict(NavTrainConfig, {"sim": {"substeps": "4"}})
    assert config_from_dict(NavTrainConfig, {"lr": 1}).lr == 1.0  # ints are valid floats


@pytest.mark.parametrize("cls", [SimConfig, NavLossConfig, LocoLossConfig, NavTrainConfig, LocoTrainConfig])
def test_every_field_is_documented_with_a_unit(cls):
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        assert docs.get(f.name), f"{cls.__name__}.{f.name} has no docstring"
        tp = hints[f.name]
        numeric = tp in (int, float) or typing.get_origin(tp) is tuple
        if numeric:
            assert "[" in docs[f.name], f"{cls.__name__}.{f.name} docstring names no unit"


def test_frozen_and_validated():
    cfg = NavTrainConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.lr = 1.0
    with pytest.raises(ValueError, match="alpha|>= 0"):
        NavLossConfig(velocity=-1.0)
    with pytest.raises(ValueError, match="swing_ratio"):
        LocoTrainConfig(swing_ratio=1.0)
    assert os.fspath(R.RunDir("x").latest_path).endswith("checkpoints/latest.pt")
