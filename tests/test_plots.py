# SPDX-License-Identifier: Apache-2.0
"""Learning-curve plots and the committed default policies."""

import json

import pytest


def test_learning_curve_from_a_metrics_file(tmp_path):
    from warpswarm.plots import learning_curve, main

    run = tmp_path / "run"
    run.mkdir()
    rows = [{"step": i + 1, "time": 100.0 + 0.5 * i, "loss/total": 2.0 / (i + 1), "loss/velocity": 1.0 / (i + 1),
             "rate/success": i / 50, "perf/robot_steps_per_s": 1000.0} for i in range(50)]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"step": 51, "ti')
    out = learning_curve(run, tmp_path / "curve.png", window=5)
    assert out.stat().st_size > 10_000
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "metrics.jsonl").write_text("")
    assert main([str(empty), "--out", str(tmp_path / "x.png")]) == 2
    assert not (tmp_path / "x.png").exists()


def test_robot_steps_come_from_the_config_not_the_resume_gap():
    from warpswarm.plots import robot_steps

    # three steps 1 s apart, then a 30 s restart before the fourth (a resumed run), each step 1,000 robot-steps
    rows = [{"step": s, "time": t, "perf/robot_steps_per_s": 1000.0}
            for s, t in ((1, 1.0), (2, 2.0), (3, 3.0), (4, 33.0))]
    config = {"envs": 2, "robots_per_env": 5, "sim_steps_per_opt_step": 100}
    assert robot_steps(rows, config).tolist() == [1000.0, 2000.0, 3000.0, 4000.0]
    # without a config the rate times the wall-clock counts the restart as steps
    assert robot_steps(rows)[-1] == pytest.approx(33_000.0)


def test_committed_policies_load():
    import torch

    from warpswarm.checkpoints import load_loco_policy, load_nav_policy
    from warpswarm.policies import LOCO_OBS_DIM

    loco = load_loco_policy()
    assert loco(torch.zeros(3, LOCO_OBS_DIM)).shape == (3, 12)
    nav = load_nav_policy("default")
    assert sum(p.numel() for p in nav.parameters()) > 100_000


def test_missing_default_style_checkpoint_fails_clearly(tmp_path):
    from warpswarm.checkpoints import load_nav_policy
    from warpswarm.runs import CheckpointNotFoundError

    with pytest.raises(CheckpointNotFoundError):
        load_nav_policy(tmp_path / "nope.pt")


def test_gzipped_metrics_read_like_plain_ones(tmp_path):
    import gzip

    from warpswarm.runs import read_metrics

    text = "".join(json.dumps({"step": i, "loss/total": 1.0 / i}) + "\n" for i in range(1, 6)) + '{"step": 6, "lo'
    (tmp_path / "m.jsonl").write_text(text)
    with gzip.open(tmp_path / "m.jsonl.gz", "wt") as f:
        f.write(text)
    plain = read_metrics(tmp_path / "m.jsonl")
    assert [r["step"] for r in plain] == [1, 2, 3, 4, 5]
    assert read_metrics(tmp_path / "m.jsonl.gz") == plain
