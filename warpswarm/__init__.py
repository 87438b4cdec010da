# SPDX-License-Identifier: Apache-2.0
"""warpswarm: vision-only decentralized navigation for Unitree Go2 swarms.

Forward rollouts run in Newton (MuJoCo solver); gradients come from differentiable Warp surrogates.
Heavy modules (Newton, torch, pxr) are imported lazily by the submodules that need them.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
