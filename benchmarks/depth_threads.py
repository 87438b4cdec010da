"""CPU depth render time against the number of threads that cast the rays (``DepthSensor(cpu_threads=...)``).

Builds the maze swarm of ``warpswarm.bench depth`` and renders it with one thread, then with each count of
``--threads``; every count must give the single thread's images (noise on, its stream restarted before each).

    python benchmarks/depth_threads.py --n 512 --threads 2 --json benchmarks/results/depth_threads_cpu.json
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


def measure(n: int, threads: list[int], repeats: int, seed: int = 0) -> dict:
    """Mean render milliseconds of ``n`` maze robots on the CPU for one thread and each of ``threads``."""
    _, geometry, spawns = _scene_setup(str(find_scene("maze")), n, np.random.default_rng(seed))
    model, state, trunks, robot_env, robot_of_body = build_swarm(geometry, spawns, "cpu")
    out = {"n": n, "card": device_name("cpu"), "rays_per_render": None, "render_ms": {}, "images_equal": {}}
    reference = None
    for count in [1, *threads]:
        sensor = DepthSensor(model, trunks, robot_env, robot_of_body, geometry, POLICY_CAMERA, device="cpu",
                             cpu_threads=count)
        out["rays_per_render"] = sensor.rays_per_render
        image = sensor.render(state).numpy().copy()  # also the warm-up (module load, thread pool)
        start = time.perf_counter()
        for _ in range(repeats):
            sensor.render(state)
        out["render_ms"][str(count)] = round((time.perf_counter() - start) / repeats * 1e3, 2)
        if reference is None:
            reference = image
        out["images_equal"][str(count)] = bool(np.array_equal(image, reference))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[512], help="robots in the maze, one run each")
    parser.add_argument("--threads", type=int, nargs="+", default=[2], help="thread counts timed against one")
    parser.add_argument("--repeats", type=int, default=5, help="timed renders per figure")
    parser.add_argument("--json", type=Path, help="write the date and every result so far to this JSON file")
    args = parser.parse_args(argv)
    if any(n < 1 for n in args.n) or any(t < 1 for t in args.threads):
        parser.error("--n and --threads must be at least 1")
    wp.config.quiet = True
    results = []
    for n in args.n:
        r = measure(n, args.threads, args.repeats)
        results.append(r)
        times = ", ".join(f"{t} thread(s) {ms} ms" for t, ms in r["render_ms"].items())
        print(f"{n} robots on {r['card']}: {times}; images equal: {all(r['images_equal'].values())}", flush=True)
        if args.json:
            write_json_atomic({"date": time.strftime("%Y-%m-%d"), "results": results}, args.json)
    return 0 if all(all(r["images_equal"].values()) for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
