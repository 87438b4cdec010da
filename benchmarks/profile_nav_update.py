# SPDX-License-Identifier: Apache-2.0
"""Where one navigation update's time goes: ``python benchmarks/profile_nav_update.py [--device cuda:0] [--envs 4]
[--n 96] [--scene fence_exit_radial]``.

Times ``NavTrainer.train_step`` and, inside it, the window rollout split into the simulation steps
(``SwarmWorld.step``), the depth images and observations (``PolicyDriver.nav_inputs``), the locomotion policy
(``PolicyDriver.locomotion_step``) and the rest of the rollout (navigation policy, commands, position records);
then the resets (``SwarmWorld.reset_robots``) and, as what remains, the point-mass surrogate forward and backward,
losses and optimiser. Each timed section is bracketed by a device synchronisation (as in
``profile_loco_update.py``), so the total is above an unprofiled update; the shares are what this is for.
``--plain`` times unprofiled updates instead (one synchronisation after each), as a training run runs them.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from profile_loco_update import _sync, _wrap, parse_common_args, report  # noqa: E402


def profile(scene: str, envs: int, robots: int, device: str, updates: int, warmup: int, sim: dict | None = None,
            robot_bvh: str = "default", plain: bool = False, loco_graph: bool = True) -> dict:
    """Run ``warmup`` untimed and ``updates`` timed navigation updates; returns seconds per update by section.

    ``robot_bvh``: ``default`` keeps the depth sensor's choice (rebuild on the CPU, refit on CUDA); ``rebuild`` or
    ``refit`` forces one, to time what a tree built for the first poses costs once robots have moved and reset.
    ``plain``: time whole updates only (one synchronisation after each, none inside), as training runs them; no
    sections. ``loco_graph``: on CUDA, the locomotion step as a captured CUDA graph (``PolicyDriver.use_cuda_graph``).
    """
    from warpswarm.bench import device_name
    from warpswarm.checkpoints import load_loco_policy
    from warpswarm.config import NavTrainConfig, SimConfig
    from warpswarm.nav_train import NavTrainer, build_scenes

    if device == "cpu":
        import torch

        torch.set_num_threads(1)  # as train/nav.py on the CPU
    cfg = NavTrainConfig(scene=scene, envs=envs, robots_per_env=robots, opt_steps=warmup + updates,
                         sim=SimConfig(device=device, **(sim or {})))
    trainer = NavTrainer(cfg, build_scenes(scene, envs), device, loco=load_loco_policy(cfg.loco_checkpoint))
    if robot_bvh != "default":
        trainer.driver.sensor.rebuild_every_frame = robot_bvh == "rebuild"
    trainer.driver.use_cuda_graph = loco_graph
    for _ in range(warmup):
        trainer.train_step()
    sync = _sync(device)
    n = envs * robots
    common = {"device": device_name(device), "scene": scene, "robots": n, "envs": envs, "updates": updates,
              "warmup": warmup, "sim": sim or {}, "loco_graph": loco_graph and device != "cpu",
              "robot_bvh": "rebuild" if trainer.driver.sensor.rebuild_every_frame else "refit"}
    if plain:
        times = []
        for _ in range(updates):
            sync()
            t0 = time.perf_counter()
            trainer.train_step()
            sync()
            times.append(time.perf_counter() - t0)
        per_update = sum(times) / updates
        return {**common, "plain": True, "s_per_update": per_update, "s_per_update_each": times,
                "robot_steps_per_s": n * cfg.sim_steps_per_opt_step / per_update}
    acc: dict[str, float] = collections.defaultdict(float)
    counts: dict[str, int] = collections.defaultdict(int)
    for obj, name in ((trainer, "train_step"), (trainer, "rollout"), (trainer.world, "step"),
                      (trainer.world, "reset_robots"), (trainer.driver, "nav_inputs"),
                      (trainer.driver, "locomotion_step")):
        _wrap(obj, name, acc, counts, sync)
    for _ in range(updates):
        trainer.train_step()
    per = collections.defaultdict(float, {k: v / updates for k, v in acc.items()})
    rollout_rest = per["rollout"] - per["step"] - per["nav_inputs"] - per["locomotion_step"]
    sections = {
        "simulation (SwarmWorld.step)": per["step"],
        "depth images and observations (nav_inputs)": per["nav_inputs"],
        "locomotion policy (locomotion_step)": per["locomotion_step"],
        "rest of the rollout (navigation policy, commands, records)": rollout_rest,
        "resets (reset_robots)": per["reset_robots"],
        "surrogate forward + backward, losses, optimiser, bookkeeping":
            per["train_step"] - per["rollout"] - per["reset_robots"],
    }
    return {**common, "plain": False, "s_per_update": per["train_step"],
            "robot_steps_per_s": n * cfg.sim_steps_per_opt_step / per["train_step"],
            "sections_s_per_update": sections, "sim_steps_per_update": counts["step"] / updates}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/profile_nav_update.py", description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="fence_exit_radial")
    parser.add_argument("--constraint-solver", default="auto", choices=("auto", "cg", "newton"))
    parser.add_argument("--iterations", type=int, default=None, help="MuJoCo solver iteration cap")
    parser.add_argument("--ls-iterations", type=int, default=None, help="MuJoCo line-search iteration cap")
    parser.add_argument("--substeps", type=int, default=None, help="physics substeps per 60 Hz frame (default 4)")
    parser.add_argument("--robot-bvh", default="default", choices=("default", "rebuild", "refit"),
                        help="depth sensor's robot BVH per frame (default: rebuild on the CPU, refit on CUDA)")
    parser.add_argument("--plain", action="store_true",
                        help="time whole updates only (no synchronisation inside an update, no sections)")
    parser.add_argument("--no-loco-graph", action="store_true",
                        help="on CUDA, run the locomotion step eagerly instead of as a captured CUDA graph")
    args = parse_common_args(parser, argv, envs_help="environments (one shared world each)", updates=10, warmup=2)
    sim = {"constraint_solver": args.constraint_solver}
    if args.iterations is not None:
        sim["iterations"] = args.iterations
    if args.ls_iterations is not None:
        sim["ls_iterations"] = args.ls_iterations
    if args.substeps is not None:
        sim["substeps"] = args.substeps
    from warpswarm.scenes import SceneError
    from warpswarm.world import WorldError

    try:
        r = profile(args.scene, args.envs, args.n, args.device, args.updates, args.warmup, sim, args.robot_bvh,
                    plain=args.plain, loco_graph=not args.no_loco_graph)
    except (SceneError, WorldError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    mode = ("plain" if r["plain"] else "sections") + (", loco graph" if r["loco_graph"] else "")
    report(r, f"{r['device']}, {r['scene']}, {r['robots']} robots ({r['envs']} env), robot BVH {r['robot_bvh']}, {mode}, "
              f"{r['updates']} updates after {r['warmup']}: "
              f"{r['s_per_update'] * 1e3:.1f} ms per update ({r['robot_steps_per_s']:.0f} robot-steps/s)", args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
