# SPDX-License-Identifier: Apache-2.0
"""Sweep settings of the trot controller (the locomotion teacher) around ``default_controller``.

Each variant walks 16 robots for 8 s (2 s settling) at 1.0 and 1.5 m/s forward, sideways and turning through
``warpswarm.loco_eval.evaluate_policy`` and prints tracking RMSE [m/s] and falls per condition::

    python benchmarks/teacher_sweep.py                       # every variant below
    python benchmarks/teacher_sweep.py stance_lead=0.05 stance_lead=0.04,anchor=0.35
"""

from __future__ import annotations

import json
import sys

VARIANTS = ["", "stance_lead=0.08", "stance_lead=0.06", "stance_lead=0.05", "stance_lead=0.045", "stance_lead=0.04",
            "stance_lead=0.02", "stance_lead=0.04,anchor=0.35", "stance_lead=0.04,gain=0.21",
            "stance_lead=0.03,anchor=0.3"]


def main(argv=None) -> int:
    import torch

    from warpswarm.loco_distill import default_controller
    from warpswarm.loco_eval import evaluate_policy

    for spec in (argv if argv else VARIANTS):
        ctl = default_controller(torch.device("cpu"))
        for item in filter(None, spec.split(",")):
            key, value = item.split("=")
            if not hasattr(ctl, key):
                print(f"unknown controller setting {key!r}", file=sys.stderr)
                return 2
            setattr(ctl, key, float(value))
        m = evaluate_policy(ctl, robots=16, seconds=8, device="cpu", speeds=(1.0, 1.5),
                            conditions=("forward", "sideways", "turning"))
        out = {k: [round(v["tracking_rmse_mps"], 3), v["falls"]] for k, v in m["results"].items()}
        print(json.dumps({"variant": spec or "default", "rmse_falls": out}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
