# SPDX-License-Identifier: Apache-2.0
"""benchmarks/ppo_compare.py: sample counts and the first sample at which ours reaches PPO's final reward."""

import json

import numpy as np
from scriptload import load_script

pc = load_script("benchmarks/ppo_compare.py")


def test_ours_curve_counts_samples_and_wall_clock():
    rows = [{"time": 100.0 + 2.0 * i, "loss/total": 1.0 / (i + 1)} for i in range(5)]
    c = pc.ours_curve(rows, robots=4, steps=80)
    assert np.allclose(c["samples"], [320, 640, 960, 1280, 1600])
    assert np.allclose(c["wall_s"], [2, 4, 6, 8, 10])  # the first update's duration taken as the second's
    assert np.allclose(c["reward"], [-1.0, -0.5, -1 / 3, -0.25, -0.2])


def test_compare_finds_first_sample_reaching_ppo_final():
    ours = {"samples": np.arange(1, 11) * 100.0, "wall_s": np.arange(1, 11) * 1.0,
            "reward": -np.linspace(2.0, 0.2, 10)}
    ppo = {"samples": np.arange(1, 21) * 1000.0, "wall_s": np.arange(1, 21) * 3.0, "reward": np.full(20, -1.0)}
    s = pc.compare(ours, ppo, window=1)
    assert s["ppo_final_reward"] == -1.0
    # ours: -2.0, -1.8, ..., first >= -1.0 at index 5 (-1.0)
    assert s["ours_samples_to_ppo_final"] == 600.0
    assert s["sample_ratio"] == 600.0 / 20000.0
    assert not s["goal_sample_ratio_le_0.02"]


def test_compare_sustained_crossing_ignores_an_early_transient():
    # ours peaks above PPO's final early (-0.5 at index 1), drops below, and stays above from index 6 on
    r = np.array([-2.0, -0.5, -1.5, -1.8, -1.6, -1.2, -0.9, -0.8, -0.7, -0.6])
    ours = {"samples": np.arange(1, 11) * 100.0, "wall_s": np.arange(1, 11) * 1.0, "reward": r}
    ppo = {"samples": np.arange(1, 11) * 1000.0, "wall_s": np.arange(1, 11) * 3.0, "reward": np.full(10, -1.0)}
    s = pc.compare(ours, ppo, window=1)
    assert s["ours_samples_to_ppo_final"] == 200.0
    assert s["ours_samples_to_ppo_final_sustained"] == 700.0
    assert s["sample_ratio_sustained"] == 700.0 / 10000.0
    assert s["goal_sample_ratio_le_0.02"] and not s["goal_sample_ratio_sustained_le_0.02"]
    # ending below PPO's final: no sustained crossing
    s = pc.compare({**ours, "reward": r[:3]}, ppo, window=1)
    assert s["ours_samples_to_ppo_final_sustained"] is None and s["sample_ratio_sustained"] is None


def test_compare_reports_none_when_never_reached(tmp_path):
    ours = {"samples": np.array([100.0, 200.0]), "wall_s": np.array([1.0, 2.0]), "reward": np.array([-5.0, -4.0])}
    ppo = {"samples": np.array([1000.0]), "wall_s": np.array([3.0]), "reward": np.array([-1.0])}
    s = pc.compare(ours, ppo, window=1)
    assert s["sample_ratio"] is None and s["ours_samples_to_ppo_final"] is None


def test_cli_writes_json_and_png_and_rejects_missing_file(tmp_path):
    ours = tmp_path / "m.jsonl"
    ours.write_text("\n".join(json.dumps({"time": float(i), "loss/total": 2.0 - 0.1 * i}) for i in range(10)))
    ppo = tmp_path / "p.jsonl"
    ppo.write_text("\n".join(json.dumps({"samples": 100 * (i + 1), "wall_s": i + 1.0, "reward_per_step": -1.5})
                             for i in range(10)))
    assert pc.main(["--ours", str(ours), "--ours-robots", "2", "--ppo", str(ppo), "--out",
                    str(tmp_path / "cmp"), "--window", "1"]) == 0
    summary = json.loads((tmp_path / "cmp.json").read_text())
    assert summary["ours_samples_to_ppo_final"] == 6 * 160.0
    assert (tmp_path / "cmp.png").stat().st_size > 0
    assert pc.main(["--ours", str(tmp_path / "nope.jsonl"), "--ours-robots", "2", "--ppo", str(ppo),
                    "--out", str(tmp_path / "x")]) == 2


def test_several_seeds_compare_against_the_mean_ppo_final(tmp_path):
    def ours_file(name, rewards):
        f = tmp_path / name
        f.write_text("\n".join(json.dumps({"time": float(i), "loss/total": -r}) for i, r in enumerate(rewards)))
        return str(f)

    def ppo_file(name, final):
        f = tmp_path / name
        f.write_text("\n".join(json.dumps({"samples": 1000 * (i + 1), "wall_s": i + 1.0, "reward_per_step": final})
                               for i in range(10)))
        return str(f)

    # PPO runs end at -1.0 and -2.0: the reference is -1.5; ours run a reaches it at update 3, run b at update 5
    a = ours_file("a.jsonl", [-3.0, -2.0, -1.5, -1.0, -0.5])
    b = ours_file("b.jsonl", [-3.0, -2.5, -2.0, -1.8, -1.4])
    assert pc.main(["--ours", a, b, "--ours-robots", "1", "--ours-steps", "10", "--ppo", ppo_file("x.jsonl", -1.0),
                    ppo_file("y.jsonl", -2.0), "--out", str(tmp_path / "cmp"), "--window", "1"]) == 0
    s = json.loads((tmp_path / "cmp.json").read_text())
    assert s["ppo_final_reward"] == -1.5 and s["ppo_final_reward_per_run"] == [-1.0, -2.0]
    assert s["ours_samples_to_ppo_final_per_run"] == [30.0, 50.0]
    assert s["ours_samples_to_ppo_final"] == 40.0
    assert s["sample_ratio"] == 40.0 / 10000.0
    assert s["runs_ours"] == 2 and s["ours_metrics"] == [a, b]
    assert s["ppo_samples_per_run"] == [10000.0, 10000.0] and s["ppo_wall_s_per_run"] == [10.0, 10.0]
    # a run that never gets there makes the mean undefined
    c = ours_file("c.jsonl", [-3.0, -2.9])
    assert pc.main(["--ours", a, c, "--ours-robots", "1", "--ppo", ppo_file("x.jsonl", -1.0),
                    ppo_file("y.jsonl", -2.0), "--out", str(tmp_path / "cmp2"), "--window", "1"]) == 0
    s = json.loads((tmp_path / "cmp2.json").read_text())
    assert s["sample_ratio"] is None and s["ours_samples_to_ppo_final_per_run"][1] is None
