# SPDX-License-Identifier: Apache-2.0
"""When robots fall in the locomotion evaluation: ``python benchmarks/loco_fall_times.py CKPT
[--condition forward] [--speed 1.0] [--robots 96] [--seconds 20]``.

Runs one condition of :func:`warpswarm.loco_eval.evaluate_policy` (96 robots, 20 s) and prints, besides its RMSE and
falls, the simulated time of every fall event it records and how many robots fell then (a robot reset after a fall
can fall again, so the events may outnumber the falls the evaluation counts).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def fall_times(checkpoint: str, condition: str, speed: float, device: str = "cpu", robots: int = 96,
               seconds: float = 20.0) -> tuple[dict, list]:
    """The evaluation's metrics for one condition and the [(time [s], robots)] fall events."""
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.loco_eval import evaluate_policy

    policy = load_loco_policy(checkpoint)  # CheckpointNotFoundError before anything runs
    metrics = evaluate_policy(policy, conditions=(condition,), speeds=(speed,),
                              device=device, robots=robots, seconds=seconds)
    (events,) = metrics["fall_events"].values()
    return metrics["results"], events


def main(argv: list[str] | None = None) -> int:
    from warpswarm.loco_eval import CONDITIONS
    from warpswarm.runs import CheckpointNotFoundError

    parser = argparse.ArgumentParser(prog="benchmarks/loco_fall_times.py", description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="locomotion checkpoint (or 'default')")
    parser.add_argument("--condition", default="forward", choices=tuple(CONDITIONS))
    parser.add_argument("--speed", type=float, default=1.0, help="commanded speed [m/s]")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--robots", type=int, default=96)
    parser.add_argument("--seconds", type=float, default=20.0, help="evaluation length (more than the 2 s settling)")
    args = parser.parse_args(argv)
    try:
        results, events = fall_times(args.checkpoint, args.condition, args.speed, args.device, args.robots,
                                     args.seconds)
    except (CheckpointNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for key, r in results.items():
        print(f"{key}: rmse {r['tracking_rmse_mps']:.3f} m/s, falls {r['falls']}/{r['robots']}")
    print("fall events (t [s], robots):", ", ".join(f"{t:.2f} s: {n}" for t, n in events) or "none")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
