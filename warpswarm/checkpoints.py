# SPDX-License-Identifier: Apache-2.0
"""Load trained policies from training checkpoints (``runs/<name>/checkpoints/*.pt``)."""

from __future__ import annotations

from pathlib import Path

import torch

from warpswarm.runs import CheckpointNotFoundError

DEFAULT_LOCO_CHECKPOINT = Path(__file__).parent / "assets" / "policies" / "loco_go2.pt"
"""The committed trained locomotion policy (README: how it was trained and how it walks)."""


DEFAULT_NAV_CHECKPOINT = Path(__file__).parent / "assets" / "policies" / "nav_go2.pt"
"""The committed trained navigation policy (README: how it was trained and what it reaches)."""


def resolve_checkpoint(path: str | Path | None, default: Path) -> Path:
    """``None`` or ``"default"`` -> ``default`` (:data:`DEFAULT_LOCO_CHECKPOINT`, :data:`DEFAULT_NAV_CHECKPOINT`);
    anything else as a path."""
    if path is None or str(path) == "default":
        return default
    return Path(path)


def _state_dict(path: str | Path, key: str) -> dict:
    p = Path(path)
    if not p.is_file():
        raise CheckpointNotFoundError(f"no checkpoint at {p}")
    payload = torch.load(p, map_location="cpu", weights_only=True)
    models = payload.get("models", {})
    if key == "loco" and not models and "model" in payload:
        models = {"loco": payload["model"]}  # a run's distilled.pt (train/loco.py --init heuristic)
    if key not in models:
        raise CheckpointNotFoundError(f"checkpoint {p} holds no {key!r} policy (it has {sorted(models)})")
    return models[key]


def load_loco_policy(path: str | Path | None = None):
    """A :class:`warpswarm.policies.LocoPolicy` in eval mode from a locomotion checkpoint (``None`` / ``"default"``:
    the committed one)."""
    from warpswarm.policies import LocoPolicy

    policy = LocoPolicy()
    policy.load_state_dict(_state_dict(resolve_checkpoint(path, DEFAULT_LOCO_CHECKPOINT), "loco"))
    return policy.eval()


def load_nav_policy(path: str | Path | None = None):
    """A :class:`warpswarm.policies.NavPolicy` in eval mode from a navigation checkpoint (``None`` / ``"default"``:
    the committed one)."""
    from warpswarm.policies import NavPolicy

    policy = NavPolicy()
    policy.load_state_dict(_state_dict(resolve_checkpoint(path, DEFAULT_NAV_CHECKPOINT), "nav"))
    return policy.eval()
