# SPDX-License-Identifier: Apache-2.0
"""Sweep settings of the trot controller (the locomotion teacher) around ``default_controller``.

Each variant walks 16 robots for 8 s (2 s settling) at 1.0 and 1.5 m/s forward, sideways and turning through
``warpswarm.loco_eval.evaluate_policy`` and prints tracking RMSE [m/s] and falls per condition::

    python benchmarks/teacher_sweep.py                       # every variant below
    python benchmarks/teacher_sweep.py stance_lead=0.05 stance_lead=0.04,anchor=0.35
    python benchmarks/teacher_sweep.py default yaw_gain=6 --speeds 1.0 --conditions forward   # variants first

Besides the RMSE and falls, each condition's bias, sway and yaw-rate RMSE (``warpswarm.loco_eval``) are printed:
the sway within the gait cycle is what a teacher hands down to the distilled policy.
"""

from __future__ import annotations

import json
import sys

VARIANTS = ["", "stance_lead=0.08", "stance_lead=0.06", "stance_lead=0.05", "stance_lead=0.045", "stance_lead=0.04",
            "stance_lead=0.02", "stance_lead=0.04,anchor=0.35", "stance_lead=0.04,gain=0.21",
            "stance_lead=0.03,anchor=0.3"]


def main(argv=None) -> int:
    import argparse

    import torch

    from warpswarm.loco_distill import default_controller
    from warpswarm.loco_eval import evaluate_policy
    from warpswarm.metrics import _finite_or_none

    parser = argparse.ArgumentParser(prog="benchmarks/teacher_sweep.py", description=__doc__.splitlines()[0])
    parser.add_argument("variants", nargs="*", help="KEY=VALUE[,KEY=VALUE] settings of the trot controller")
    parser.add_argument("--speeds", nargs="+", type=float, default=[1.0, 1.5])
    parser.add_argument("--conditions", nargs="+", default=["forward", "sideways", "turning"],
                        choices=["forward", "sideways", "turning"])
    parser.add_argument("--robots", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=8.0)
    args = parser.parse_args(argv)
    for spec in (args.variants or VARIANTS):
        ctl = default_controller(torch.device("cpu"))
        for item in filter(None, spec.split(",")):
            if item == "default":
                continue
            key, eq, value = item.partition("=")
            if not hasattr(ctl, key):
                print(f"unknown controller setting {key!r}", file=sys.stderr)
                return 2
            try:
                if not eq:
                    raise ValueError
                setattr(ctl, key, float(value))
            except ValueError:
                print(f"setting {key!r} needs a number, got {value!r}", file=sys.stderr)
                return 2
        m = evaluate_policy(ctl, robots=args.robots, seconds=args.seconds, device="cpu", speeds=tuple(args.speeds),
                            conditions=tuple(args.conditions))
        r3 = (lambda v: None if (x := _finite_or_none(v)) is None else round(x, 3))  # NaN (all fell): null
        out = {k: [r3(v["tracking_rmse_mps"]), v["falls"]] for k, v in m["results"].items()}
        detail = {k: {"bias": r3(v["tracking_bias_mps"]), "sway": r3(v["tracking_sway_mps"]),
                      "yaw_rate": r3(v["yaw_rate_rmse_radps"])} for k, v in m["results"].items()}
        print(json.dumps({"variant": spec or "default", "rmse_falls": out, "detail": detail}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
