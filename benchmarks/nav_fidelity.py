# SPDX-License-Identifier: Apache-2.0
"""Fidelity of navigation-training simulation settings: how many robots the simulation turns over.

``python benchmarks/nav_fidelity.py --settings s2:cg:10:5 s2:cg:20:10 s4:cg:10:5 [--engine mujoco_warp]
[--device cpu] [--envs 1] [--n 24] [--updates 60] [--seed 0] --json OUT.jsonl``

Each setting (``sK:SOLVER:ITER:LS``: K physics substeps per 60 Hz frame, MuJoCo's constraint solver ``cg`` or
``newton`` capped at ITER iterations and LS line-search iterations; ``-`` for either cap keeps MuJoCo's default) is a
short run of ``train/nav.py`` on the radial fence exit with the committed navigation policy held still (its
weights, learning rate 1e-6), so every setting walks the same policy through the same scene: the robots turned
over per 1.33 s window are what the cheaper physics step costs in fidelity, beside the median seconds per update.
One JSON line per setting is appended to OUT as it finishes (with the engine, device and card); a setting
already in OUT is not run again, so a cut command resumes. MuJoCo-Warp also runs on Warp's CPU (slowly), which is
how the settings can be compared without a GPU.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def parse_setting(text: str) -> dict:
    """``s2:cg:20:10`` -> {"substeps": 2, "solver": "cg", "iterations": 20, "ls_iterations": 10}."""
    parts = text.split(":")
    if len(parts) != 4 or not parts[0].startswith("s") or not parts[0][1:].isdigit() or parts[1] not in ("cg", "newton"):
        raise ValueError(f"setting {text!r}: expected sK:cg|newton:ITER:LS, e.g. s2:cg:20:10")
    caps = []
    for p in parts[2:]:
        if p != "-" and not (p.isdigit() and int(p) > 0):
            raise ValueError(f"setting {text!r}: iteration caps are positive integers or -")
        caps.append(None if p == "-" else int(p))
    return {"substeps": int(parts[0][1:]), "solver": parts[1], "iterations": caps[0], "ls_iterations": caps[1]}


def summarise(metrics_path: Path, robots: int) -> dict:
    """Turnover, success and timeout shares per window, buffer peak and median update time of one run."""
    from warpswarm.runs import read_metrics

    rows = read_metrics(metrics_path)
    if not rows:
        raise RuntimeError(f"{metrics_path}: no update was logged")
    times = [b["time"] - a["time"] for a, b in zip(rows, rows[1:])]
    mean = lambda key: sum(r[key] for r in rows) / len(rows)  # noqa: E731
    peaks = [r.get("sim/constraint_rows_peak_share") for r in rows]
    return {
        "updates": len(rows),
        "turnover_per_window_mean": mean("rate/turnover"),
        "robots_turned_over": round(sum(r["rate/turnover"] for r in rows) * robots),
        "success_per_window_mean": mean("rate/success"),
        "timeout_per_window_mean": mean("rate/timeout"),
        "constraint_rows_peak_share_max": max((p for p in peaks if p is not None), default=None),
        "nan_skipped_updates": rows[-1].get("nan/skipped_updates"),
        "s_per_update_median": statistics.median(times) if times else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/nav_fidelity.py", description=__doc__.splitlines()[0])
    parser.add_argument("--settings", nargs="+", required=True, help="sK:SOLVER:ITER:LS, e.g. s2:cg:20:10")
    parser.add_argument("--engine", default="mujoco_warp", choices=("mujoco_warp", "mujoco_cpu"))
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--scene", default="fence_exit_radial")
    parser.add_argument("--envs", type=int, default=1)
    parser.add_argument("--n", type=int, default=24, help="robots per environment")
    parser.add_argument("--updates", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs-root", default=None, help="keep the runs here (default: a temporary folder)")
    parser.add_argument("--json", required=True, help="JSON lines, one per setting (appended)")
    args = parser.parse_args(argv)
    try:
        settings = [(s, parse_setting(s)) for s in args.settings]
    except ValueError as e:
        parser.error(str(e))
    if args.updates < 2:
        parser.error("--updates must be >= 2 (the median update time needs two)")

    from warpswarm import nav_train
    from warpswarm.bench import device_name
    from warpswarm.runs import METRICS_FILE, read_metrics

    out = Path(args.json)
    done = {(r["setting"], r["engine"], r["envs"], r["robots_per_env"], r["seed"], r["updates_asked"])
            for r in (read_metrics(out) if out.exists() else [])}
    with tempfile.TemporaryDirectory() if args.runs_root is None else contextlib.nullcontext(args.runs_root) as tmp:
        root = Path(tmp)
        for text, s in settings:
            key = (text, args.engine, args.envs, args.n, args.seed, args.updates)
            if key in done:
                print(f"{text}: already in {out}")
                continue
            run = f"fidelity_{text.replace(':', '_').replace('-', 'd')}_seed{args.seed}"
            cli = ["--run-name", run, "--runs-root", str(root), "--force", "--scene", args.scene,
                   "--envs", str(args.envs), "--n", str(args.n), "--seed", str(args.seed),
                   "--sim.device", args.device, "--sim.solver", args.engine,
                   "--sim.substeps", str(s["substeps"]), "--sim.constraint-solver", s["solver"],
                   "--init-checkpoint", "default", "--lr", "1e-6", "--lr-min", "1e-7",
                   "--opt-steps", str(args.updates), "--checkpoint-every", str(args.updates)]
            for flag, value in (("--sim.iterations", s["iterations"]), ("--sim.ls-iterations", s["ls_iterations"])):
                if value is not None:
                    cli += [flag, str(value)]
            start = time.perf_counter()
            rc = nav_train.main(cli)
            if rc:
                print(f"error: {text}: train/nav.py exited with {rc}", file=sys.stderr)
                return rc
            row = {"setting": text, **s, "engine": args.engine, "device": args.device,
                   "card": device_name(args.device), "scene": args.scene, "envs": args.envs,
                   "robots_per_env": args.n, "seed": args.seed, "updates_asked": args.updates,
                   "wall_s": time.perf_counter() - start,
                   **summarise(root / run / METRICS_FILE, args.envs * args.n),
                   "command": "python benchmarks/nav_fidelity.py " + " ".join(argv if argv is not None else sys.argv[1:])}
            with out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(f"{text}: {row['robots_turned_over']} robots turned over in {row['updates']} windows "
                  f"({100 * row['turnover_per_window_mean']:.2f} % per window), "
                  f"{row['s_per_update_median']:.2f} s per update")
    return 0


if __name__ == "__main__":
    sys.exit(main())
