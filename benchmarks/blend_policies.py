# SPDX-License-Identifier: Apache-2.0
"""Interpolate two policies' weights: ``python benchmarks/blend_policies.py A B --alpha 0.75 --out C.pt
[--kind loco|nav]``.

Writes a checkpoint whose policy is ``(1 - alpha) * A + alpha * B``, parameter by parameter, which every tool that
takes a policy checkpoint reads (``train/loco.py --eval``, ``train/eval.py --loco`` / ``--policy``, ...). This only
makes sense for two policies of one run's lineage (a fine-tune and its start): weights of unrelated runs do not line
up, and their average walks or steers like neither. The script prints how far apart the two are, against the norm
of ``A``, so that can be seen. ``alpha`` may lie outside [0, 1] (extrapolation past either end).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

KINDS = ("loco", "nav")


def blend_state_dicts(a: dict, b: dict, alpha: float) -> dict:
    """``(1 - alpha) * a + alpha * b`` for every floating-point tensor (computed in float64, stored in the tensor's
    own dtype); other tensors (integer buffers) must be equal and are copied from ``a``.

    Raises:
        ValueError: the two hold different parameter names or shapes, or differing non-float buffers.
    """
    import torch

    if set(a) != set(b):
        raise ValueError(f"the policies hold different parameters: only in A {sorted(set(a) - set(b))}, "
                         f"only in B {sorted(set(b) - set(a))}")
    out = {}
    for k, ta in a.items():
        tb = b[k]
        if ta.shape != tb.shape:
            raise ValueError(f"parameter {k!r} has shape {tuple(ta.shape)} in A and {tuple(tb.shape)} in B")
        if ta.is_floating_point():
            out[k] = ((1.0 - alpha) * ta.double() + alpha * tb.double()).to(ta.dtype)
        elif torch.equal(ta, tb):
            out[k] = ta.clone()
        else:
            raise ValueError(f"non-float buffer {k!r} differs between A and B; it cannot be interpolated")
    return out


def distance(a: dict, b: dict) -> tuple[float, float]:
    """(L2 distance between the float parameters of ``a`` and ``b``, L2 norm of ``a``'s)."""
    d2 = n2 = 0.0
    for k, ta in a.items():
        if ta.is_floating_point():
            d2 += float(((ta.double() - b[k].double()) ** 2).sum())
            n2 += float((ta.double() ** 2).sum())
    return math.sqrt(d2), math.sqrt(n2)


def main(argv: list[str] | None = None) -> int:
    from warpswarm.checkpoints import (
        DEFAULT_LOCO_CHECKPOINT,
        DEFAULT_NAV_CHECKPOINT,
        policy_state_dict,
        resolve_checkpoint,
    )
    from warpswarm.policies import LocoPolicy, NavPolicy
    from warpswarm.runs import CheckpointNotFoundError, torch_save_atomic

    parser = argparse.ArgumentParser(prog="benchmarks/blend_policies.py", description=__doc__.splitlines()[0])
    parser.add_argument("a", help="policy checkpoint A (or 'default'): alpha = 0 gives it back")
    parser.add_argument("b", help="policy checkpoint B (or 'default'): alpha = 1 gives it back")
    parser.add_argument("--alpha", type=float, required=True, help="weight of B")
    parser.add_argument("--kind", default="loco", choices=KINDS, help="which policy the checkpoints hold")
    parser.add_argument("--out", required=True, help="checkpoint to write (atomically; not over A or B)")
    args = parser.parse_args(argv)
    if not math.isfinite(args.alpha):
        parser.error(f"--alpha must be finite, got {args.alpha}")
    default = DEFAULT_LOCO_CHECKPOINT if args.kind == "loco" else DEFAULT_NAV_CHECKPOINT
    pa, pb = resolve_checkpoint(args.a, default), resolve_checkpoint(args.b, default)
    out = Path(args.out)
    if out.resolve() in (pa.resolve(), pb.resolve()):
        parser.error("--out must not be one of the inputs")
    try:
        sa, sb = policy_state_dict(pa, args.kind), policy_state_dict(pb, args.kind)
        blended = blend_state_dicts(sa, sb, args.alpha)
    except (CheckpointNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    policy = LocoPolicy() if args.kind == "loco" else NavPolicy()
    try:
        policy.load_state_dict(blended)  # the blend must load where the tools load it
    except RuntimeError as e:
        print(f"error: the checkpoints do not hold a {args.kind} policy of this version: {e}", file=sys.stderr)
        return 2
    d, n = distance(sa, sb)
    print(f"A {pa}\nB {pb}\n|B - A| = {d:.3f} ({100 * d / max(n, 1e-12):.1f} % of |A| = {n:.3f}); alpha {args.alpha}")
    torch_save_atomic({"models": {args.kind: blended}, "step": 0,
                       "blend": {"a": str(pa), "b": str(pb), "alpha": args.alpha}}, out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
