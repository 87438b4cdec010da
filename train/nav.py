#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Train the swarm's depth navigation policy: ``python train/nav.py --scene maze --n 256 [--resume] [--test]``.

Every config field is a flag (``--help``); ``--scene training`` cycles the paper's training scenes over the
environments. The run lands in ``runs/<run-name>/``.
"""

import sys

from warpswarm.nav_train import main
from warpswarm.runs import run_cli

if __name__ == "__main__":
    sys.exit(run_cli(main))
