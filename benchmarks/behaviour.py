# SPDX-License-Identifier: Apache-2.0
"""Behaviour comparison in the cornered passage (paper Results, Fig. behavior_cmp):
``python benchmarks/behaviour.py --methods ours flocking depth_bins single straight --single CKPT``.

``evaluate()`` keeps only the completion curve and the minimum-distance traces, not where the robots went, so this
script runs each method's episode again through :func:`warpswarm.evaluate.evaluate` itself (scene, robot count, seed
and driver exactly as ``benchmarks/experiments.py corner`` builds them) and keeps the
:class:`warpswarm.metrics.EpisodeRecord` that ``evaluate()`` records. It writes

* ``results/corner/trajectories.png``: per method (one column each) the top-down tracks of the three robots with the
  walls, and the minimum robot–robot (brown) and robot–obstacle (red) distance over time with the 1.0 m and 0.4 m
  safety lines;
* ``results/corner/behaviour.json``: per method the outcomes, minimum distances, time below the safety lines, path
  length and path smoothness (:func:`heading_change_rate`), and whether the rerun reproduced the experiment's
  ``3_<method>.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE, ROBOTS, SETTING = "cornered_passage", 3, "3"
METHOD_ORDER = ("straight", "flocking", "depth_bins", "single", "ours")
CONTROLLER_METHODS = ("straight", "flocking", "depth_bins")

SMOOTHNESS_WINDOW = 0.5
"""Sampling interval [s] of the path for the heading-change rate: long enough that the trot's sway (a few cm at
2-3 Hz) does not read as turning, short enough to see the turn at the corner."""

SMOOTHNESS_MIN_STEP = 0.05
"""A sample interval counts only if the robot moved at least this far [m] (0.1 m/s over the window): the heading
of a robot standing still is noise."""

ROBOT_COLOR, OBSTACLE_COLOR = "#8c564b", "#d62728"  # the paper's brown / red


# ---------------------------------------------------------------------------------------------------- metrics
def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def heading_change_rate(t: np.ndarray, pos: np.ndarray, active: np.ndarray | None = None, *,
                        window: float = SMOOTHNESS_WINDOW, min_step: float = SMOOTHNESS_MIN_STEP) -> np.ndarray:
    """Path smoothness: mean absolute change of the direction of travel per second, per robot.

    The path is sampled every ``window`` seconds (a whole number of frames); the direction of travel over a sample
    interval is that of its displacement, kept when the displacement is at least ``min_step`` and the robot is
    active at both ends. The heading changes between consecutive kept intervals (wrapped to (-pi, pi]) are averaged
    in absolute value and divided by the interval. A straight walk gives 0; a circle walked at yaw rate w gives w;
    a zig-zag turning by a at every sample gives a / window.

    Args:
        t: [T] frame times [s], evenly spaced.
        pos: [T, n, 2] base positions [m].
        active: [T, n] bool, frames that count (e.g. before success or turnover); all when None.
        window: sample interval [s].
        min_step: shortest displacement over an interval that has a heading [m].

    Returns:
        [n] float64 [rad/s], NaN for a robot with no two consecutive kept intervals.
    """
    t = np.asarray(t, dtype=np.float64)
    pos = np.asarray(pos, dtype=np.float64)
    T, n = pos.shape[:2]
    active = np.ones((T, n), dtype=bool) if active is None else np.asarray(active, dtype=bool)
    out = np.full(n, np.nan)
    if T < 3:
        return out
    dt = float(np.median(np.diff(t)))
    stride = max(1, int(round(window / dt)))
    idx = np.arange(0, T, stride)
    p, a = pos[idx], active[idx]
    step = p[1:] - p[:-1]
    kept = (np.linalg.norm(step, axis=-1) >= min_step) & a[1:] & a[:-1]
    heading = np.arctan2(step[..., 1], step[..., 0])
    turn = np.abs(_wrap(heading[1:] - heading[:-1]))
    pair = kept[1:] & kept[:-1]
    counted = pair.sum(axis=0)
    has = counted > 0
    out[has] = np.where(pair, turn, 0.0).sum(axis=0)[has] / counted[has] / (stride * dt)
    return out


def path_length(pos: np.ndarray, active: np.ndarray) -> np.ndarray:
    """[n] distance walked [m] over consecutive active frames."""
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)
    return np.where(active[1:] & active[:-1], step, 0.0).sum(axis=0)


def _none_if_nan(x: float) -> float | None:
    return None if x is None or not np.isfinite(x) else round(float(x), 4)


def behaviour_summary(record) -> dict:
    """Outcomes, minimum distances, time below the safety lines, path length and smoothness of one episode.

    Args:
        record: a one-environment :class:`warpswarm.metrics.EpisodeRecord`.

    Returns:
        A JSON-serialisable dict (``None`` for undefined values).
    """
    from warpswarm.metrics import (
        OBSTACLE_SAFETY_DISTANCE,
        ROBOT_SAFETY_DISTANCE,
        event_frames,
        outcome_counts,
        outcomes,
        proximity,
    )

    success, turnover = event_frames(record)
    frames = np.arange(record.n_frames)[:, None]
    active = frames < np.minimum(success, turnover)[None, :]
    prox = proximity(record)
    rr, ro = prox.min_robot_distance, prox.min_obstacle_distance
    dt = float(np.median(np.diff(record.t))) if record.n_frames > 1 else 0.0
    rate = heading_change_rate(record.t, record.pos, active)
    length = path_length(record.pos, active)
    finish = [float(record.t[f]) if f < record.n_frames else None for f in success]
    return {
        "outcomes": outcome_counts(record),
        "robot_outcomes": [str(o) for o in outcomes(record)],
        "success_time_s": finish,
        "duration_s": float(record.t[-1]),
        "min_robot_distance_m": _none_if_nan(np.nanmin(rr)) if np.isfinite(rr).any() else None,
        "min_obstacle_distance_m": _none_if_nan(np.nanmin(ro)) if np.isfinite(ro).any() else None,
        "time_below_robot_safety_s": round(float(np.sum(rr < ROBOT_SAFETY_DISTANCE)) * dt, 3),
        "time_below_obstacle_safety_s": round(float(np.sum(ro < OBSTACLE_SAFETY_DISTANCE)) * dt, 3),
        "robot_collisions": prox.robot_collisions,
        "obstacle_collisions": prox.obstacle_collisions,
        "path_length_m": [round(float(x), 3) for x in length],
        "heading_change_rate_radps": [_none_if_nan(x) for x in rate],
        "heading_change_rate_radps_mean": _none_if_nan(np.nanmean(rate)) if np.isfinite(rate).any() else None,
    }


# ---------------------------------------------------------------------------------------------------- runs
def method_kwargs(method: str, *, policy: str = "default", single: str | None = None) -> dict:
    """The ``evaluate()`` keywords of a method, as ``benchmarks/experiments.py`` passes them."""
    if method in CONTROLLER_METHODS:
        return {"controller": method}
    if method == "ours":
        return {"policy": policy}
    if method == "single":
        if not single:
            raise ValueError("method 'single' needs --single CKPT")
        return {"policy": single}
    raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHOD_ORDER)}")


@contextlib.contextmanager
def _keep_records():
    """Collect every EpisodeRecord that ``warpswarm.evaluate.evaluate`` records while the block runs.

    ``evaluate()`` looks ``record_episode`` up in its module at call time; wrapping it there (and only for this
    block) keeps the run identical to the experiment's, drivers included, instead of rebuilding them here.
    """
    import warpswarm.evaluate as ev

    original, records = ev.record_episode, []

    def recording(*args, **kwargs):
        record = original(*args, **kwargs)
        records.append(record)
        return record

    ev.record_episode = recording
    try:
        yield records
    finally:
        ev.record_episode = original


def run_method(method: str, *, policy: str = "default", single: str | None = None, device: str | None = None):
    """One episode of a method in the cornered passage: (EpisodeRecord, evaluate()'s result)."""
    from warpswarm.evaluate import evaluate

    with _keep_records() as records:
        result = evaluate(SCENE, ROBOTS, seeds=1, device=device, progress=False,
                          **method_kwargs(method, policy=policy, single=single))
    return records[0].env_subset(0), result


def _same_as_experiment(result: dict, folder: Path, method: str) -> bool | None:
    """Whether this run's summary equals the one in ``<folder>/3_<method>.json`` (None when there is none)."""
    path = folder / f"{SETTING}_{method}.json"
    if not path.exists():
        return None
    committed = json.loads(path.read_text())["per_seed"][0]
    fresh = json.loads(json.dumps(result["per_seed"][0]))
    return committed == fresh


# ---------------------------------------------------------------------------------------------------- figure
def _box_corners(boxes: np.ndarray) -> list[np.ndarray]:
    """Footprints [4, 2] of (cx, cy, yaw, half_x, half_y) boxes."""
    out = []
    for cx, cy, yaw, hx, hy in boxes:
        c, s = math.cos(yaw), math.sin(yaw)
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        out.append(local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy]))
    return out


def plot_behaviour(runs: dict, path: str | Path, *, goal_points: np.ndarray | None = None,
                   goal_radius: float = 0.5, snapshot_every: float = 2.0) -> Path:
    """Trajectory panels (top row) and minimum-distance traces (bottom row), one column per method.

    Args:
        runs: method -> one-environment EpisodeRecord, in column order.
        path: output PNG (written to a temporary name, then renamed).
        goal_points: [P, 2] goal points to draw as discs of ``goal_radius`` [m].
        goal_radius: success radius around a goal point [m].
        snapshot_every: a dot on each track every this many seconds [s].

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import patches
    from matplotlib.collections import PolyCollection

    from warpswarm.metrics import OBSTACLE_SAFETY_DISTANCE, ROBOT_SAFETY_DISTANCE, event_frames, proximity

    cols = len(runs)
    fig, axes = plt.subplots(2, cols, figsize=(3.3 * cols, 6.8), squeeze=False,
                             gridspec_kw={"height_ratios": [1.35, 1.0]})
    t_max = max(float(r.t[-1]) for r in runs.values())
    first = next(iter(runs.values()))
    extent = [np.concatenate(_box_corners(first.boxes[0]))] if len(first.boxes[0]) else []
    if goal_points is not None:
        extent.append(np.asarray(goal_points).reshape(-1, 2) + goal_radius)
        extent.append(np.asarray(goal_points).reshape(-1, 2) - goal_radius)
    extent.append(first.pos.reshape(-1, 2))
    lo, hi = np.concatenate(extent).min(axis=0) - 0.4, np.concatenate(extent).max(axis=0) + 0.4
    for c, (method, record) in enumerate(runs.items()):
        top, bottom = axes[0, c], axes[1, c]
        top.add_collection(PolyCollection(_box_corners(record.boxes[0]), facecolor="0.3", edgecolor="0.1", lw=0.4))
        if goal_points is not None:
            for g in goal_points:
                top.add_patch(patches.Circle(g, goal_radius, facecolor="tab:green", alpha=0.15, edgecolor="tab:green"))
        success, turnover = event_frames(record)
        every = max(1, int(round(snapshot_every / float(np.median(np.diff(record.t))))))
        for k in range(record.n_robots):
            end = min(int(success[k]), int(turnover[k]), record.n_frames - 1) + 1
            xy = record.pos[:end, k]
            color = f"C{k}"
            top.plot(xy[:, 0], xy[:, 1], "-", color=color, lw=1.2, label=f"robot {k}")
            top.plot(xy[::every, 0], xy[::every, 1], "o", color=color, ms=2.5)
            top.plot(*xy[0], "s", color=color, ms=4)
            marker = "*" if success[k] < record.n_frames else "x" if turnover[k] < record.n_frames else "o"
            top.plot(*xy[-1], marker, color=color, mec="k", mew=0.5, ms=8 if marker == "*" else 6)
        top.set_aspect("equal")
        top.set_xlim(lo[0], hi[0])
        top.set_ylim(lo[1], hi[1])
        top.set_title(method, fontsize=10)
        top.tick_params(labelsize=7)
        top.grid(alpha=0.25, lw=0.4)

        prox = proximity(record)
        bottom.plot(record.t, prox.min_robot_distance, color=ROBOT_COLOR, lw=1.2, label="nearest robot")
        bottom.plot(record.t, prox.min_obstacle_distance, color=OBSTACLE_COLOR, lw=1.2, label="nearest obstacle")
        bottom.axhline(ROBOT_SAFETY_DISTANCE, color=ROBOT_COLOR, ls="--", lw=0.9)
        bottom.axhline(OBSTACLE_SAFETY_DISTANCE, color=OBSTACLE_COLOR, ls="--", lw=0.9)
        bottom.set_xlim(0.0, t_max)
        bottom.set_ylim(-0.05, 3.0)
        bottom.set_xlabel("time [s]", fontsize=8)
        bottom.tick_params(labelsize=7)
        bottom.grid(alpha=0.25, lw=0.4)
        if c == 0:
            top.set_ylabel("y [m]", fontsize=8)
            top.legend(fontsize=6, loc="upper left")
            bottom.set_ylabel("min distance [m]", fontsize=8)
            bottom.legend(fontsize=6, loc="upper right")
    fig.suptitle(f"{SCENE}, {ROBOTS} robots: tracks (square start, dot every {snapshot_every:g} s, star success, "
                 f"x turnover) and minimum distances (dashed: {ROBOT_SAFETY_DISTANCE} m robot, "
                 f"{OBSTACLE_SAFETY_DISTANCE} m obstacle)", fontsize=8.5)
    fig.tight_layout()
    from warpswarm.plots import save_figure

    return save_figure(fig, path, dpi=120)


# ---------------------------------------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/behaviour.py", description=__doc__.splitlines()[0],
                                     allow_abbrev=False)
    parser.add_argument("--methods", nargs="+", default=list(METHOD_ORDER), choices=METHOD_ORDER)
    parser.add_argument("--policy", default="default", help="navigation checkpoint of 'ours'")
    parser.add_argument("--single", default=None, help="navigation checkpoint of the single-agent baseline")
    parser.add_argument("--device", default=None)
    parser.add_argument("--out", default=str(ROOT / "results" / "corner"))
    args = parser.parse_args(argv)
    if "single" in args.methods and not args.single:
        print("error: method 'single' needs --single CKPT", file=sys.stderr)
        return 2

    import warp as wp

    wp.config.quiet = True
    from warpswarm.evaluate import EvalError, write_json_atomic
    from warpswarm.scenes import find_scene, load_scene

    folder = Path(args.out)
    methods = [m for m in METHOD_ORDER if m in args.methods]
    runs, report = {}, {}
    for method in methods:
        try:
            record, result = run_method(method, policy=args.policy, single=args.single, device=args.device)
        except EvalError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        runs[method] = record
        summary = behaviour_summary(record)
        summary["method"] = result["config"]["method"]
        summary["matches_experiment_json"] = _same_as_experiment(result, folder, method)
        report[method] = summary
        print(f"{method}: {summary['outcomes']}, min robot {summary['min_robot_distance_m']} m, min obstacle "
              f"{summary['min_obstacle_distance_m']} m, heading change {summary['heading_change_rate_radps_mean']} "
              f"rad/s, same as experiment: {summary['matches_experiment_json']}", flush=True)
    scene = load_scene(find_scene(SCENE))
    goal_points = np.concatenate([g.area.array for g in scene.goals])
    png = plot_behaviour(runs, folder / "trajectories.png", goal_points=goal_points,
                         goal_radius=float(scene.goals[0].area.radius))
    config = {"scene": SCENE, "robots": ROBOTS, "seed": 0, "device": result["config"]["device"],
              "card": result["config"]["card"], "date": result["config"]["date"],
              "smoothness": f"mean |change of direction of travel| per second, path sampled every "
                            f"{SMOOTHNESS_WINDOW} s, intervals shorter than {SMOOTHNESS_MIN_STEP} m skipped, "
                            "frames before success or turnover only",
              "distances": "swarm minimum over robots not yet succeeded (warpswarm.metrics.proximity): robot centre "
                           "to centre, robot centre to wall surface"}
    write_json_atomic({"config": config, "methods": report}, folder / "behaviour.json")
    print(f"wrote {png} and {folder / 'behaviour.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
