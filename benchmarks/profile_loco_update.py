# SPDX-License-Identifier: Apache-2.0
"""Where one locomotion update's time goes: ``python benchmarks/profile_loco_update.py [--device cuda:0] [--n 96]``.

Times ``LocoTrainer.train_step`` and, inside it, the window rollout (split into the simulation steps, the
observations and the rest of the per-frame work) and the end-of-window resets; what remains is the surrogate
forward and backward, the losses and the optimiser step. Each timed section is bracketed by a device
synchronisation, so the total is a little above an unprofiled update; the shares are what this is for. Prints a
table and, with ``--json``, writes the numbers with the device name.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _sync(device: str):
    import torch
    import warp as wp

    if device.startswith("cuda"):
        def sync():
            torch.cuda.synchronize()
            wp.synchronize_device(device)
        return sync
    return lambda: None


def _wrap(obj, name: str, acc: dict, counts: dict, sync) -> None:
    inner = getattr(obj, name)

    def timed(*args, **kwargs):
        sync()
        t = time.perf_counter()
        out = inner(*args, **kwargs)
        sync()
        acc[name] += time.perf_counter() - t
        counts[name] += 1
        return out

    setattr(obj, name, timed)


def profile(robots: int, envs: int, device: str, updates: int, warmup: int, constraint_solver: str = "auto",
            substeps: int = 4) -> dict:
    """Run ``warmup`` untimed and ``updates`` timed locomotion updates; returns seconds per update by section."""
    from warpswarm.bench import device_name
    from warpswarm.config import LocoTrainConfig, SimConfig
    from warpswarm.loco_train import LocoTrainer

    if device == "cpu":
        import torch

        torch.set_num_threads(1)  # as train/loco.py on the CPU
    cfg = LocoTrainConfig(envs=envs, robots_per_env=robots, opt_steps=warmup + updates,
                          sim=SimConfig(device=device, constraint_solver=constraint_solver, substeps=substeps))
    trainer = LocoTrainer(cfg, device)
    for _ in range(warmup):
        trainer.train_step()
    sync = _sync(device)
    acc: dict[str, float] = collections.defaultdict(float)
    counts: dict[str, int] = collections.defaultdict(int)
    for name in ("train_step", "rollout", "sim_step", "observation", "end_window"):
        _wrap(trainer, name, acc, counts, sync)
    for _ in range(updates):
        trainer.train_step()
    per = {k: v / updates for k, v in acc.items()}
    sections = {
        "simulation (sim_step)": per["sim_step"],
        "observations": per["observation"],
        "rest of the rollout (policy, gait, references, snapshots)":
            per["rollout"] - per["sim_step"] - per["observation"],
        "surrogate forward + backward, losses, optimiser":
            per["train_step"] - per["rollout"] - per["end_window"],
        "end of window (resets, commands)": per["end_window"],
    }
    return {"device": device_name(device), "robots": envs * robots, "envs": envs, "updates": updates,
            "warmup": warmup, "substeps": substeps, "s_per_update": per["train_step"],
            "sections_s_per_update": sections, "sim_steps_per_update": counts["sim_step"] / updates}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/profile_loco_update.py", description=__doc__.splitlines()[0])
    parser.add_argument("--constraint-solver", default="auto")
    parser.add_argument("--substeps", type=int, default=4, help="physics substeps per 60 Hz frame")
    args = parse_common_args(parser, argv, envs_help="environments (on the GPU: one MuJoCo-Warp world each)",
                             updates=20, warmup=3)
    r = profile(args.n, args.envs, args.device, args.updates, args.warmup, args.constraint_solver, args.substeps)
    report(r, f"{r['device']}, {r['robots']} robots ({r['envs']} env), {r['updates']} updates: "
              f"{r['s_per_update'] * 1e3:.1f} ms per update", args.json)
    return 0


def parse_common_args(parser: argparse.ArgumentParser, argv, *, envs_help: str, updates: int, warmup: int):
    """Add the options both profilers share (device, robots, environments, updates, warm-up, JSON), parse ``argv``
    and reject non-positive counts (exit 2)."""
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--n", type=int, default=96, help="robots per environment")
    parser.add_argument("--envs", type=int, default=1, help=envs_help)
    parser.add_argument("--updates", type=int, default=updates)
    parser.add_argument("--warmup", type=int, default=warmup)
    parser.add_argument("--json", default=None, help="write the result here")
    args = parser.parse_args(argv)
    if args.n < 1 or args.envs < 1 or args.updates < 1 or args.warmup < 0:
        parser.error("--n, --envs and --updates must be >= 1, --warmup >= 0")
    return args


def report(r: dict, header: str, json_path: str | None) -> None:
    """Print ``header`` and one line per section (ms and share of the update); write ``r`` to ``json_path``."""
    print(header)
    for name, s in r.get("sections_s_per_update", {}).items():
        print(f"  {s * 1e3:8.1f} ms  {100 * s / r['s_per_update']:5.1f} %  {name}")
    if json_path:
        Path(json_path).write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    raise SystemExit(main())
