# SPDX-License-Identifier: Apache-2.0
"""Do locomotion policies fall from the navigation policy's commands alone, without the crowd?
``python benchmarks/loco_command_replay.py --loco default results/policies/loco_go2_gpu_h100_s2_seed4.pt``

Records the locomotion commands (velocity in the yaw frame, yaw rate, heading relative to the robot's yaw) that a
navigation policy gives every robot of a scene while a recording locomotion policy walks them (the circular fence,
96 robots, the committed policies, unless told), then replays each robot's command sequence, open loop, to a robot
walking alone on flat ground (the robots far enough apart never to meet) under each locomotion policy given, and
counts who falls and when. The same policies' turnovers in the scene itself come from ``train/eval.py --loco``.

Prints one line per policy and writes ``--json`` (falls, fall times, the command statistics over all replayed
frames and over the second before each fall).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

MAX_REPLAY_SPEED = 1.5
"""Fastest command the navigation policy gives [m/s] (Supp. Table 1's top maximum speed): sets the spacing."""


def record_commands(scene, n: int, seconds: float, *, nav: str, loco: str, seed: int, substeps: int,
                    device: str = "cpu", progress: bool = True, max_speed: float | None = None) -> dict:
    """Run ``nav`` + ``loco`` in ``scene`` (a loaded :class:`warpswarm.scenes.Scene`) for ``seconds`` and return the per-frame commands ([frames, n, ...]
    arrays) and which robots turned over in the scene (and when). ``max_speed``: every robot's maximum speed
    [m/s] (default the scene's target speed, as ``train/eval.py``)."""
    import numpy as np
    from tqdm import tqdm

    from warpswarm.policies import wrap_angle
    from warpswarm.rollout import PolicyDriver
    from warpswarm.world import CONTROL_DT, SwarmWorld

    world = SwarmWorld(scene, robots_per_env=n, device=device, seed=seed, substeps=substeps)
    driver = PolicyDriver.from_checkpoints(world, nav=nav, loco=loco, seed=seed, max_speed=max_speed)
    frames = int(round(seconds / CONTROL_DT))
    vel, yaw_rate, rel_heading = [], [], []
    turned = np.full(n, -1.0)
    for k in tqdm(range(frames), desc=f"recording {scene.name} x{n}", unit="frame", disable=not progress):
        driver.act()
        vel.append(driver.cmd_vel_yaw.cpu().numpy().copy())
        yaw_rate.append(driver.cmd_yaw_rate.cpu().numpy().copy())
        rel_heading.append(wrap_angle(driver.cmd_heading - driver.robot.yaw).cpu().numpy().copy())
        world.step()
        over = world.turned_over() & (turned < 0)
        turned[over] = (k + 1) * CONTROL_DT
    return {"vel_yaw": np.asarray(vel), "yaw_rate": np.asarray(yaw_rate), "rel_heading": np.asarray(rel_heading),
            "turned_over_at_s": turned}


def replay(commands: dict, loco: str, *, seed: int, substeps: int, device: str = "cpu",
           progress: bool = True) -> dict:
    """Replay each recorded robot's commands to a lone robot under ``loco`` (through
    :meth:`warpswarm.rollout.PolicyDriver.locomotion_step`, as every rollout walks); returns the falls, each robot's
    fall time (-1: none) and its net distance from where it started [m] (a fallen robot's from where it was reset)."""
    import numpy as np
    import torch
    from tqdm import tqdm

    from warpswarm.rollout import PolicyDriver, foot_positions
    from warpswarm.world import CONTROL_DT, SwarmWorld

    frames, n = commands["yaw_rate"].shape
    seconds = frames * CONTROL_DT
    # two robots walking straight at each other at full speed for the whole replay never meet
    spacing = 2.0 * MAX_REPLAY_SPEED * seconds + 2.0
    world = SwarmWorld(None, robots_per_env=n, device=device, grid_spacing=spacing, seed=seed, substeps=substeps)
    driver = PolicyDriver.from_checkpoints(world, loco=loco, seed=seed)
    driver.gait.reset(random_phase=True, foot_pos=foot_positions(world))
    r = driver.robot
    fell_at = np.full(n, -1.0)
    start_xy = r.pos[:, :2].cpu().numpy().copy()
    t0 = time.perf_counter()
    for k in tqdm(range(frames), desc=f"replaying under {Path(loco).name}", unit="frame", disable=not progress):
        driver.cmd_vel_yaw = torch.as_tensor(commands["vel_yaw"][k], device=driver.device)
        driver.cmd_yaw_rate = torch.as_tensor(commands["yaw_rate"][k], device=driver.device)
        driver.cmd_heading = r.yaw + torch.as_tensor(commands["rel_heading"][k], device=driver.device)
        driver.locomotion_step()
        world.step()
        over = world.turned_over() & (fell_at < 0)
        if over.any():
            fell_at[over] = (k + 1) * CONTROL_DT
            world.reset_robots(np.flatnonzero(over))  # back on its feet, no longer counted
            driver.reset(over)
    net = np.linalg.norm(r.pos[:, :2].cpu().numpy() - start_xy, axis=-1)
    return {"falls": int((fell_at >= 0).sum()), "fell_at_s": fell_at, "net_distance_m": net,
            "wall_s": round(time.perf_counter() - t0, 1)}


def command_stats(commands: dict, mask) -> dict:
    """Means and 95th percentiles of speed, |yaw rate|, |relative heading| and the per-frame speed change over the
    (frame, robot) samples in ``mask`` [frames, n]."""
    import numpy as np

    from warpswarm.world import CONTROL_DT

    speed = np.linalg.norm(commands["vel_yaw"], axis=-1)
    change = np.zeros_like(speed)
    change[1:] = np.linalg.norm(np.diff(commands["vel_yaw"], axis=0), axis=-1) / CONTROL_DT
    sideways = np.abs(commands["vel_yaw"][..., 1])
    out = {"samples": int(mask.sum())}
    for name, x in (("speed_mps", speed), ("sideways_mps", sideways), ("abs_yaw_rate_radps", np.abs(commands["yaw_rate"])),
                    ("abs_rel_heading_rad", np.abs(commands["rel_heading"])), ("command_change_mps2", change)):
        v = x[mask]
        out[name] = {"mean": round(float(v.mean()), 3), "p95": round(float(np.percentile(v, 95)), 3)} if v.size else None
    return out


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    from warpswarm.runs import CheckpointNotFoundError
    from warpswarm.world import CONTROL_DT

    p = argparse.ArgumentParser(prog="benchmarks/loco_command_replay.py", description=__doc__.splitlines()[0])
    p.add_argument("--loco", nargs="+", required=True, help="locomotion checkpoints to replay under ('default' ok)")
    p.add_argument("--scene", default="circular_fence")
    p.add_argument("--n", type=int, default=96)
    p.add_argument("--seconds", type=float, default=20.0, help="recorded and replayed time [s]")
    p.add_argument("--nav", default="default", help="navigation checkpoint that gives the commands")
    p.add_argument("--record-loco", default="default", help="locomotion checkpoint walking the recording")
    p.add_argument("--max-speed", type=float, help="every robot's maximum speed in the recording [m/s] (default: "
                   "the scene's target speed)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--substeps", type=int, default=4)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", help="write the results here")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    if a.seconds <= 0 or a.n < 1:
        p.error("need --seconds > 0 and --n >= 1")
    if a.max_speed is not None and not 0 < a.max_speed <= MAX_REPLAY_SPEED:
        p.error(f"--max-speed must lie in (0, {MAX_REPLAY_SPEED:g}] m/s (the replay's spacing assumes it)")
    from warpswarm.scenes import SceneError, find_scene, load_scene

    try:
        from warpswarm.checkpoints import load_loco_policy, load_nav_policy

        for ckpt in (*a.loco, a.record_loco):
            load_loco_policy(ckpt)  # a missing file stops here, before minutes of recording
        load_nav_policy(a.nav)
        scene = load_scene(find_scene(a.scene))
        if a.n > scene.max_robots:
            raise SceneError(f"scene {scene.name!r} can spawn at most {scene.max_robots} robots, asked for {a.n}")
    except (CheckpointNotFoundError, FileNotFoundError, SceneError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cmds = record_commands(scene, a.n, a.seconds, nav=a.nav, loco=a.record_loco, seed=a.seed,
                           substeps=a.substeps, device=a.device, progress=not a.no_progress, max_speed=a.max_speed)
    frames = cmds["yaw_rate"].shape[0]
    in_scene = int((cmds["turned_over_at_s"] >= 0).sum())
    print(f"recorded {a.scene} x{a.n}, {a.seconds:g} s under {a.record_loco}: {in_scene} turned over in the scene")
    result = {"config": {**{k: v for k, v in vars(a).items() if k not in ("json", "no_progress")},
                         "date": time.strftime("%Y-%m-%d")},
              "recording": {"turned_over": in_scene,
                            "turned_over_at_s": [round(float(t), 3) for t in cmds["turned_over_at_s"]],
                            "commands": command_stats(cmds, np.ones((frames, a.n), dtype=bool))},
              "replays": {}}
    for ckpt in a.loco:
        out = replay(cmds, ckpt, seed=a.seed, substeps=a.substeps, device=a.device, progress=not a.no_progress)
        before = np.zeros((frames, a.n), dtype=bool)  # the second before each fall
        for i, t in enumerate(out["fell_at_s"]):
            if t >= 0:
                k = int(round(t / CONTROL_DT))
                before[max(0, k - int(round(1.0 / CONTROL_DT))):k, i] = True
        result["replays"][ckpt] = {"falls": out["falls"], "robots": a.n, "wall_s": out["wall_s"],
                                   "fell_at_s": sorted(round(float(t), 3) for t in out["fell_at_s"] if t >= 0),
                                   "commands_before_falls": command_stats(cmds, before)}
        print(f"{ckpt}: {out['falls']} of {a.n} fall alone under the recorded commands ({out['wall_s']} s)")
    if a.json:
        from warpswarm.evaluate import write_json_atomic

        write_json_atomic(result, a.json)
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
