# SPDX-License-Identifier: Apache-2.0
"""Scene command line.

``python -m warpswarm.scenes list``                       committed scenes and their figures
``python -m warpswarm.scenes check FILE_OR_NAME [--n N]`` load, validate, sample, print a summary
``python -m warpswarm.scenes build [NAME ...]``           regenerate committed scenes (scenes/generate.py)
``python -m warpswarm.scenes plot FILE_OR_NAME --out PNG [--n N] [--seed S]``   top-down PNG
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time

import numpy as np

from warpswarm.scenes import SceneError, find_scene, load_scene, scene_names, scenes_dir


def _list(_: argparse.Namespace) -> int:
    print(f"{'name':20s} {'robots':>6s} {'max':>5s} {'horizon [s]':>11s} {'speed [m/s]':>11s} {'obstacles':>9s}  file")
    for name in scene_names():
        path = find_scene(name)
        scene = load_scene(path)
        print(f"{scene.name:20s} {scene.default_robots:6d} {scene.max_robots:5d} {scene.horizon:11g} "
              f"{scene.target_speed:11g} {len(scene.obstacles):9d}  {path}")
    return 0


def _check(args: argparse.Namespace) -> int:
    path = find_scene(args.file)
    start = time.perf_counter()
    scene = load_scene(path, args.n)
    n = args.n or scene.default_robots
    episode = scene.sample_episode(n, np.random.default_rng(args.seed))
    elapsed = time.perf_counter() - start
    lo, hi = scene.bounds()
    kinds = {}
    for obstacle in scene.obstacles:
        kinds[type(obstacle).__name__] = kinds.get(type(obstacle).__name__, 0) + 1
    print(f"{path}: OK ({elapsed:.2f} s to load, validate and spawn {n})")
    print(f"  name         {scene.name}")
    print(f"  description  {scene.description}")
    print(f"  robots       default {scene.default_robots}, max {scene.max_robots}"
          + (f", paper sweep {list(scene.eval_counts)}" if scene.eval_counts else ""))
    print(f"  horizon      {scene.horizon:g} s, target speed {scene.target_speed:g} m/s")
    print(f"  obstacles    {len(scene.obstacles)} " + str(kinds))
    spacing = np.linalg.norm(episode.spawn_xy[:, None] - episode.spawn_xy[None], axis=-1)
    spacing[np.diag_indices(n)] = np.inf
    print(f"  spawned      {n}: min spacing {spacing.min():.2f} m, min clearance "
          f"{scene.clearance(episode.spawn_xy).min():.2f} m (seed {args.seed})")
    print(f"  bounds       x [{lo[0]:.2f}, {hi[0]:.2f}] y [{lo[1]:.2f}, {hi[1]:.2f}] z [{lo[2]:.2f}, {hi[2]:.2f}] m")
    capacity = scene.spawn_capacity()
    counts = scene.allocate(n)
    for spawn, count in zip(scene.spawns, counts):
        print(f"  spawn        {spawn.name}: {type(spawn.area).__name__}, {count} of {capacity[spawn.name]} robots "
              f"-> goal {spawn.goal}, heading {spawn.heading}, target {spawn.target}")
    return 0


def _build(args: argparse.Namespace) -> int:
    script = scenes_dir() / "generate.py"
    if not script.is_file():
        raise SceneError(f"no generator at {script} (build needs a source checkout)")
    spec = importlib.util.spec_from_file_location("warpswarm_scene_generators", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for path in module.build(args.names or None, scenes_dir()):
        print(path)
    return 0


def _plot(args: argparse.Namespace) -> int:
    from warpswarm.scenes.plot import plot_scene

    scene = load_scene(find_scene(args.file), args.n)
    episode = scene.sample_episode(args.n or scene.default_robots, np.random.default_rng(args.seed))
    print(plot_scene(scene, args.out, episode))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (1 with the message on a SceneError)."""
    parser = argparse.ArgumentParser(prog="python -m warpswarm.scenes", description="warpswarm scenes",
                                     allow_abbrev=False)
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="committed scenes", allow_abbrev=False).set_defaults(run=_list)
    check = commands.add_parser("check", help="load, validate and spawn a scene", allow_abbrev=False)
    check.add_argument("file", help="scene file or committed scene name")
    check.add_argument("--n", type=int, default=None, help="robots to check (default: the scene's default)")
    check.add_argument("--seed", type=int, default=0)
    check.set_defaults(run=_check)
    build = commands.add_parser("build", help="regenerate committed scenes", allow_abbrev=False)
    build.add_argument("names", nargs="*", help="scenes to build (default: all)")
    build.set_defaults(run=_build)
    plot = commands.add_parser("plot", help="top-down PNG", allow_abbrev=False)
    plot.add_argument("file", help="scene file or committed scene name")
    plot.add_argument("--out", required=True, help="output PNG")
    plot.add_argument("--n", type=int, default=None, help="robots to spawn (default: the scene's default)")
    plot.add_argument("--seed", type=int, default=0)
    plot.set_defaults(run=_plot)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
