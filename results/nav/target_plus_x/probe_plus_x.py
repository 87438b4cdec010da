# SPDX-License-Identifier: Apache-2.0
"""Session 44's probe, kept with its records: ``benchmarks/fence_crowd.py`` with every robot's target velocity fixed
at +x (the finish line's normal) instead of pointing to its own goal point straight ahead of its spawn.

``python results/nav/target_plus_x/probe_plus_x.py --n 96 --seed S --device cpu --json J --plot P`` (fence_crowd's
arguments). The speed rule is the driver's own: ``min(distance to the goal point, maximum speed)``.
"""

import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from warpswarm.rollout import PolicyDriver  # noqa: E402


def target_velocity_plus_x(self) -> torch.Tensor:
    """[n, 2] target velocity along +x at the robot's speed rule."""
    dist = torch.linalg.vector_norm(self._goal_xy - self.robot.pos[:, :2], dim=-1)
    direction = torch.zeros_like(self._goal_xy)
    direction[:, 0] = 1.0
    return direction * torch.minimum(dist, self.max_speed).unsqueeze(-1)


if __name__ == "__main__":
    PolicyDriver.target_velocity = target_velocity_plus_x
    import fence_crowd

    sys.exit(fence_crowd.main(sys.argv[1:]))
