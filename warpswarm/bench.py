# SPDX-License-Identifier: Apache-2.0
"""Benchmarks: ``python -m warpswarm.bench {sim,depth,surrogate} ...``.

Each prints a human summary and, with ``--json``, one JSON object on stdout. Speed targets are checked here, never
by timed asserts in the test suite.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np


def device_name(device: str) -> str:
    """The GPU's marketing name for CUDA devices, else the CPU model and core count."""
    import warp as wp

    d = wp.get_device(device)
    if d.is_cuda:
        return d.name
    cpu = platform.processor() or "cpu"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import os

    return f"{cpu} ({os.cpu_count()} cores)"


def bench_sim(n: int, envs: int, device: str, seconds: float, backend: str = "auto", layout: str = "auto",
              solver: str | None = None, warmup: int = 30) -> dict:
    """Robot-steps per second of standing robots on flat ground.

    One robot-step is one 60 Hz control step of one robot (all substeps included). The robots hold the stance
    pose; ``stood`` is True when every trunk stays within 2 cm of the stance height after the first second.
    """
    import warp as wp

    from warpswarm.world import CONTROL_DT, STANCE_HEIGHT, SwarmWorld

    t0 = time.perf_counter()
    world = SwarmWorld(None, n_envs=envs, robots_per_env=n, device=device, backend=backend, layout=layout,
                       solver=solver)
    build_s = time.perf_counter() - t0
    frames = int(round(seconds / CONTROL_DT))
    heights = []
    for _ in range(warmup):
        world.step()
    wp.synchronize_device(world.device)
    t1 = time.perf_counter()
    for f in range(frames):
        world.step()
        if f % 30 == 0:
            heights.append(world.robot_state.pos.numpy()[:, 2])
    wp.synchronize_device(world.device)
    elapsed = time.perf_counter() - t1
    heights = np.array(heights)
    settled = heights[max(1, int(1.0 / CONTROL_DT / 30)) - 1:] if len(heights) > 2 else heights
    dev = np.abs(settled - STANCE_HEIGHT)
    robots = envs * n
    # height reads add a device->host copy every 30 frames; time them apart from the step when it matters
    return {
        "bench": "sim",
        "device": str(world.device),
        "card": device_name(str(world.device)),
        "backend": world.backend,
        "layout": world.layout_kind,
        "solver": ((solver or ("newton" if world.backend == "mujoco_cpu" else "cg"))
                   if world.backend.startswith("mujoco") else world.backend),
        "robots": robots,
        "envs": envs,
        "robots_per_env": n,
        "frames": frames,
        "build_s": round(build_s, 2),
        "ms_per_step": round(1e3 * elapsed / frames, 3),
        "robot_steps_per_s": round(robots * frames / elapsed, 1),
        "realtime_factor": round(frames * CONTROL_DT / elapsed, 2),
        "max_height_error_m": round(float(dev.max()), 4),
        "stood": bool(dev.max() < 0.02 and not world.turned_over().any()),
        "cuda_graph": world._graph is not None,
    }


def _print(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>22}: {v}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m warpswarm.bench", allow_abbrev=False)
    sub = parser.add_subparsers(dest="what", required=True)

    p = sub.add_parser("sim", help="robot-steps/s of the swarm simulation", allow_abbrev=False)
    p.add_argument("--n", type=int, default=96, help="robots per environment")
    p.add_argument("--envs", type=int, default=1, help="environments")
    p.add_argument("--device", default=None, help="Warp device (default: cuda:0 if present, else cpu)")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds to time")
    p.add_argument("--backend", default="auto", choices=["auto", "mujoco_cpu", "mujoco_warp", "xpbd", "featherstone"])
    p.add_argument("--layout", default="auto", choices=["auto", "shared", "worlds"])
    p.add_argument("--solver", default=None, choices=["newton", "cg"])
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("depth", help="depth rendering: our kernels vs Newton's camera sensor", allow_abbrev=False)
    p.add_argument("--scene", default="maze")
    p.add_argument("--n", type=int, default=512)
    p.add_argument("--device", default=None)
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("surrogate", help="forward+backward of the surrogates and losses", allow_abbrev=False)
    p.add_argument("--n", type=int, default=384)
    p.add_argument("--steps", type=int, default=80)
    p.add_argument("--device", default=None)
    p.add_argument("--no-sim", action="store_true", help="skip the simulation baseline")
    p.add_argument("--json", action="store_true")

    args = parser.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    device = args.device or ("cuda:0" if wp.is_cuda_available() else "cpu")
    if args.what == "sim":
        result = bench_sim(args.n, args.envs, device, args.seconds, args.backend, args.layout, args.solver)
    elif args.what == "depth":
        from warpswarm.bench_depth import run_depth_bench
        from warpswarm.scenes import find_scene

        result = run_depth_bench(str(find_scene(args.scene)), args.n, device)
    else:
        from warpswarm.bench_surrogate import run_surrogate_bench

        result = run_surrogate_bench(args.n, device, steps=args.steps)
        if not args.no_sim:
            # the simulation baseline in the same command: the same robots as environments of 96
            envs = max(1, args.n // 96)
            sim = bench_sim(args.n // envs, envs, device, seconds=1.0)
            step_ms = sim["ms_per_step"]
            result["sim"] = {k: sim[k] for k in ("card", "robots", "envs", "layout", "ms_per_step",
                                                  "robot_steps_per_s")}
            result["sim_forward_ms_for_steps"] = round(step_ms * args.steps, 3)
            for part in ("nav", "loco"):
                graph = result[part].get("graph") or result[part]["launch"]
                result[f"{part}_backward_share_of_sim"] = round(graph["backward_ms"] / (step_ms * args.steps), 5)
    _print(result, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
