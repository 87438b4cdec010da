# SPDX-License-Identifier: Apache-2.0
"""Learning curves of our method against the PPO baseline, in the same units.

Reward per robot-step = minus the navigation loss per step (the PPO baseline's reward, ``warpswarm.ppo``; our
trainer logs the same loss as ``loss/total``). Samples are robot-steps at 60 Hz for both: ours
``robots x sim_steps_per_opt_step`` per update, PPO the ``samples`` column of ``ppo_metrics.jsonl``. Wall-clock:
ours from the ``time`` stamps of ``metrics.jsonl`` (first update's duration estimated as the second's), PPO its
``wall_s`` column. The summary says how many samples and seconds ours needed to reach PPO's final reward (mean of
its last 10 % of iterations), both curves smoothed by a moving average::

    python benchmarks/ppo_compare.py --ours results/camera/train_ss4_metrics.jsonl --ours-robots 16 \\
        --ppo runs/ppo_exchange16/ppo_metrics.jsonl --out results/ppo/position_exchange
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _read(path: str) -> list[dict]:
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no metrics file at {p}")
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def _smooth(x: np.ndarray, k: int) -> np.ndarray:
    """Trailing moving average over at most ``k`` values (all available ones at the start)."""
    from warpswarm.plots import trailing_mean

    return trailing_mean(x, max(1, min(k, len(x))))


def ours_curve(rows: list[dict], robots: int, steps: int) -> dict:
    rows = [r for r in rows if "loss/total" in r]
    t = np.array([r["time"] for r in rows], dtype=float)
    dt = np.diff(t)
    first = dt[0] if len(dt) else 0.0
    wall = np.concatenate([[first], first + np.cumsum(dt)])
    reward = -np.array([r["loss/total"] for r in rows], dtype=float)
    samples = robots * steps * np.arange(1, len(rows) + 1, dtype=float)
    return {"samples": samples, "wall_s": wall, "reward": reward}


def ppo_curve(rows: list[dict]) -> dict:
    rows = [r for r in rows if "reward_per_step" in r]
    return {"samples": np.array([r["samples"] for r in rows], dtype=float),
            "wall_s": np.array([r["wall_s"] for r in rows], dtype=float),
            "reward": np.array([r["reward_per_step"] for r in rows], dtype=float)}


def compare(ours: dict, ppo: dict, window: int = 20) -> dict:
    ours_s = _smooth(ours["reward"], window)
    tail = max(1, len(ppo["reward"]) // 10)
    ppo_final = float(np.mean(ppo["reward"][-tail:]))
    hit = np.flatnonzero(ours_s >= ppo_final)
    out = {
        "ppo_final_reward": ppo_final,
        "ppo_samples": float(ppo["samples"][-1]),
        "ppo_wall_s": float(ppo["wall_s"][-1]),
        "ours_final_reward": float(np.mean(ours["reward"][-max(1, len(ours["reward"]) // 10):])),
        "ours_samples": float(ours["samples"][-1]),
        "ours_wall_s": float(ours["wall_s"][-1]),
        "smoothing_window": window,
    }
    if len(hit):
        i = int(hit[0])
        out["ours_samples_to_ppo_final"] = float(ours["samples"][i])
        out["ours_wall_s_to_ppo_final"] = float(ours["wall_s"][i])
        out["sample_ratio"] = float(ours["samples"][i] / ppo["samples"][-1])
    else:
        out["ours_samples_to_ppo_final"] = None
        out["ours_wall_s_to_ppo_final"] = None
        out["sample_ratio"] = None
    # The first crossing can come from an early transient (the smoothed curve of the first episodes); the sustained
    # one is the first update from which the smoothed curve never falls below PPO's final reward again.
    below = np.flatnonzero(ours_s < ppo_final)
    j = 0 if not len(below) else int(below[-1]) + 1
    if j < len(ours_s):
        out["ours_samples_to_ppo_final_sustained"] = float(ours["samples"][j])
        out["sample_ratio_sustained"] = float(ours["samples"][j] / ppo["samples"][-1])
    else:
        out["ours_samples_to_ppo_final_sustained"] = None
        out["sample_ratio_sustained"] = None
    out["goal_sample_ratio_le_0.02"] = bool(out["sample_ratio"] is not None and out["sample_ratio"] <= 0.02)
    out["goal_sample_ratio_sustained_le_0.02"] = bool(out["sample_ratio_sustained"] is not None
                                                      and out["sample_ratio_sustained"] <= 0.02)
    return out


def plot(ours: dict, ppo: dict, summary: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    window = summary["smoothing_window"]
    ours_s, ppo_s = _smooth(ours["reward"], window), _smooth(ppo["reward"], window)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, label in ((axes[0], "samples", "robot-steps (60 Hz)"), (axes[1], "wall_s", "wall-clock [s]")):
        ax.plot(ours[key], ours["reward"], color="C0", alpha=0.25, lw=0.8)
        ax.plot(ours[key], ours_s, color="C0", label="ours (surrogate gradients)")
        ax.plot(ppo[key], ppo["reward"], color="C3", alpha=0.25, lw=0.8)
        ax.plot(ppo[key], ppo_s, color="C3", label="PPO (rsl-rl)")
        ax.axhline(summary["ppo_final_reward"], color="C3", ls="--", lw=1, label="PPO final")
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("reward per step (= - navigation loss)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("--ours", required=True, help="our trainer's metrics.jsonl")
    p.add_argument("--ours-robots", type=int, required=True, help="robots of our run (envs x robots per env)")
    p.add_argument("--ours-steps", type=int, default=80, help="simulation steps per update of our run")
    p.add_argument("--ppo", required=True, help="train/ppo.py's ppo_metrics.jsonl")
    p.add_argument("--window", type=int, default=20, help="moving-average window [updates / iterations]")
    p.add_argument("--out", required=True, help="output stem: writes STEM.json and STEM.png")
    p.add_argument("--title", default="ours vs PPO")
    args = p.parse_args(argv)
    try:
        ours = ours_curve(_read(args.ours), args.ours_robots, args.ours_steps)
        ppo = ppo_curve(_read(args.ppo))
    except (FileNotFoundError, json.JSONDecodeError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not len(ours["reward"]) or not len(ppo["reward"]):
        print("error: a metrics file holds no rewards", file=sys.stderr)
        return 2
    summary = compare(ours, ppo, args.window)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot(ours, ppo, summary, out.with_name(out.name + ".png"), args.title)
    summary.update({"ours_metrics": args.ours, "ppo_metrics": args.ppo})
    tmp = out.with_name(out.name + ".json.tmp")
    tmp.write_text(json.dumps(summary, indent=1) + "\n")
    tmp.replace(out.with_name(out.name + ".json"))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
