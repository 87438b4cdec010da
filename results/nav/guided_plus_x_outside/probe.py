# SPDX-License-Identifier: Apache-2.0
"""Session 44's probe, kept with its records: ``benchmarks/fence_crowd.py --guided`` where every robot outside the
fence ring (more than 0.5 m beyond its 5.9 m radius) steers along +x, the finish line's normal, instead of toward its
own goal point; inside, the guide's way round as before.

``python results/nav/guided_plus_x_outside/probe.py --n 96 --seed S --guided --device cpu --json J --plot P``.
"""

import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from warpswarm.baselines import GuidedPolicyDriver  # noqa: E402

OUTSIDE_R = 5.9 + 0.5
_guided = GuidedPolicyDriver.target_velocity


def target_velocity_plus_x_outside(self) -> torch.Tensor:
    """The guide's target velocity inside; outside the ring +x at the same speed."""
    v = _guided(self)
    out = torch.linalg.vector_norm(self.robot.pos[:, :2], dim=-1) > OUTSIDE_R
    speed = torch.linalg.vector_norm(v, dim=-1)
    plus_x = torch.stack([speed, torch.zeros_like(speed)], dim=-1)
    return torch.where(out.unsqueeze(-1), plus_x, v)


if __name__ == "__main__":
    GuidedPolicyDriver.target_velocity = target_velocity_plus_x_outside
    import fence_crowd

    sys.exit(fence_crowd.main(sys.argv[1:]))
