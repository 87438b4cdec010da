# SPDX-License-Identifier: Apache-2.0
"""Where the circular fence's crowd stalls: commanded against realised speed, and where the robots are.

``python benchmarks/fence_crowd.py [--policy default] [--n 96] [--seconds 36] [--seed 0] [--substeps 4]
[--device cpu] --json OUT.json [--plot OUT.png]``

Runs the evaluation episode of ``train/eval.py --scene circular_fence`` (same world, seed and driver) and, at every
navigation step (15 Hz), records over the robots still in the race (not yet in their goal region and not turned
over, latched as the episode's outcomes are, so a robot standing on the finish line's edge is not counted again):
the mean and 10/50/90th percentiles of the commanded planar speed (the navigation policy's velocity setpoint), the
mean realised planar speed, and how many are where (inside the fence away from it, within 1.5 m of the fence inside
it, through an exit and beyond).
A policy that asks for speed the robots do not get is blocked by the crowd or the fence; one that asks for little
is slowing them itself. The plot shows both speeds and the counts over time.
Per robot it also records the spawn point, the outcome, and whether the straight line from the spawn to the goal
runs clear of the fence (through an exit, :func:`line_blocked`) or meets it between the exits or beside them
(:func:`between_exits`): robots whose line is blocked get out only by leaving it, so their share out is what the
policy adds to walking straight at the goal. The third panel maps the spawns by outcome. It also records which
opening each robot first crossed the fence ring through and when (:func:`nearest_exit`), and per opening how many
used it and at what rate (:func:`exit_use`): a policy that sends the robots between the exits all one way loads one
exit and leaves the other idle. Last, where each robot stands at the end, and for the timeouts whether that is at
the fence between the exits (:func:`end_places`); the fourth panel draws each timeout's spawn-to-end arrow. From
20 s on, the robots standing at the fence between the exits have their commanded and realised velocity split into
the part into the fence and the part along it toward the nearer exit (:func:`wall_velocities`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from warpswarm.metrics import crossing_rate_p10_p90  # noqa: E402  (numpy only; the heavy modules load in main)
from warpswarm.scenes.geometry import wrap_angle  # noqa: E402

ZONES = ("inside", "at_fence", "outside")
"""Robots still in the race by their distance r from the fence's centre: r < R - 1.5 m, R - 1.5 m <= r < R, r >= R."""
AT_FENCE_BAND = 1.5  # [m] inside the fence's centre line


def fence_radius(scene) -> float:
    """The circular fence's centre-line radius [m]: the largest distance of a fence segment's centre from the origin."""
    centres = [np.hypot(o.center[0], o.center[1]) for o in scene.obstacles]
    if not centres:
        raise ValueError(f"scene {scene.name!r} has no obstacles")
    return float(np.max(centres))


def zone_counts(xy: np.ndarray, radius: float) -> dict[str, int]:
    r = np.hypot(xy[:, 0], xy[:, 1])
    inside = r < radius - AT_FENCE_BAND
    outside = r >= radius
    return {"inside": int(inside.sum()), "at_fence": int((~inside & ~outside).sum()), "outside": int(outside.sum())}


LINE_MARGIN = 0.2  # [m] clearance a robot's straight line needs from the fence: about a Go2's half width


def _segment_points(start: np.ndarray, end: np.ndarray, samples: int) -> np.ndarray:
    """[n, samples, 2] evenly spaced points on the segments ``start[i]`` -> ``end[i]`` (both [n, 2])."""
    u = np.linspace(0.0, 1.0, samples)[None, :, None]
    return start[:, None, :] + u * (end - start)[:, None, :]


def line_blocked(start: np.ndarray, end: np.ndarray, boxes: np.ndarray, margin: float = LINE_MARGIN,
                 samples: int = 400) -> np.ndarray:
    """[n] bool: whether the segment from ``start[i]`` to ``end[i]`` (both [n, 2]) passes within ``margin`` of any
    box (rows cx, cy, yaw, half_x, half_y, as :func:`warpswarm.nav_train.scene_obstacles_xy`), tested at
    ``samples`` evenly spaced points."""
    pts = _segment_points(start, end, samples)
    blocked = np.zeros(len(start), dtype=bool)
    for cx, cy, yaw, hx, hy in boxes:
        d = pts - np.array([cx, cy])
        c, s = np.cos(yaw), np.sin(yaw)
        lx, ly = c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]
        blocked |= ((np.abs(lx) <= hx + margin) & (np.abs(ly) <= hy + margin)).any(axis=1)
    return blocked


def exit_angles(scene) -> np.ndarray:
    """Polar angles [rad] of the ring fence's openings, sorted: the midpoints of the gaps between consecutive fence
    segment centres that are wider than twice the median spacing."""
    a = np.sort([np.arctan2(o.center[1], o.center[0]) for o in scene.obstacles])
    step = np.diff(np.concatenate([a, [a[0] + 2 * np.pi]]))
    wide = np.flatnonzero(step > 2 * np.median(step))
    return np.sort(np.angle(np.exp(1j * (a[wide] + step[wide] / 2))))


def between_exits(start: np.ndarray, end: np.ndarray, radius: float, exits: np.ndarray,
                  samples: int = 400) -> np.ndarray:
    """[n] bool: whether the segment ``start[i]`` -> ``end[i]`` first reaches the fence ring (``radius``) at a polar
    angle between the first and the last opening (``exits``, sorted), i.e. on the fence piece between the exits."""
    pts = _segment_points(start, end, samples)
    reach = np.hypot(pts[..., 0], pts[..., 1]) >= radius
    first = np.where(reach.any(axis=1), reach.argmax(axis=1), samples - 1)
    hit = pts[np.arange(len(start)), first]
    phi = np.arctan2(hit[:, 1], hit[:, 0])
    return reach.any(axis=1) & (phi > exits[0]) & (phi < exits[-1])


def outcome_by_line(outcome: np.ndarray, blocked: np.ndarray,
                    between: np.ndarray | None = None) -> dict[str, dict[str, int]]:
    """Outcome counts of the robots whose straight line is clear and of those whose line the fence blocks; with
    ``between``, the blocked ones split again into those whose line meets the fence between the exits and beside."""
    groups = [("line_clear", ~blocked), ("line_blocked", blocked)]
    if between is not None:
        groups += [("blocked_between_exits", blocked & between), ("blocked_beside_exits", blocked & ~between)]
    return {name: {o: int(((outcome == o) & sel).sum()) for o in ("success", "timeout", "turnover")}
            | {"robots": int(sel.sum())} for name, sel in groups}


def nearest_exit(phi: np.ndarray, exits: np.ndarray) -> np.ndarray:
    """[n] index into ``exits`` (polar angles [rad]) of the opening nearest each polar angle ``phi`` [rad]."""
    return np.abs(wrap_angle(np.asarray(phi)[:, None] - np.asarray(exits)[None, :])).argmin(axis=1)


def fence_band(xy: np.ndarray, radius: float, exits: np.ndarray):
    """Polar radius ``r`` and angle ``phi`` of the points ``xy`` [n, 2], whether each stands within ``AT_FENCE_BAND``
    of the fence ring inside it (``band``), and whether it does so at a polar angle between the first and the last
    opening (``exits``, sorted; ``between``)."""
    r = np.hypot(xy[:, 0], xy[:, 1])
    phi = np.arctan2(xy[:, 1], xy[:, 0])
    band = (r >= radius - AT_FENCE_BAND) & (r < radius)
    return r, phi, band, band & (phi > exits[0]) & (phi < exits[-1])


def end_places(xy: np.ndarray, radius: float, exits: np.ndarray) -> dict:
    """Where robots stand (``xy`` [k, 2]): at the fence between the exits, at it elsewhere (:func:`fence_band`),
    further in, or outside the ring; and the 10/50/90th percentiles of their polar angles [deg] (``None`` without
    robots)."""
    r, phi, band, between = fence_band(xy, radius, exits)
    return {"at_fence_between_exits": int(between.sum()), "at_fence_elsewhere": int((band & ~between).sum()),
            "inside": int((r < radius - AT_FENCE_BAND).sum()), "outside": int((r >= radius).sum()),
            "polar_deg_p10_p50_p90": ([round(float(v), 1) for v in np.degrees(np.percentile(phi, [10, 50, 90]))]
                                      if len(xy) else None)}


WALL_AFTER_S = 20.0  # [s] from when the robots standing at the fence between the exits are sampled
WALL_COLUMNS = ("cmd_into_fence_mps", "cmd_toward_nearer_exit_mps", "vel_into_fence_mps", "vel_toward_nearer_exit_mps")


def wall_velocities(xy: np.ndarray, cmd: np.ndarray, vel: np.ndarray, radius: float, exits: np.ndarray) -> np.ndarray:
    """[k, 4] for the robots of ``xy`` [n, 2] that stand at the fence between the exits (:func:`fence_band`; ``exits``
    sorted, on either side of polar angle 0): the commanded (``cmd`` [n, 2], world
    frame) and realised (``vel`` [n, 2]) planar velocity split into the part into the fence (outward along the ring's
    normal) and the part along it toward the nearer opening (:data:`WALL_COLUMNS`), [m/s]."""
    _, phi, _, sel = fence_band(xy, radius, exits)
    phi = phi[sel]
    normal = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    toward = np.where(np.abs(phi - exits[-1]) < np.abs(phi - exits[0]), 1.0, -1.0)[:, None]
    along = toward * np.stack([-np.sin(phi), np.cos(phi)], axis=1)  # tangent pointing to the nearer opening
    c, v = cmd[sel], vel[sel]
    return np.stack([(c * normal).sum(1), (c * along).sum(1), (v * normal).sum(1), (v * along).sum(1)], axis=1)


def exit_use(exit_index: np.ndarray, exit_time: np.ndarray, exits: np.ndarray,
             groups: dict[str, np.ndarray] | None = None) -> list[dict]:
    """Per opening: how many robots first crossed the fence ring there, when the first and the last did, and the
    rate between the 10th and the 90th percentile of their crossing times [robots/s]; ``groups`` (name -> [n] bool)
    adds the count of each group's robots that used it. ``exit_index`` is -1 for robots that never crossed."""
    out = []
    for k, phi in enumerate(exits):
        sel = exit_index == k
        t = np.sort(exit_time[sel])
        row = {"angle_deg": round(float(np.degrees(phi)), 1), "robots": int(sel.sum()),
               "first_s": float(t[0]) if len(t) else None, "last_s": float(t[-1]) if len(t) else None,
               "rate_p10_p90_per_s": crossing_rate_p10_p90(t)}
        for name, g in (groups or {}).items():
            row[name] = int((sel & g).sum())
        out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/fence_crowd.py", description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="default", help="navigation checkpoint (default: the committed one)")
    parser.add_argument("--loco", default="default",
                        help="locomotion checkpoint (default: the committed one; 'policy': the one the navigation "
                             "checkpoint holds, as a train/nav.py --no-freeze-loco run saves it)")
    parser.add_argument("--n", type=int, default=96)
    parser.add_argument("--seconds", type=float, default=36.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--substeps", type=int, default=4)
    parser.add_argument("--device", default=None)
    parser.add_argument("--max-speed", type=float, default=None,
                        help="every robot's maximum speed [m/s] (default: the scene's target speed, 1 m/s)")
    parser.add_argument("--exits-at", type=float, default=None, metavar="DEG",
                        help="build the fence with its exits centred at +-DEG from +x instead of the committed "
                             "scene's +-30 (same radius, 2 m exits, spawns and goals)")
    parser.add_argument("--guided", action="store_true",
                        help="privileged reference: the policy's target velocity is the shortest way round the fence "
                             "(warpswarm.baselines.GuidedPolicyDriver) instead of the straight line to the goal")
    parser.add_argument("--guide-inflate", type=float, default=0.2, metavar="M",
                        help="with --guided: how far the guide's shortest paths keep from the fence and the exits' "
                             "posts [m] (warpswarm.guidance.GeodesicGuide's inflate; default 0.2, as in training)")
    parser.add_argument("--walk-on", action="store_true",
                        help="robots that reached the finish walk on past it instead of standing on it "
                             "(train/eval.py --finished walk_on)")
    parser.add_argument("--json", required=True)
    parser.add_argument("--plot", default=None)
    args = parser.parse_args(argv)

    import torch

    from warpswarm.baselines import GuidedPolicyDriver
    from warpswarm.checkpoints import DEFAULT_NAV_CHECKPOINT, load_loco_policy, load_nav_policy, resolve_checkpoint
    from warpswarm.evaluate import run_episode, write_json_atomic
    from warpswarm.policies import yaw_frame_to_world
    from warpswarm.rollout import PolicyDriver
    from warpswarm.runs import CheckpointNotFoundError
    from warpswarm.scenes import find_scene, load_scene
    from warpswarm.world import CONTROL_DT, SwarmWorld

    if args.exits_at is None:
        scene = load_scene(find_scene("circular_fence"))
    else:
        from scenes.generate import circular_fence

        try:
            scene = circular_fence(exit_deg=args.exits_at)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    radius = fence_radius(scene)
    if not 1 <= args.n <= scene.max_robots:
        print(f"error: the circular fence spawns 1 to {scene.max_robots} robots, asked for {args.n}", file=sys.stderr)
        return 2
    if not 0.0 <= args.guide_inflate <= 0.8:  # the exits are 2 m wide: more than 0.8 m leaves no way out
        print(f"error: --guide-inflate must be in [0, 0.8] m, got {args.guide_inflate}", file=sys.stderr)
        return 2
    if args.max_speed is not None and not args.max_speed > 0:  # as train/eval.py: 0 stands still, < 0 walks away
        print(f"error: max speed must be positive, got {args.max_speed} m/s", file=sys.stderr)
        return 2
    try:
        nav = load_nav_policy(args.policy)
        # 'policy': the locomotion policy a --no-freeze-loco checkpoint holds beside the navigation one
        loco = load_loco_policy(resolve_checkpoint(args.policy, DEFAULT_NAV_CHECKPOINT) if args.loco == "policy"
                                else args.loco)
    except (CheckpointNotFoundError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    world = SwarmWorld(scene, n_envs=1, robots_per_env=args.n, device=args.device, seed=args.seed,
                       substeps=args.substeps)
    from warpswarm.nav_train import scene_obstacles_xy

    exits = exit_angles(scene)
    spawn_xy = world.spawn_xy.copy()  # environment frame = world frame for the one environment
    blocked = line_blocked(spawn_xy, world.goal_xy, scene_obstacles_xy(scene)[1])
    between = between_exits(spawn_xy, world.goal_xy, radius, exits)
    rows: list[dict] = []
    exit_index = np.full(world.n_robots, -1)  # opening each robot first crossed the fence ring through (-1: not yet)
    exit_time = np.full(world.n_robots, np.nan)
    end_xy = spawn_xy.copy()  # where each robot stands at its last navigation step
    wall_samples: list[np.ndarray] = []  # per navigation step from WALL_AFTER_S on: wall_velocities rows

    class Probe(GuidedPolicyDriver if args.guided else PolicyDriver):
        active = np.ones(world.n_robots, dtype=bool)
        """The robots still in the race: the episode loop sets it before every control step (``~done``)."""

        def navigation_command(self) -> None:
            super().navigation_command()
            xy_all = self.robot.pos[:, :2].cpu().numpy()
            end_xy[:] = xy_all
            crossed = (np.hypot(xy_all[:, 0], xy_all[:, 1]) >= radius) & (exit_index < 0)
            if crossed.any():
                exit_index[crossed] = nearest_exit(np.arctan2(xy_all[crossed, 1], xy_all[crossed, 0]), exits)
                exit_time[crossed] = self.frame * CONTROL_DT
            active = self.active
            if not active.any():
                return
            cmd_yaw = self.cmd_vel_yaw.cpu().numpy()  # one copy to the host per quantity and step
            vel_xy = self.robot.lin_vel[:, :2].cpu().numpy()[active]
            cmd = np.linalg.norm(cmd_yaw, axis=-1)[active]
            vel = np.linalg.norm(vel_xy, axis=-1)
            xy = xy_all[active]
            if self.frame * CONTROL_DT >= WALL_AFTER_S:
                cmd_world = yaw_frame_to_world(torch.from_numpy(cmd_yaw), self.cmd_heading.cpu()).numpy()
                wall_samples.append(wall_velocities(xy, cmd_world[active], vel_xy, radius, exits))
            rows.append({"t_s": round(self.frame * CONTROL_DT, 4), "active": int(active.sum()),
                         "cmd_speed_mean": float(cmd.mean()),
                         "cmd_speed_p10_p50_p90": [float(x) for x in np.percentile(cmd, [10, 50, 90])],
                         "speed_mean": float(vel.mean()), **zone_counts(xy, radius)})

    guide_kw = {"inflate": args.guide_inflate} if args.guided else {}
    driver = Probe(world, loco=loco, nav=nav, seed=args.seed, max_speed=args.max_speed, **guide_kw)
    metrics = run_episode(world, driver, int(round(args.seconds / CONTROL_DT)), progress=True, walk_on=args.walk_on)
    summary = metrics[0].summary(metrics[0].proximity())
    outcome = metrics[0].outcomes()  # the episode's own per-robot outcomes, behind summary["outcomes"]
    by_line = outcome_by_line(outcome, blocked, between)
    use = exit_use(exit_index, exit_time, exits,
                   {"line_clear": ~blocked, "blocked_between_exits": blocked & between,
                    "blocked_beside_exits": blocked & ~between})
    stuck = end_places(end_xy[outcome == "timeout"], radius, exits)
    wall = np.concatenate(wall_samples) if wall_samples else np.zeros((0, 4))
    at_wall = {"after_s": WALL_AFTER_S, "samples": len(wall),
               **{k: (float(wall[:, j].mean()) if len(wall) else None) for j, k in enumerate(WALL_COLUMNS)}}
    later = [r for r in rows if r["t_s"] >= 10.0] or rows
    result = {"config": {"scene": scene.name, "robots": args.n, "policy": args.policy, "loco": args.loco,
                         "seed": args.seed, "seconds": args.seconds, "substeps": args.substeps,
                         "max_speed": args.max_speed,
                         "exits_at_deg": 30.0 if args.exits_at is None else args.exits_at, "guided": args.guided,
                         "guide_inflate_m": args.guide_inflate if args.guided else None,
                         "finished": "walk_on" if args.walk_on else "stay",
                         "device": str(world.device), "fence_radius_m": radius, "at_fence_band_m": AT_FENCE_BAND},
              "outcomes": summary["outcomes"],
              "after_10s": {"cmd_speed_mean": float(np.mean([r["cmd_speed_mean"] for r in later])),
                            "speed_mean": float(np.mean([r["speed_mean"] for r in later])),
                            **{z: float(np.mean([r[z] for r in later])) for z in ZONES}},
              "by_straight_line": by_line, "exits": use, "timeouts_end": stuck,
              "at_fence_between_exits": at_wall, "line_margin_m": LINE_MARGIN,
              "robots": [{"spawn_xy": [round(float(v), 3) for v in spawn_xy[i]], "line_blocked": bool(blocked[i]),
                          "line_meets_fence_between_exits": bool(blocked[i] and between[i]),
                          "outcome": str(outcome[i]), "exit": int(exit_index[i]),
                          "exit_s": None if exit_index[i] < 0 else round(float(exit_time[i]), 3),
                          "end_xy": [round(float(v), 3) for v in end_xy[i]]}
                         for i in range(world.n_robots)],
              "rows": rows}
    write_json_atomic(result, args.json)
    a = result["after_10s"]
    print(f"{summary['outcomes']}; from 10 s on, robots still in the race: commanded {a['cmd_speed_mean']:.2f} m/s, "
          f"moving {a['speed_mean']:.2f} m/s; {a['inside']:.0f} inside, {a['at_fence']:.0f} within "
          f"{AT_FENCE_BAND} m of the fence, {a['outside']:.0f} out of it")
    for name, c in by_line.items():
        print(f"straight line {name.replace('line_', '').replace('_', ' ')}: {c['success']} of {c['robots']} out, "
              f"{c['timeout']} timeouts, {c['turnover']} turned over")
    for e in use:
        rate = "-" if e["rate_p10_p90_per_s"] is None else f"{e['rate_p10_p90_per_s']:.2f}"
        print(f"exit at {e['angle_deg']:+.0f} deg: {e['robots']} robots crossed ({e['blocked_between_exits']} whose "
              f"line meets the fence between the exits), {rate} robots/s between the 10th and 90th percentile")
    if at_wall["samples"]:
        print(f"at the fence between the exits from {WALL_AFTER_S:.0f} s on ({at_wall['samples']} robot-steps): "
              f"commanded {at_wall['cmd_into_fence_mps']:+.2f} m/s into the fence and "
              f"{at_wall['cmd_toward_nearer_exit_mps']:+.2f} along it toward the nearer exit; moving "
              f"{at_wall['vel_into_fence_mps']:+.2f} and {at_wall['vel_toward_nearer_exit_mps']:+.2f}")
    print(f"timeouts at the end: {stuck['at_fence_between_exits']} within {AT_FENCE_BAND} m of the fence between the "
          f"exits, {stuck['at_fence_elsewhere']} of it elsewhere, {stuck['inside']} further in, {stuck['outside']} "
          f"outside it")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from warpswarm.plots import finish_figure

        t = [r["t_s"] for r in rows]
        fig, (ax0, ax1, ax2, ax3) = plt.subplots(1, 4, figsize=(21, 4.0),
                                                 gridspec_kw={"width_ratios": [1, 1, 1.1, 0.8]})
        ax0.plot(t, [r["cmd_speed_mean"] for r in rows], label="commanded (mean)")
        ax0.fill_between(t, [r["cmd_speed_p10_p50_p90"][0] for r in rows],
                         [r["cmd_speed_p10_p50_p90"][2] for r in rows], alpha=0.2, label="commanded 10-90 %")
        ax0.plot(t, [r["speed_mean"] for r in rows], label="realised (mean)")
        ax0.set(xlabel="time [s]", ylabel="planar speed [m/s]", title="robots still in the race")
        ax0.legend(fontsize=8)
        for z in ZONES:
            ax1.plot(t, [r[z] for r in rows], label=z.replace("_", " "))
        for k, e in enumerate(use):  # cumulative crossings of the fence ring per opening
            crossed_at = np.sort(exit_time[exit_index == k])
            if len(crossed_at):
                ax1.step(np.concatenate([[0.0], crossed_at, [args.seconds]]),
                         np.concatenate([[0], np.arange(1, len(crossed_at) + 1), [len(crossed_at)]]), where="post",
                         ls="--", lw=1, label=f"crossed at {e['angle_deg']:+.0f} deg (cumulative)")
        ax1.set(xlabel="time [s]", ylabel="robots", title=f"where they are (fence radius {radius:.1f} m)")
        ax1.legend(fontsize=8)
        for segment in scene.obstacles:
            ax2.plot(segment.center[0], segment.center[1], "s", color="0.4", ms=2)
        for o, color in (("success", "tab:green"), ("timeout", "tab:orange"), ("turnover", "tab:red")):
            for b, marker in ((False, "o"), (True, "x")):
                sel = (outcome == o) & (blocked == b)
                if sel.any():
                    ax2.plot(spawn_xy[sel, 0], spawn_xy[sel, 1], marker, color=color, ms=4, ls="none",
                             label=f"{o}, line {'blocked' if b else 'clear'} ({int(sel.sum())})")
        ax2.set(xlabel="x [m]", ylabel="y [m]", title="spawns by outcome (goal straight ahead, +x)", aspect="equal")
        ax2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
        for segment in scene.obstacles:
            ax3.plot(segment.center[0], segment.center[1], "s", color="0.4", ms=2)
        sel = outcome == "timeout"
        ax3.quiver(spawn_xy[sel, 0], spawn_xy[sel, 1], end_xy[sel, 0] - spawn_xy[sel, 0],
                   end_xy[sel, 1] - spawn_xy[sel, 1], angles="xy", scale_units="xy", scale=1.0, width=0.004,
                   color="tab:orange", alpha=0.6)
        ax3.plot(end_xy[sel, 0], end_xy[sel, 1], "o", color="tab:orange", ms=3, ls="none",
                 label=f"timeout: spawn -> end ({int(sel.sum())})")
        ax3.set(xlabel="x [m]", ylabel="y [m]", title=f"where the timeouts stand at {args.seconds:.0f} s",
                aspect="equal")
        ax3.legend(fontsize=7, loc="lower left")
        layout = ("" if args.exits_at is None else f", exits at +-{args.exits_at:g} deg") + (
            ", guided round the fence (privileged)" if args.guided else "")
        finish_figure(fig, (ax0, ax1, ax2, ax3), f"circular fence{layout}, {args.n} robots, policy {args.policy}",
                      args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
