# SPDX-License-Identifier: Apache-2.0
"""The locomotion step as a CUDA graph against the same step run eagerly, on a GPU:
``python benchmarks/check_loco_graph.py [--envs 8] [--n 12] [--frames 120] [--json PATH]``.

Parity: one closed-loop rollout (committed navigation and locomotion policies, circular fence) where, before every
control step, the eager locomotion targets are computed from the current state and commands, then
``PolicyDriver.act`` runs the captured graph; the largest difference between the two leg-target arrays over all
frames is reported (exit 1 above 1e-5 rad). Speed: the same number of control steps (``act`` + ``SwarmWorld.step``)
timed with the graph and eagerly, one synchronisation at the end of each.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/check_loco_graph.py", description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="fence_exit_radial")
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--n", type=int, default=12, help="robots per environment")
    parser.add_argument("--frames", type=int, default=120, help="control steps per measurement")
    parser.add_argument("--substeps", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)

    import torch
    import warp as wp

    if not torch.cuda.is_available():
        print("error: no CUDA device: the CUDA-graph locomotion step exists only on a GPU", file=sys.stderr)
        return 2
    from warpswarm.bench import device_name
    from warpswarm.config import SimConfig
    from warpswarm.nav_train import build_scenes
    from warpswarm.rollout import PolicyDriver
    from warpswarm.world import SwarmWorld

    device = "cuda:0"
    sim = SimConfig(device=device, substeps=args.substeps, constraint_solver="cg", iterations=10, ls_iterations=5)
    world = SwarmWorld(build_scenes(args.scene, args.envs), n_envs=args.envs, robots_per_env=args.n, device=device,
                       seed=0, **sim.world_kwargs())
    from warpswarm.checkpoints import DEFAULT_NAV_CHECKPOINT

    driver = PolicyDriver.from_checkpoints(world, nav=DEFAULT_NAV_CHECKPOINT, seed=0)
    leg_targets = wp.to_torch(world.leg_targets)
    worst = 0.0
    with torch.no_grad():
        for _ in range(args.frames):
            if driver.frame % 4 == 0:  # act() sets new navigation commands first on these frames: mirror it
                snapshot = driver.state_dict()
                driver.use_cuda_graph = False
                driver.act()
                eager = leg_targets.clone()
                driver.load_state_dict(snapshot)
                driver.use_cuda_graph = True
                driver.act()
            else:
                eager = driver.loco.joint_targets(driver.loco(driver.loco_inputs()))
                driver.act()
            worst = max(worst, float((leg_targets - eager).abs().max()))
            world.step()

    def timed(graph: bool) -> float:
        driver.use_cuda_graph = graph
        torch.cuda.synchronize()
        t0 = time.perf_counter()
        for _ in range(args.frames):
            driver.act()
            world.step()
        torch.cuda.synchronize()
        return (time.perf_counter() - t0) / args.frames

    timed(True), timed(False)  # warm both paths
    eager_s, graph_s = timed(False), timed(True)
    r = {"device": device_name(device), "scene": args.scene, "robots": world.n_robots, "envs": args.envs,
         "substeps": args.substeps, "frames": args.frames, "max_abs_target_difference_rad": worst,
         "s_per_control_step_eager": eager_s, "s_per_control_step_graph": graph_s}
    print(f"{r['device']}, {world.n_robots} robots ({args.envs} env): largest target difference {worst:.2e} rad; "
          f"control step {eager_s * 1e3:.2f} ms eager, {graph_s * 1e3:.2f} ms with the locomotion graph")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=1))
    return 0 if worst <= 1e-5 else 1


if __name__ == "__main__":
    raise SystemExit(main())
