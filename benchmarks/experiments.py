# SPDX-License-Identifier: Apache-2.0
"""The paper's evaluation experiments as one script: ``python benchmarks/experiments.py EXPERIMENT [--methods ...]``.

Each (experiment, setting, method) runs ``warpswarm.evaluate.evaluate`` once and writes
``results/<experiment>/<setting>_<method>.json`` and ``.png``; then ``results/<experiment>/table.md`` is rebuilt
from every JSON in that folder (so partial runs add up). Experiments (paper, Results):

* ``fence``: circular fence, 24 / 48 / 72 / 96 robots, 36 s;
* ``maze``: maze, 128 / 256 / 384 / 512 robots, 300 s;
* ``gap``: five robots in line through a gap of 1.0 -> 0.5 m;
* ``speed``: circular fence, 24 robots, commanded (maximum) speed 0.75 -> 1.5 m/s;
* ``corner``: three robots through the cornered passage, 30 s (behaviour comparison; trajectories and smoothness:
  ``benchmarks/behaviour.py``).

Methods: ``ours`` (the committed navigation policy, or ``--policy CKPT``), ``straight``, ``flocking``,
``depth_bins``, and ``single`` (``--single CKPT``: a policy trained with one robot per environment). All drive the
committed locomotion policy. ``--settings`` picks a subset (e.g. ``--settings 24 48``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

EXPERIMENTS = {
    "fence": [("24", "circular_fence", 24, None), ("48", "circular_fence", 48, None),
              ("72", "circular_fence", 72, None), ("96", "circular_fence", 96, None)],
    "maze": [(str(n), "maze", n, None) for n in (128, 256, 384, 512)],
    "gap": [(f"{w:.1f}", f"gap_{w:.1f}", 5, None) for w in (1.0, 0.9, 0.8, 0.7, 0.6, 0.5)],
    "speed": [(f"{v:.2f}", "circular_fence", 24, v) for v in (0.75, 1.0, 1.25, 1.5)],
    "corner": [("3", "cornered_passage", 3, None)],
}
CONTROLLER_METHODS = ("straight", "flocking", "depth_bins")
METHODS = ("ours", "single", "ppo") + CONTROLLER_METHODS
COLUMNS = [("outcomes", "success / timeout / turnover"), ("time_to_50_s_mean", "t50 [s]"),
           ("time_to_100_s_mean", "t100 [s]"), ("robot_collisions_mean", "robot contacts"),
           ("min_robot_distance_m_mean", "min robot dist [m]"),
           ("min_obstacle_distance_m_mean", "min obstacle dist [m]"),
           ("mean_speed_mps_mean", "mean speed [m/s]"), ("right_pass_share_mean", "right passes")]


def _fmt(key: str, value) -> str:
    if value is None:
        return "—"
    if key == "outcomes":
        return f"{value['success']} / {value['timeout']} / {value['turnover']}"
    if isinstance(value, float):
        return f"{value:.2f}"
    return str(value)


def write_table(folder: Path) -> Path:
    """``table.md`` of every result JSON in ``folder`` (rows: setting, method)."""
    rows = []
    for path in sorted(folder.glob("*.json")):
        d = json.loads(path.read_text())
        if "aggregate" not in d:  # not an evaluation result (e.g. corner/behaviour.json of benchmarks/behaviour.py)
            continue
        setting, method = path.stem.split("_", 1)
        rows.append((setting, method, d))
    lines = ["| setting | method | robots | " + " | ".join(c[1] for c in COLUMNS) + " |",
             "| --- | --- | --- | " + " | ".join("---" for _ in COLUMNS) + " |"]
    for setting, method, d in sorted(rows, key=lambda r: (float(r[0]), r[1])):
        a = d["aggregate"]
        cells = [_fmt(k, a.get(k)) for k, _ in COLUMNS]
        lines.append(f"| {setting} | {method} | {int(a['robots_mean'])} | " + " | ".join(cells) + " |")
    out = folder / "table.md"
    out.write_text("\n".join(lines) + "\n")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/experiments.py", description=__doc__.splitlines()[0])
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS))
    parser.add_argument("--methods", nargs="+", default=["ours", "straight"])
    parser.add_argument("--settings", nargs="+", default=None)
    parser.add_argument("--policy", default="default", help="navigation checkpoint of 'ours'")
    parser.add_argument("--single", default=None, help="navigation checkpoint of the single-agent baseline")
    parser.add_argument("--ppo", default=None, help="rsl-rl checkpoint of the PPO baseline (train/ppo.py)")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--device", default=None)
    parser.add_argument("--out", default=str(ROOT / "results"))
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (one line per finished run)")
    parser.add_argument("--snapshot-every", type=float, default=300.0,
                        help="seconds between snapshots of the running episode (OUT/EXPERIMENT/SETTING_METHOD"
                             ".snapshot.pt; a rerun of the same command continues from it); 0: none")
    args = parser.parse_args(argv)

    # every choice is checked before the first run, so a typo late in the list costs no hours of simulation
    settings = [row for row in EXPERIMENTS[args.experiment] if not args.settings or row[0] in args.settings]
    unknown = sorted(set(args.settings or ()) - {row[0] for row in EXPERIMENTS[args.experiment]})
    if unknown:
        choices = ", ".join(row[0] for row in EXPERIMENTS[args.experiment])
        print(f"error: {args.experiment} has no setting {', '.join(unknown)}; choose from {choices}", file=sys.stderr)
        return 2
    for method in args.methods:
        if method not in METHODS:
            print(f"error: unknown method {method!r}; choose from {', '.join(METHODS)}", file=sys.stderr)
            return 2
    for method, flag in (("single", args.single), ("ppo", args.ppo)):
        if method in args.methods and not flag:
            print(f"error: method {method!r} needs --{method} CKPT", file=sys.stderr)
            return 2

    import warp as wp

    wp.config.quiet = True
    from warpswarm.evaluate import EvalError, evaluate, plot_evaluation

    # the checkpoints too: a missing one fails here, before any run, not after the runs ahead of it
    try:
        from warpswarm.checkpoints import load_nav_policy
        from warpswarm.runs import CheckpointNotFoundError

        for method, ckpt in (("ours", args.policy), ("single", args.single)):
            if method in args.methods:
                load_nav_policy(ckpt)
        if "ppo" in args.methods:
            from warpswarm.ppo import load_ppo_actor

            load_ppo_actor(args.ppo)
    except (CheckpointNotFoundError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    folder = Path(args.out) / args.experiment
    folder.mkdir(parents=True, exist_ok=True)
    runs = [(row, method) for row in settings for method in args.methods]
    for i, ((setting, scene, n, speed), method) in enumerate(runs):
        kw: dict = {"controller": method} if method in CONTROLLER_METHODS else {}
        if method == "ours":
            kw["policy"] = args.policy
        elif method == "single":
            kw["policy"] = args.single
        elif method == "ppo":
            kw["ppo"] = args.ppo
        if not args.no_progress:
            print(f"[{i + 1}/{len(runs)}] {args.experiment} {setting} {method}: {scene}, {n} robots", file=sys.stderr,
                  flush=True)
        stem = f"{setting}_{method}"  # settings like "0.5" hold a dot: build the names, not with_suffix
        snapshot = folder / f"{stem}.snapshot.pt" if args.snapshot_every > 0 else None
        try:
            result = evaluate(scene, n, seeds=args.seeds, device=args.device, progress=not args.no_progress,
                              max_speed=speed, snapshot=snapshot, snapshot_every_s=args.snapshot_every, **kw)
        except EvalError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        tmp = folder / f"{stem}.json.tmp"
        tmp.write_text(json.dumps({k: v for k, v in result.items() if k != "traces"}, indent=1) + "\n")
        tmp.replace(folder / f"{stem}.json")
        plot_evaluation(result, folder / f"{stem}.png")
        if snapshot is not None:
            snapshot.unlink(missing_ok=True)
        a = result["aggregate"]
        print(f"{args.experiment} {setting} {method}: {a['outcomes']} ({result['config']['wall_s']:.0f} s)",
              flush=True)
    print(write_table(folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
