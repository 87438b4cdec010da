# SPDX-License-Identifier: Apache-2.0
"""Forward-engine settings for training: speed against what the robots do.

Each setting builds a flat-ground swarm, lets the trot controller (the locomotion teacher,
``warpswarm.loco_distill.default_controller``) walk every robot forward at 1 m/s and times the control step: the
simulation alone (``SwarmWorld.step``, a CUDA graph on the GPU) and the whole loop (controller in torch + step).
Quality is measured on the same run: falls (reset and counted), realised forward speed over the timed part, trunk
height, the deepest contact penetration (MuJoCo's contact distance) and the constraint solver's iterations per
step (MuJoCo-Warp only). MuJoCo's C engine on the same host's CPU is the baseline and runs in the same command::

    python benchmarks/solver_settings.py --out results.json                   # every setting this host can run
    python benchmarks/solver_settings.py --only cpu-shared gpu-worlds-newton --seconds 4

Settings (``--list`` prints them): ``shared`` is one MuJoCo world holding every robot (what navigation needs:
robots collide); ``worlds`` is one MuJoCo-Warp world per robot (locomotion training: robots never meet);
``-itK-lsL`` caps the solver at K iterations and L line-search iterations per physics step.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

SETTINGS = {
    # name: (device, n_envs, robots_per_env, grid spacing [m], solver, iterations, ls_iterations)
    "cpu-shared": ("cpu", 1, 96, 3.0, "newton", None, None),
    "gpu-worlds-newton": ("cuda:0", 96, 1, 3.0, "newton", None, None),
    "gpu-worlds-newton-it10-ls10": ("cuda:0", 96, 1, 3.0, "newton", 10, 10),
    "gpu-worlds-newton-it4-ls4": ("cuda:0", 96, 1, 3.0, "newton", 4, 4),
    "gpu-worlds-cg": ("cuda:0", 96, 1, 3.0, "cg", None, None),
    "gpu-shared-cg": ("cuda:0", 1, 96, 3.0, "cg", None, None),
    "gpu-shared-cg-it20-ls10": ("cuda:0", 1, 96, 3.0, "cg", 20, 10),
    "gpu-shared-cg-it8-ls4": ("cuda:0", 1, 96, 3.0, "cg", 8, 4),
    "gpu-worlds-newton-x384": ("cuda:0", 384, 1, 3.0, "newton", None, None),
    "cpu-shared-nav96": ("cpu", 1, 96, 1.2, "newton", None, None),
    "gpu-nav-4x96-cg": ("cuda:0", 4, 96, 1.2, "cg", None, None),
    "gpu-nav-4x96-cg-it20-ls10": ("cuda:0", 4, 96, 1.2, "cg", 20, 10),
    "gpu-nav-4x96-cg-it8-ls4": ("cuda:0", 4, 96, 1.2, "cg", 8, 4),
}


def _contact_stats(world) -> tuple[float, float]:
    """(deepest penetration [m] (>= 0), mean solver iterations per world; nan on the C engine)."""
    s = world.solver
    if getattr(s, "use_mujoco_cpu", False) or not hasattr(s, "mjw_data"):
        d = s.mj_data
        dist = np.asarray(d.contact.dist[: d.ncon]) if d.ncon else np.zeros(1)
        return float(max(0.0, -dist.min())), float(np.mean(d.solver_niter[:1])) if hasattr(d, "solver_niter") \
            else math.nan
    d = s.mjw_data
    n = int(d.nacon.numpy()[0])
    dist = d.contact.dist.numpy()[:n] if n else np.zeros(1)
    return float(max(0.0, -dist.min())), float(d.solver_niter.numpy().mean())


def run_setting(name: str, seconds: float, warmup_s: float = 1.0, speed: float = 1.0) -> dict:
    import torch
    import warp as wp

    from warpswarm.bench import device_name
    from warpswarm.gait import TrotGait
    from warpswarm.loco_distill import default_controller
    from warpswarm.policies import wrap_angle
    from warpswarm.rollout import robot_tensors
    from warpswarm.world import CONTROL_DT, SwarmWorld

    device, envs, per, spacing, solver, iters, ls_iters = SETTINGS[name]
    t0 = time.perf_counter()
    world = SwarmWorld(None, n_envs=envs, robots_per_env=per, device=device, grid_spacing=spacing,
                       layout="shared" if envs == 1 else "worlds", solver=solver, iterations=iters,
                       ls_iterations=ls_iters)
    build_s = time.perf_counter() - t0
    n = world.n_robots
    tdev = torch.device(wp.device_to_torch(world.device))
    r = robot_tensors(world)
    ctl = default_controller(tdev)
    gen = torch.Generator(device="cpu")
    gen.manual_seed(0)
    gait = TrotGait(n, device=tdev, generator=gen if tdev.type == "cpu" else None)
    cmd_v = torch.tensor([speed, 0.0], device=tdev).expand(n, 2).contiguous()
    cmd_w = torch.zeros(n, device=tdev)
    heading = r.yaw.clone()
    warm, frames = int(round(warmup_s / CONTROL_DT)), int(round(seconds / CONTROL_DT))
    sim_s = 0.0
    falls = 0
    vx, height, pen, niter = [], [], [], []
    t_loop = None
    for f in range(warm + frames):
        if f == warm:
            wp.synchronize_device(world.device)
            t_loop = time.perf_counter()
        with torch.no_grad():
            heading = r.yaw + wrap_angle(heading + cmd_w * CONTROL_DT - r.yaw).clamp(-math.pi / 2, math.pi / 2)
            q = ctl.act(gait, r, cmd_v, cmd_w, heading)
        world.set_leg_targets(wp.from_torch(q.contiguous()))
        if f >= warm:
            wp.synchronize_device(world.device)
            ts = time.perf_counter()
        world.step()
        if f >= warm:
            wp.synchronize_device(world.device)
            sim_s += time.perf_counter() - ts
        gait.advance(CONTROL_DT, cmd_v.norm(dim=-1))
        fallen = world.turned_over()
        if fallen.any():
            if f >= warm:
                falls += int(fallen.sum())
            ids = np.flatnonzero(fallen)
            world.reset_robots(ids)
            gait.reset(torch.as_tensor(ids, device=tdev))
        if f >= warm and (f - warm) % 10 == 0:
            fwd = torch.stack([torch.cos(r.yaw), torch.sin(r.yaw)], -1)
            vx.append(float((r.lin_vel[:, :2] * fwd).sum(-1).mean()))
            height.append(float(r.pos[:, 2].mean()))
            p, it = _contact_stats(world)
            pen.append(p)
            niter.append(it)
    wp.synchronize_device(world.device)
    loop_s = time.perf_counter() - t_loop
    return {
        "setting": name,
        "device": device_name(str(world.device)),
        "robots": n,
        "envs": envs,
        "solver": solver,
        "iterations": iters,
        "ls_iterations": ls_iters,
        "build_s": round(build_s, 2),
        "sim_ms_per_step": round(1e3 * sim_s / frames, 3),
        "loop_ms_per_step": round(1e3 * loop_s / frames, 3),
        "sim_robot_steps_per_s": round(n * frames / sim_s, 1),
        "falls": falls,
        "mean_forward_speed_mps": round(float(np.mean(vx)), 3),
        "mean_trunk_height_m": round(float(np.mean(height)), 3),
        "max_penetration_m": round(float(np.max(pen)), 4),
        "mean_solver_iterations": round(float(np.nanmean(niter)), 2) if np.isfinite(niter).any() else None,
        "simulated_s": seconds,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("--only", nargs="*", default=None, help="settings to run (default: all this host can run)")
    p.add_argument("--seconds", type=float, default=3.0, help="timed simulated seconds per setting")
    p.add_argument("--out", default=None, help="JSON file, rewritten after every setting")
    p.add_argument("--list", action="store_true", help="print the settings and exit")
    args = p.parse_args(argv)
    if args.list:
        for k, v in SETTINGS.items():
            print(k, v)
        return 0
    import warp as wp

    unknown = [s for s in (args.only or []) if s not in SETTINGS]
    if unknown:
        print(f"unknown setting(s) {', '.join(unknown)}; --list shows them", file=sys.stderr)
        return 2
    names = args.only if args.only else [k for k, v in SETTINGS.items()
                                          if v[0] == "cpu" or wp.is_cuda_available()]
    results = []
    for name in names:
        try:
            res = run_setting(name, args.seconds)
        except Exception as e:  # one failing setting must not lose the others' numbers
            res = {"setting": name, "error": f"{type(e).__name__}: {e}"}
        results.append(res)
        print(json.dumps(res), flush=True)
        if args.out:
            tmp = Path(args.out).with_suffix(".tmp")
            tmp.write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "results": results}, indent=1))
            tmp.replace(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
