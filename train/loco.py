#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Train the Go2 trot policy: ``python train/loco.py [--opt-steps N] [--resume] [--test] [--eval CKPT]``.

Every config field is a flag (``--help``); the run lands in ``runs/<run-name>/``.
"""

import sys

from warpswarm.loco_train import main
from warpswarm.runs import run_cli

if __name__ == "__main__":
    sys.exit(run_cli(main))
