# SPDX-License-Identifier: Apache-2.0
"""How many robots per second one exit passes: the ``doorway`` scene's crowd through its single 2 m opening.

``python benchmarks/exit_flow.py [--policy default | --controller NAME] [--loco default] [--n 48] [--seconds 36]
[--seed 0] [--substeps 4] [--device cpu] --json OUT.json [--plot OUT.png]``

The circular fence's goal, 95 % of 96 robots out within 36 s, needs about 1.6 robots/s through each of its two 2 m
exits (docs/navigation.md, session 37), and every policy tried there passed 1.0-1.3. Is that the exit's capacity in
this simulation or how the robots come to it? Here 48 robots start at the circular fence's density at 96 in a square
behind one 2 m opening of a straight fence (scene ``doorway``) and all steer to the point 3 m beyond it; they are
queued at the exit within a few seconds. Robots that reach the goal region walk on past it (``train/eval.py
--finished walk_on``), so the finished do not block the way out.

Records each robot's first crossing of the fence line (x >= 0), the crossing rate between the 10th and 90th
percentile of the crossing times (:func:`warpswarm.metrics.crossing_rate_p10_p90`, as ``benchmarks/fence_crowd.py``
per exit) and the most crossings in any window of ``--window`` s, the episode's outcomes, and at every navigation
step (15 Hz) the commanded and realised planar speed of the robots not yet through. The plot shows the cumulative
crossings against the 1.6 robots/s the fence needs, and the two speeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from warpswarm.metrics import crossing_rate_p10_p90  # noqa: E402  (numpy only)

SCENE = "doorway"
LINE_X = 0.0  # [m] the fence line of the doorway scene
# [robots/s] per exit for 95 % of 96 out of the circular fence within 36 s (docs/navigation.md, session 37)
FENCE_NEEDS = 1.6


def best_window_rate(times: np.ndarray, window: float) -> float:
    """The most crossings inside any ``window`` s long interval [t, t + window), divided by ``window``
    [robots/s]; 0 without crossings."""
    if not window > 0:
        raise ValueError(f"window must be > 0 s, got {window}")
    t = np.sort(np.asarray(times, dtype=float)[np.isfinite(times)])
    if not len(t):
        return 0.0
    ends = np.searchsorted(t, t + window, side="left")  # crossings in [t_i, t_i + window)
    return float((ends - np.arange(len(t))).max() / window)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/exit_flow.py", description=__doc__.splitlines()[0])
    who = parser.add_mutually_exclusive_group()
    who.add_argument("--policy", default=None, help="navigation checkpoint (default: the committed one)")
    who.add_argument("--controller", default=None, help="a baseline or reference controller of train/eval.py")
    parser.add_argument("--loco", default="default", help="locomotion checkpoint (default: the committed one)")
    parser.add_argument("--n", type=int, default=48)
    parser.add_argument("--seconds", type=float, default=36.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--substeps", type=int, default=4)
    parser.add_argument("--device", default=None)
    parser.add_argument("--window", type=float, default=10.0, help="window of the best crossing rate [s]")
    parser.add_argument("--json", required=True)
    parser.add_argument("--plot", default=None)
    args = parser.parse_args(argv)
    if not args.window > 0:
        parser.error(f"--window must be > 0 s, got {args.window}")
    if not args.seconds > 0:
        parser.error(f"--seconds must be > 0, got {args.seconds}")

    import torch

    from warpswarm.baselines import ControllerDriver, check_controller_name, make_controller
    from warpswarm.checkpoints import load_loco_policy, load_nav_policy
    from warpswarm.evaluate import run_episode, write_json_atomic
    from warpswarm.rollout import PolicyDriver
    from warpswarm.runs import CheckpointNotFoundError
    from warpswarm.scenes import find_scene, load_scene
    from warpswarm.world import CONTROL_DT, SwarmWorld

    scene = load_scene(find_scene(SCENE))
    if not 1 <= args.n <= scene.max_robots:
        print(f"error: the {SCENE} scene spawns 1 to {scene.max_robots} robots, asked for {args.n}", file=sys.stderr)
        return 2
    if args.controller is not None:
        try:
            check_controller_name(args.controller)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    try:
        nav = load_nav_policy(args.policy or "default") if args.controller is None else None
        loco = load_loco_policy(args.loco)
    except (CheckpointNotFoundError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    world = SwarmWorld(scene, n_envs=1, robots_per_env=args.n, device=args.device, seed=args.seed,
                       substeps=args.substeps)
    cross_time = np.full(world.n_robots, np.nan)
    rows: list[dict] = []

    def probe(driver) -> None:
        """Latch first crossings of the fence line and log the speeds of the robots not yet through."""
        xy = driver.robot.pos[:, :2].cpu().numpy()
        fresh = (xy[:, 0] >= LINE_X) & np.isnan(cross_time)
        cross_time[fresh] = driver.frame * CONTROL_DT
        behind = np.isnan(cross_time)
        if behind.any():
            cmd = torch.linalg.norm(driver.cmd_vel_yaw, dim=-1).cpu().numpy()[behind]
            vel = torch.linalg.norm(driver.robot.lin_vel[:, :2], dim=-1).cpu().numpy()[behind]
            rows.append({"t_s": round(driver.frame * CONTROL_DT, 4), "behind": int(behind.sum()),
                         "cmd_speed_mean": float(cmd.mean()), "speed_mean": float(vel.mean())})

    class Probe(PolicyDriver if args.controller is None else ControllerDriver):
        def navigation_command(self) -> None:
            super().navigation_command()
            probe(self)

    if args.controller is None:
        driver = Probe(world, loco=loco, nav=nav, seed=args.seed)
    else:
        driver = Probe(world, make_controller(args.controller, world), loco=loco, seed=args.seed)
    metrics = run_episode(world, driver, int(round(args.seconds / CONTROL_DT)), progress=True, walk_on=True)
    summary = metrics[0].summary(metrics[0].proximity())
    crossed = np.isfinite(cross_time)
    method = f"controller:{args.controller}" if args.controller else f"policy:{args.policy or 'default'}"
    result = {"config": {"scene": scene.name, "robots": args.n, "method": method, "loco": args.loco,
                         "seed": args.seed, "seconds": args.seconds, "substeps": args.substeps,
                         "device": str(world.device), "line_x_m": LINE_X, "window_s": args.window,
                         "finished": "walk_on"},
              "outcomes": summary["outcomes"], "crossed": int(crossed.sum()),
              "first_s": float(np.nanmin(cross_time)) if crossed.any() else None,
              "rate_p10_p90_per_s": crossing_rate_p10_p90(cross_time),
              "best_window_rate_per_s": best_window_rate(cross_time, args.window),
              "fence_needs_per_s": FENCE_NEEDS, "robot_collisions": summary.get("robot_collisions"),
              "crossing_s": [None if np.isnan(t) else round(float(t), 3) for t in cross_time], "rows": rows}
    write_json_atomic(result, args.json)
    p = result["rate_p10_p90_per_s"]
    print(f"{method}: {result['crossed']} of {args.n} through the exit in {args.seconds:g} s; "
          f"{'-' if p is None else f'{p:.2f}'} robots/s between the 10th and 90th percentile, "
          f"best {args.window:g} s window {result['best_window_rate_per_s']:.2f} robots/s "
          f"(the circular fence needs ~{FENCE_NEEDS}); outcomes {summary['outcomes']}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from warpswarm.plots import finish_figure

        fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.0))
        t = np.sort(cross_time[crossed])
        ax0.step(np.concatenate([[0.0], t, [args.seconds]]),
                 np.concatenate([[0], np.arange(1, len(t) + 1), [len(t)]]), where="post", label="crossed the fence line")
        if len(t):
            ax0.plot([t[0], t[0] + args.n / FENCE_NEEDS], [0, args.n], "k--", lw=1,
                     label=f"{FENCE_NEEDS} robots/s (the fence's need per exit)")
        ax0.set(xlabel="time [s]", ylabel="robots", xlim=(0, args.seconds), ylim=(0, args.n + 1),
                title=f"{args.n} robots, one 2 m exit")
        ax0.legend(fontsize=8)
        tr = [r["t_s"] for r in rows]
        ax1.plot(tr, [r["cmd_speed_mean"] for r in rows], label="commanded (mean)")
        ax1.plot(tr, [r["speed_mean"] for r in rows], label="realised (mean)")
        ax1.set(xlabel="time [s]", ylabel="planar speed [m/s]", title="robots not yet through")
        ax1.legend(fontsize=8)
        finish_figure(fig, (ax0, ax1), f"doorway, {method}, seed {args.seed}", args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
