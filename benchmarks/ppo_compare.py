# SPDX-License-Identifier: Apache-2.0
"""Learning curves of our method against the PPO baseline, in the same units.

Reward per robot-step = minus the navigation loss per step (the PPO baseline's reward, ``warpswarm.ppo``; our
trainer logs the same loss as ``loss/total``). Samples are robot-steps at 60 Hz for both: ours
``robots x sim_steps_per_opt_step`` per update, PPO the ``samples`` column of ``ppo_metrics.jsonl``. Wall-clock:
ours from the ``time`` stamps of ``metrics.jsonl`` (first update's duration estimated as the second's), PPO its
``wall_s`` column. The summary says how many samples and seconds ours needed to reach PPO's final reward (mean of
its last 10 % of iterations), both curves smoothed by a moving average. With several seeds (``--ours A B C
--ppo X Y Z``) PPO's final reward is the mean over its runs and the summary gives each of our runs and the mean::

    python benchmarks/ppo_compare.py --ours results/camera/train_ss4_metrics.jsonl.gz --ours-robots 16 \\
        --ppo runs/ppo_exchange16/ppo_metrics.jsonl --out results/ppo/position_exchange
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from warpswarm.runs import read_metrics_text


def _read(path: str) -> list[dict]:
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no metrics file at {p}")
    return [json.loads(line) for line in read_metrics_text(p).splitlines() if line.strip()]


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


def final_reward(curve: dict) -> float:
    """Mean reward of the last 10 % of a curve's points."""
    return float(np.mean(curve["reward"][-max(1, len(curve["reward"]) // 10):]))


def _crossings(ours: dict, ppo_final: float, ppo_samples: float, window: int) -> dict:
    """Where one run of ours reaches ``ppo_final``: its final reward and size, the first crossing of the smoothed
    curve and the sustained one, in samples and as a share of ``ppo_samples`` (``None`` where never reached)."""
    ours_s = _smooth(ours["reward"], window)
    out = {"ours_final_reward": final_reward(ours), "ours_samples": float(ours["samples"][-1]),
           "ours_wall_s": float(ours["wall_s"][-1])}
    hit = np.flatnonzero(ours_s >= ppo_final)
    if len(hit):
        i = int(hit[0])
        out["ours_samples_to_ppo_final"] = float(ours["samples"][i])
        out["ours_wall_s_to_ppo_final"] = float(ours["wall_s"][i])
        out["sample_ratio"] = float(ours["samples"][i] / ppo_samples)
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
        out["sample_ratio_sustained"] = float(ours["samples"][j] / ppo_samples)
    else:
        out["ours_samples_to_ppo_final_sustained"] = None
        out["sample_ratio_sustained"] = None
    return out


def _with_goals(out: dict) -> dict:
    """Add the paper's "PPO's final reward with <= 2 % of its samples" verdicts (first and sustained crossing)."""
    for suffix in ("", "_sustained"):
        ratio = out["sample_ratio" + suffix]
        out[f"goal_sample_ratio{suffix}_le_0.02"] = bool(ratio is not None and ratio <= 0.02)
    return out


def compare(ours: dict, ppo: dict, window: int = 20) -> dict:
    """Where ``ours`` reaches the final reward of ``ppo`` (see :func:`_crossings`)."""
    ppo_final, ppo_samples = final_reward(ppo), float(ppo["samples"][-1])
    out = {"ppo_final_reward": ppo_final, "ppo_samples": ppo_samples, "ppo_wall_s": float(ppo["wall_s"][-1]),
           "smoothing_window": window}
    out.update(_crossings(ours, ppo_final, ppo_samples, window))
    return _with_goals(out)


def compare_runs(ours_runs: list[dict], ppo_runs: list[dict], window: int = 20) -> dict:
    """Several seeds of each method: PPO's final reward is the mean over its runs, every run of ours is compared
    against it (:func:`_crossings`, ratios to PPO's mean sample count), and the top-level fields are the means over
    the runs (a sample count or ratio that some run never reached makes its mean ``None``)."""
    if len(ours_runs) == 1 and len(ppo_runs) == 1:
        return compare(ours_runs[0], ppo_runs[0], window)
    ppo_finals = [final_reward(p) for p in ppo_runs]
    ref = float(np.mean(ppo_finals))
    out = {"ppo_final_reward": ref, "ppo_final_reward_per_run": ppo_finals, "runs_ours": len(ours_runs),
           "runs_ppo": len(ppo_runs), "smoothing_window": window}
    for key, col in (("ppo_samples", "samples"), ("ppo_wall_s", "wall_s")):
        vals = [float(c[col][-1]) for c in ppo_runs]
        out[key], out[key + "_per_run"] = float(np.mean(vals)), vals
    per_run = [_crossings(o, ref, out["ppo_samples"], window) for o in ours_runs]
    for key in per_run[0]:
        vals = [r[key] for r in per_run]
        out[key] = None if any(v is None for v in vals) else float(np.mean(vals))
        out[key + "_per_run"] = vals
    return _with_goals(out)


def plot(ours_runs: list[dict], ppo_runs: list[dict], summary: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    window = summary["smoothing_window"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    raw = len(ours_runs) == 1 and len(ppo_runs) == 1  # one run each: the unsmoothed curves too
    for ax, key, label in ((axes[0], "samples", "robot-steps (60 Hz)"), (axes[1], "wall_s", "wall-clock [s]")):
        for runs, color, name in ((ours_runs, "C0", "ours (surrogate gradients)"), (ppo_runs, "C3", "PPO (rsl-rl)")):
            for i, c in enumerate(runs):
                if raw:
                    ax.plot(c[key], c["reward"], color=color, alpha=0.25, lw=0.8)
                ax.plot(c[key], _smooth(c["reward"], window), color=color, lw=1.5 if raw else 1.0,
                        label=name + ("" if len(runs) == 1 else f" ({len(runs)} seeds)") if i == 0 else None)
        ax.axhline(summary["ppo_final_reward"], color="C3", ls="--", lw=1, label="PPO final")
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("reward per step (= - navigation loss)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    from warpswarm.plots import save_figure

    save_figure(fig, path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("--ours", required=True, nargs="+", help="our trainer's metrics.jsonl (one per seed)")
    p.add_argument("--ours-robots", type=int, required=True, help="robots of our run (envs x robots per env)")
    p.add_argument("--ours-steps", type=int, default=80, help="simulation steps per update of our run")
    p.add_argument("--ppo", required=True, nargs="+", help="train/ppo.py's ppo_metrics.jsonl (one per seed)")
    p.add_argument("--window", type=int, default=20, help="moving-average window [updates / iterations]")
    p.add_argument("--out", required=True, help="output stem: writes STEM.json and STEM.png")
    p.add_argument("--title", default="ours vs PPO")
    args = p.parse_args(argv)
    try:
        ours = [ours_curve(_read(f), args.ours_robots, args.ours_steps) for f in args.ours]
        ppo = [ppo_curve(_read(f)) for f in args.ppo]
    except (FileNotFoundError, json.JSONDecodeError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    empty = [f for f, c in zip(args.ours + args.ppo, ours + ppo) if not len(c["reward"])]
    if empty:
        print(f"error: no rewards in {', '.join(empty)}", file=sys.stderr)
        return 2
    summary = compare_runs(ours, ppo, args.window)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot(ours, ppo, summary, out.with_name(out.name + ".png"), args.title)
    one = len(args.ours) == 1 and len(args.ppo) == 1
    summary.update({"ours_metrics": args.ours[0] if one else args.ours,
                    "ppo_metrics": args.ppo[0] if one else args.ppo})
    tmp = out.with_name(out.name + ".json.tmp")
    tmp.write_text(json.dumps(summary, indent=1) + "\n")
    tmp.replace(out.with_name(out.name + ".json"))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
