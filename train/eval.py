#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Evaluate a navigation policy or a baseline controller on a scene:
``python train/eval.py --scene circular_fence --n 24 --policy CKPT --json out.json --plot out.png``
(``--controller flocking|depth_bins|straight|queue`` or a map-aware ``geodesic*`` reference instead of ``--policy``;
``--help`` lists every flag).
"""

import sys

from warpswarm.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
