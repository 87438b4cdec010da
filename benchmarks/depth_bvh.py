"""Depth render time with the robot BVH refit against rebuilt, after the robots have moved.

A refit keeps the tree the sensor built for the first poses and only grows its boxes; in an episode robots walk
away from their spawns (and resets put them elsewhere), so a refit tree's boxes overlap more and more. This
builds the maze swarm of ``warpswarm.bench depth``, renders at the spawn poses, then moves every robot to another
robot's spawn (a random permutation of whole robots) and renders with the refit tree, after one rebuild, and
with a rebuild every frame. Images are compared with the noise stream restarted, so they must be equal.

    python benchmarks/depth_bvh.py --n 128 256 --device cpu --json benchmarks/results/depth_bvh_cpu.json
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpswarm.bench import device_name
from warpswarm.bench_depth import _scene_setup, build_swarm
from warpswarm.camera import POLICY_CAMERA
from warpswarm.evaluate import write_json_atomic
from warpswarm.scenes import find_scene
from warpswarm.sensor import DepthSensor


def _ms(fn, device: wp.Device, repeats: int) -> float:
    """Mean milliseconds of ``fn`` over ``repeats`` calls after one warm-up call."""
    fn()
    wp.synchronize_device(device)
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - start) / repeats * 1e3


def measure(n: int, device: str, repeats: int, seed: int = 0) -> dict:
    """Render times [ms] for ``n`` robots in the maze: fresh tree, moved robots refit / rebuilt once / every frame."""
    dev = wp.get_device(device)
    _, geometry, spawns = _scene_setup(str(find_scene("maze")), n, np.random.default_rng(seed))
    model, state, trunks, robot_env, robot_of_body = build_swarm(geometry, spawns, device)
    sensor = DepthSensor(model, trunks, robot_env, robot_of_body, geometry, POLICY_CAMERA, device=device,
                         rebuild_every_frame=False)
    render = lambda: sensor.render(state)  # noqa: E731
    fresh = _ms(render, dev, repeats)

    body_q = state.body_q.numpy()
    robot_bodies = int((robot_of_body >= 0).sum())
    per_robot = robot_bodies // n
    moved = body_q.copy()
    perm = np.random.default_rng(seed + 1).permutation(n)
    moved[:robot_bodies] = body_q[:robot_bodies].reshape(n, per_robot, 7)[perm].reshape(-1, 7)
    state.body_q.assign(moved)

    sensor.reset_noise(0)
    refit_image = sensor.render(state).numpy().copy()
    refit = _ms(render, dev, repeats)
    sensor.rebuild_robot_bvh(state)
    sensor.reset_noise(0)
    rebuilt_image = sensor.render(state).numpy().copy()
    rebuilt_once = _ms(render, dev, repeats)
    sensor.rebuild_every_frame = True
    every_frame = _ms(render, dev, repeats)
    return {
        "n": n,
        "device": str(dev),
        "card": device_name(str(dev)),
        "rays_per_render": sensor.rays_per_render,
        "fresh_tree_refit_ms": round(fresh, 2),
        "moved_refit_ms": round(refit, 2),
        "moved_rebuilt_once_ms": round(rebuilt_once, 2),
        "moved_rebuild_every_frame_ms": round(every_frame, 2),
        "images_equal": bool(np.array_equal(refit_image, rebuilt_image)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[128, 256], help="robots in the maze, one run each")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=3, help="timed renders per figure")
    parser.add_argument("--json", type=Path,
                        help="write the date and every result so far to this JSON file (rewritten after each --n)")
    args = parser.parse_args(argv)
    if any(n < 2 for n in args.n):
        parser.error("--n needs at least two robots (one must see another)")
    wp.config.quiet = True
    results = []
    for n in args.n:
        results.append(measure(n, args.device, args.repeats))
        r = results[-1]
        print(f"{n} robots on {r['card']}: fresh tree {r['fresh_tree_refit_ms']} ms; moved robots: refit "
              f"{r['moved_refit_ms']} ms, rebuilt once {r['moved_rebuilt_once_ms']} ms, rebuild every frame "
              f"{r['moved_rebuild_every_frame_ms']} ms; images equal: {r['images_equal']}", flush=True)
        if args.json:
            write_json_atomic({"date": time.strftime("%Y-%m-%d"), "results": results}, args.json)
    return 0 if all(r["images_equal"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
