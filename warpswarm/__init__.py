# SPDX-License-Identifier: Apache-2.0
"""warpswarm: vision-only decentralized navigation for Unitree Go2 swarms.

Forward rollouts run in Newton (MuJoCo solver); gradients come from differentiable Warp surrogates.
Heavy modules (Newton, torch, pxr) load lazily: ``from warpswarm import SwarmWorld`` imports the world module only
when the name is first used. One canonical import path per symbol is given in :data:`_LAZY`.
"""

import importlib

__version__ = "0.1.0"

_LAZY = {
    "SwarmWorld": "warpswarm.world",
    "SwarmLayout": "warpswarm.world",
    "WorldError": "warpswarm.world",
    "JOINT_NAMES": "warpswarm.world",
    "STANCE_Q": "warpswarm.world",
    "DepthSensor": "warpswarm.sensor",
    "EnvGeometry": "warpswarm.sensor",
    "CameraConfig": "warpswarm.camera",
    "DepthNoiseConfig": "warpswarm.camera",
    "normalize_depth": "warpswarm.camera",
    "NavigationSurrogate": "warpswarm.bridge",
    "LocomotionSurrogate": "warpswarm.bridge",
    "NavPolicy": "warpswarm.policies",
    "LocoPolicy": "warpswarm.policies",
    "TrotGait": "warpswarm.gait",
    "NavTrainConfig": "warpswarm.config",
    "LocoTrainConfig": "warpswarm.config",
    "SimConfig": "warpswarm.config",
    "PolicyDriver": "warpswarm.rollout",
    "Scene": "warpswarm.scenes.schema",
    "load_scene": "warpswarm.scenes.usd",
    "write_scene": "warpswarm.scenes.usd",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'warpswarm' has no attribute {name!r}")
