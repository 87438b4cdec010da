# SPDX-License-Identifier: Apache-2.0
"""Learning curves of a training run: ``python -m warpswarm.plots runs/NAME --out curve.png [--title ...]``.

Reads ``metrics.jsonl`` (written every optimisation step by both trainers) and draws every ``loss/*`` term and every
``rate/*`` against robot-steps and against wall-clock, smoothed over a moving window. Robot-steps are the step number
times the robots and simulation steps per optimisation step of the run's ``config.json`` when it sits beside the
metrics; without it, the ``perf/robot_steps_per_s`` figure times the wall-clock between logged steps, summed (which
also counts a resumed run's restart and any checkpoint writing as steps).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from warpswarm.runs import METRICS_FILE, read_metrics


def trailing_mean(y: np.ndarray, k: int) -> np.ndarray:
    """Moving average over the last ``k`` values (fewer at the start); ``y`` unchanged when ``k <= 1`` or
    ``len(y) < k``."""
    if k <= 1 or len(y) < k:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    head = c[1:k] / np.arange(1, k)
    return np.concatenate([head, (c[k:] - c[:-k]) / k])


def robot_steps(rows: list[dict], config: dict | None = None) -> np.ndarray:
    """Cumulative robot-steps at each logged row: exact from ``config`` (``envs``, ``robots_per_env`` and
    ``sim_steps_per_opt_step``, as both trainers write it) and each row's ``step``; else estimated from
    ``perf/robot_steps_per_s`` times the wall-clock between rows."""
    keys = ("envs", "robots_per_env", "sim_steps_per_opt_step")
    if config is not None and all(isinstance(config.get(k), int) for k in keys):
        per_step = config["envs"] * config["robots_per_env"] * config["sim_steps_per_opt_step"]
        return np.array([r["step"] for r in rows], dtype=float) * per_step
    t = np.array([r["time"] for r in rows])
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0]))
    rate = np.array([r.get("perf/robot_steps_per_s", 0.0) for r in rows])
    return np.cumsum(rate * dt)


def finish_figure(fig, axes, title: str, path: str | Path) -> Path:
    """Grid every axis in ``axes``, put ``title`` over the figure, lay it out and save it (:func:`save_figure`)."""
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save a matplotlib figure through a temporary file and a rename (never a half-written PNG), close it and
    return the path; the folder is created."""
    import os

    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def learning_curve(run: str | Path, out: str | Path, *, title: str | None = None, window: int = 20) -> Path:
    """Write the learning-curve PNG of a run folder (or a ``metrics.jsonl`` path); returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(run)
    rows = read_metrics(path / METRICS_FILE if path.is_dir() else path)
    if len(rows) < 2:
        raise ValueError(f"{path}: fewer than two logged steps")
    t = np.array([r["time"] for r in rows])
    wall = t - t[0]
    config_file = (path if path.is_dir() else path.parent) / "config.json"
    config = json.loads(config_file.read_text()) if config_file.is_file() else None
    samples = robot_steps(rows, config)
    losses = sorted(k for k in rows[0] if k.startswith("loss/") and k != "loss/total")
    rates = sorted(k for k in rows[0] if k.startswith("rate/") and "nan" not in k)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7))
    for col, (x, xlabel) in enumerate(((samples, "robot-steps"), (wall, "wall-clock [s]"))):
        ax = axes[0, col]
        for k in losses + ["loss/total"]:
            y = np.array([r.get(k, np.nan) for r in rows], dtype=float)
            ax.plot(x, trailing_mean(y, window), label=k[5:], lw=2 if k == "loss/total" else 1)
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("loss (moving mean)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        ax = axes[1, col]
        for k in rates:
            y = np.array([r.get(k, np.nan) for r in rows], dtype=float)
            ax.plot(x, trailing_mean(y, window), label=k[5:])
        ax.set_xlabel(xlabel)
        ax.set_ylabel("share of robots per update (moving mean)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title or str(path))
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m warpswarm.plots", description=__doc__.splitlines()[0])
    parser.add_argument("run", help="run folder (runs/NAME) or a metrics.jsonl file")
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--title", default=None)
    parser.add_argument("--window", type=int, default=20, help="moving-mean window [steps]")
    args = parser.parse_args(argv)
    try:
        print(learning_curve(args.run, args.out, title=args.title, window=args.window))
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
