# SPDX-License-Identifier: Apache-2.0
"""Is a navigation network alive? ``python benchmarks/nav_saturation.py CKPT [CKPT ...] [--json OUT]``

For each navigation checkpoint (``default``, a policy file or a run's ``checkpoints/step_*.pt``), feeds the same
seeded batch of random depth images and observations through it for ten recurrent steps and prints:

- ``depth_features``: the mean magnitude of the depth branch's 192 features (what enters the GRU beside the
  observation branch's; a freshly initialised network gives ~0.04);
- ``gru_saturated``: the share of GRU state entries at |h| > 0.99, where tanh and the gates pass no gradient;
- ``output_spread``: the standard deviation of the four raw outputs over the batch, averaged: 0 means the policy
  answers the same whatever it sees.

A network whose GRU is saturated and whose output does not spread commands one constant velocity (the standstill
of docs/navigation.md, session 33).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SAMPLES = 64
STEPS = 10


def probe(policy, *, samples: int = SAMPLES, steps: int = STEPS, seed: int = 0) -> dict:
    """The three figures of the module doc for one :class:`warpswarm.policies.NavPolicy`."""
    import torch

    from warpswarm.camera import NORMALIZE_FAR, NORMALIZE_NEAR, normalize_depth

    gen = torch.Generator().manual_seed(seed)
    depth_m = NORMALIZE_NEAR + (NORMALIZE_FAR - NORMALIZE_NEAR) * torch.rand(samples, 1, 12, 16, generator=gen)
    depth = torch.from_numpy(normalize_depth(depth_m.numpy()))
    obs = torch.randn(samples, policy.obs_proj.in_features, generator=gen)
    policy = policy.eval()
    with torch.no_grad():
        features = policy.stem(depth)
        h = policy.init_hidden(samples)
        for _ in range(steps):
            out, h = policy(depth, obs, h)
    return {"depth_features": round(float(features.abs().mean()), 4),
            "gru_saturated": round(float((h.abs() > 0.99).float().mean()), 4),
            "output_spread": round(float(out.std(0).mean()), 5)}


def main(argv: list[str] | None = None) -> int:
    from warpswarm.checkpoints import load_nav_policy
    from warpswarm.runs import CheckpointNotFoundError

    p = argparse.ArgumentParser(prog="benchmarks/nav_saturation.py", description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+", help="navigation checkpoints ('default' for the committed policy)")
    p.add_argument("--json", help="write {checkpoint: figures} here")
    a = p.parse_args(argv)
    results = {}
    for ckpt in a.checkpoints:
        try:
            policy = load_nav_policy(ckpt)
        except (CheckpointNotFoundError, FileNotFoundError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        results[ckpt] = probe(policy)
        step = re.search(r"step_0*(\d+)\.pt$", ckpt)
        label = f"{ckpt}" + (f" (update {step.group(1)})" if step else "")
        r = results[ckpt]
        print(f"{label}: depth features {r['depth_features']:.3g}, GRU saturated {r['gru_saturated']:.0%}, "
              f"output spread {r['output_spread']:.3g}")
    if a.json:
        from warpswarm.evaluate import write_json_atomic

        write_json_atomic(results, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
