#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Train the PPO baseline (rsl-rl) on the navigation environment:
``python train/ppo.py --scene position_exchange --n 16 --iterations 1500 [--test]``.

Needs the ``ppo`` extra (``pip install -e ".[ppo]"``). Every config field is a flag (``--help``); the run lands in
``runs/<run-name>/`` (``ppo_metrics.jsonl``, ``checkpoints/model_*.pt``).
"""

import sys

from warpswarm.ppo import main
from warpswarm.runs import run_cli

if __name__ == "__main__":
    sys.exit(run_cli(main))
