# SPDX-License-Identifier: Apache-2.0
"""Load trained policies from training checkpoints (``runs/<name>/checkpoints/*.pt``); the simulation state as
tensors for training checkpoints and evaluation snapshots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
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


def policy_state_dict(path: str | Path, key: str) -> dict:
    """The ``key`` (``"loco"`` or ``"nav"``) policy's weights from a checkpoint, on the CPU; a run's ``distilled.pt``
    counts as a locomotion checkpoint. Raises :class:`CheckpointNotFoundError` when the file or the policy is
    missing."""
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
    policy.load_state_dict(policy_state_dict(resolve_checkpoint(path, DEFAULT_LOCO_CHECKPOINT), "loco"))
    return policy.eval()


def load_nav_policy(path: str | Path | None = None):
    """A :class:`warpswarm.policies.NavPolicy` in eval mode from a navigation checkpoint (``None`` / ``"default"``:
    the committed one)."""
    from warpswarm.policies import NavPolicy

    policy = NavPolicy()
    policy.load_state_dict(policy_state_dict(resolve_checkpoint(path, DEFAULT_NAV_CHECKPOINT), "nav"))
    return policy.eval()


# simulation snapshots (locomotion training checkpoints, evaluation episode snapshots)

def _episode_to_dict(ep) -> dict | None:
    if ep is None:
        return None
    import dataclasses

    return {f.name: torch.from_numpy(np.array(getattr(ep, f.name))) for f in dataclasses.fields(ep)}


def _episode_from_dict(d: dict | None):
    if d is None:
        return None
    from warpswarm.scenes.schema import Episode

    return Episode(**{k: v.numpy() for k, v in d.items()})


def world_state_to_tensors(world) -> dict:
    """:meth:`SwarmWorld.sim_state` with numpy arrays as tensors (checkpoints load with ``weights_only``)."""
    raw = world.sim_state()
    out = {k: torch.from_numpy(np.array(v)) for k, v in raw.items() if isinstance(v, np.ndarray)}
    out["episodes"] = [_episode_to_dict(ep) for ep in raw["episodes"]]
    out["rng"] = raw["rng"]
    out["sim_time"] = raw["sim_time"]
    if "mj" in raw:
        out["mj"] = {k: (torch.from_numpy(np.array(v)) if isinstance(v, np.ndarray) else v)
                     for k, v in raw["mj"].items()}
    return out


def world_state_from_tensors(world, saved: dict) -> None:
    """Restore :func:`world_state_to_tensors` output into an identically built world."""
    raw = {k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in saved.items()
           if k not in ("episodes", "mj")}
    raw["episodes"] = [_episode_from_dict(d) for d in saved["episodes"]]
    if "mj" in saved:
        raw["mj"] = {k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in saved["mj"].items()}
    world.load_sim_state(raw)
