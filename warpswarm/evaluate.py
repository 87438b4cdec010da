# SPDX-License-Identifier: Apache-2.0
"""Swarm navigation evaluation: ``python train/eval.py --scene circular_fence --n 24 --policy CKPT --json out.json
--plot out.png`` (or ``--controller NAME``, one of :data:`warpswarm.baselines.CONTROLLERS`).

The scene runs to its horizon (or ``--seconds``). ``--seeds K`` runs K independent episodes side by side as K
environments of one world; environment ``e`` samples its spawns and goals with the generator ``(seed, e)``, so seed
``e`` of a run is the same episode whatever K is. Robots are not reset after success: they stop being counted
(:mod:`warpswarm.metrics` gives every definition); the navigation policy keeps steering them to their goal point and
a baseline controller stops them, so they stand on the finish line, or with ``--finished walk-on`` they walk on past
it along their course, out of the way of the robots behind them. The run stops early once every robot has succeeded
or turned over.
The JSON holds one :func:`warpswarm.metrics.summarize` dict per seed and their aggregate; the PNG shows the
completion curves and the minimum robot–robot and robot–obstacle distances with the paper's safety lines.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from warpswarm.metrics import (
    OBSTACLE_SAFETY_DISTANCE,
    ROBOT_SAFETY_DISTANCE,
    EpisodeMetrics,
    EpisodeRecord,
)


FINISHED_MODES = ("stay", "walk_on")
"""What a robot does after reaching its goal region (:func:`evaluate`'s ``finished``)."""


class EvalError(ValueError):
    """An evaluation that cannot run as asked (unknown scene or controller, too many robots, missing checkpoint)."""


@dataclass
class EpisodeSnapshots:
    """Where and how often :func:`record_episode` saves the running episode, so that a killed evaluation (a long
    maze episode, a machine taken back) continues from the last snapshot instead of frame 0.

    Attributes:
        path: the snapshot file (written atomically: temporary file + rename); the caller removes it once the
            result is written.
        key: what the episode is (scene, robots, method, the policies' file digests, seeds, ...); a snapshot with
            another key is refused.
        every_s: wall-clock seconds between snapshots.
        resumed_frame: set by :func:`record_episode`: the frame it continued from (0 for a fresh episode).
        earlier_wall_s: set by :func:`record_episode`: wall-clock seconds spent on the episode before this process.
    """

    path: Path
    key: dict
    every_s: float = 300.0
    resumed_frame: int = 0
    earlier_wall_s: float = 0.0


def _save_snapshot(snap: EpisodeSnapshots, world, driver, k: int, payload: dict, done, wall_s: float) -> None:
    import torch

    from warpswarm.checkpoints import world_state_to_tensors
    from warpswarm.runs import torch_save_atomic

    torch_save_atomic({"key": snap.key, "frame": k, **_to_tensors(payload), "done": torch.from_numpy(done.copy()),
                       "wall_s": wall_s, "world": world_state_to_tensors(world), "driver": driver.state_dict()},
                      snap.path)


def _to_tensors(x):
    import torch

    if isinstance(x, dict):
        return {k: _to_tensors(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_to_tensors(v) for v in x]
    return torch.from_numpy(np.ascontiguousarray(x)) if isinstance(x, np.ndarray) else x


def _load_snapshot(snap: EpisodeSnapshots, world, driver, done, frames: int) -> tuple[int, dict]:
    """Restore ``snap.path`` into the world, the driver and ``done``; returns (the frame to continue at, the file)."""
    import torch

    from warpswarm.checkpoints import world_state_from_tensors

    saved = torch.load(snap.path, map_location="cpu", weights_only=True)
    if saved["key"] != snap.key:
        diff = sorted(k for k in set(saved["key"]) | set(snap.key) if saved["key"].get(k) != snap.key.get(k))
        raise EvalError(f"snapshot {snap.path} is of another episode (differs in {', '.join(diff)}); "
                        "delete it to start afresh")
    k = int(saved["frame"])
    if k > frames:
        raise EvalError(f"snapshot {snap.path} is at frame {k}, past this horizon of {frames} frames")
    world_state_from_tensors(world, saved["world"])
    driver.load_state_dict(saved["driver"])
    done[:] = saved["done"].numpy()
    snap.resumed_frame, snap.earlier_wall_s = k, float(saved["wall_s"])
    return k, saved


def _episode_loop(world, driver, frames: int, on_frame, *, progress: bool, stop_when_done: bool,
                  snapshots: EpisodeSnapshots | None, done: np.ndarray, first: int, payload,
                  walk_on: bool = False) -> int:
    """Step frames ``first .. frames - 1`` (``on_frame(k)`` after each), snapshot ``payload()`` on the way; returns
    the number of frames the episode has when it stops. With ``walk_on`` a robot that reaches its goal region walks
    on past it (:meth:`SwarmWorld.walk_on`, :attr:`PolicyDriver.finished`) instead of stopping there."""
    import torch
    from tqdm import tqdm

    n = world.n_robots
    last = frames
    t0 = last_save = time.perf_counter()
    bar = tqdm(range(first, frames), desc="evaluating", unit="frame", disable=not progress, leave=False,
               initial=first, total=frames)
    for k in bar:
        if hasattr(driver, "active"):
            driver.active = ~done
        driver.act()
        world.step()
        now_done = on_frame(k)
        fresh = now_done & ~done
        if walk_on and fresh.any():
            arrived = fresh & world.reached_goal()
            world.walk_on(arrived)
            arrived = torch.as_tensor(arrived, device=driver.device)
            driver.finished = arrived if driver.finished is None else driver.finished | arrived
        done |= now_done
        if progress and k % 30 == 0:
            bar.set_postfix(done=f"{int(done.sum())}/{n}")
        if stop_when_done and done.all():
            last = k + 1
            break
        now = time.perf_counter()
        if snapshots is not None and now - last_save >= snapshots.every_s:
            _save_snapshot(snapshots, world, driver, k + 1, payload(k + 1), done,
                           snapshots.earlier_wall_s + now - t0)
            last_save = time.perf_counter()
    bar.close()
    return last


def _frame_of(world) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rs = world.robot_state
    return rs.pos.numpy()[:, :2], rs.rpy.numpy(), rs.lin_vel.numpy()[:, :2], world.reached_goal()


def record_episode(world, driver, frames: int, *, progress: bool = True, stop_when_done: bool = True,
                   snapshots: EpisodeSnapshots | None = None, walk_on: bool = False) -> EpisodeRecord:
    """Step ``world`` under ``driver`` for up to ``frames`` control steps and record every frame.

    Args:
        world: a freshly built :class:`warpswarm.world.SwarmWorld`.
        driver: a :class:`warpswarm.rollout.PolicyDriver` (or :class:`warpswarm.baselines.ControllerDriver`).
        frames: horizon in 60 Hz control steps.
        progress: show a tqdm bar over the frames.
        stop_when_done: stop once every robot has succeeded or turned over.
        snapshots: save the episode (with every recorded frame) every ``snapshots.every_s`` seconds and continue from
            ``snapshots.path`` when it exists (:class:`EpisodeSnapshots`); :func:`run_episode` keeps only the
            metrics, and its snapshots stay small.
        walk_on: robots that reach their goal region walk on past it (:meth:`SwarmWorld.walk_on`) instead of
            stopping on the finish line, where they would stand in the way of the robots behind them.

    Returns:
        The :class:`EpisodeRecord` (obstacles from the world's scenes).
    """
    from warpswarm.nav_train import scene_obstacles_xy
    from warpswarm.world import CONTROL_DT

    n = world.n_robots
    arrays = {"pos": np.zeros((frames, n, 2)), "rpy": np.zeros((frames, n, 3)), "vel": np.zeros((frames, n, 2)),
              "in_goal": np.zeros((frames, n), dtype=bool)}
    done = np.zeros(n, dtype=bool)
    first = 0
    if snapshots is not None and Path(snapshots.path).is_file():
        first, saved = _load_snapshot(snapshots, world, driver, done, frames)
        if "frames" not in saved:
            raise EvalError(f"snapshot {snapshots.path} holds metrics, not the frames a record needs")
        for name, a in arrays.items():
            a[:first] = saved["frames"][name].numpy()

    def on_frame(k: int) -> np.ndarray:
        pos, rpy, vel, in_goal = _frame_of(world)
        arrays["pos"][k], arrays["rpy"][k], arrays["vel"][k], arrays["in_goal"][k] = pos, rpy, vel, in_goal
        return in_goal | world.turned_over()

    def payload(k: int) -> dict:
        # the recorded frames hold float32 simulator values: float32 here loses nothing and halves the file
        return {"frames": {name: a[:k].astype(np.float32 if a.dtype == np.float64 else a.dtype)
                           for name, a in arrays.items()}}

    last = _episode_loop(world, driver, frames, on_frame, progress=progress, stop_when_done=stop_when_done,
                         snapshots=snapshots, done=done, first=first, payload=payload, walk_on=walk_on)
    geometry = [scene_obstacles_xy(s) for s in world.scenes]
    horizon = frames * CONTROL_DT
    a = arrays
    return EpisodeRecord(t=(np.arange(last) + 1) * CONTROL_DT, pos=a["pos"][:last], rpy=a["rpy"][:last],
                         vel=a["vel"][:last], in_goal=a["in_goal"][:last], robot_env=world.layout.robot_env,
                         cylinders=[g[0] for g in geometry], boxes=[g[1] for g in geometry], horizon=horizon)


def run_episode(world, driver, frames: int, *, progress: bool = True, stop_when_done: bool = True,
                snapshots: EpisodeSnapshots | None = None, walk_on: bool = False) -> list[EpisodeMetrics]:
    """Step ``world`` under ``driver`` like :func:`record_episode`, gathering each environment's metrics as it goes
    (:class:`warpswarm.metrics.EpisodeMetrics`) instead of recording the trajectories.

    Its snapshots hold the metrics' state, a few MB where a recorded 512-robot maze episode's frames take 200 MB;
    a snapshot :func:`record_episode` wrote (with the frames) is taken up too: its frames are fed to the metrics.

    Returns:
        One :class:`EpisodeMetrics` per environment (environment ``e``'s robots, in order, renumbered 0).
    """
    from warpswarm.nav_train import scene_obstacles_xy
    from warpswarm.world import CONTROL_DT

    n = world.n_robots
    env = np.asarray(world.layout.robot_env)
    geometry = [scene_obstacles_xy(s) for s in world.scenes]
    sel = [np.flatnonzero(env == e) for e in range(len(geometry))]
    metrics = [EpisodeMetrics(np.zeros(s.size, dtype=np.int64), [g[0]], [g[1]], dt=CONTROL_DT,
                              horizon=frames * CONTROL_DT) for s, g in zip(sel, geometry, strict=True)]

    def feed(pos, rpy, vel, in_goal) -> None:
        for s, m in zip(sel, metrics, strict=True):
            m.add(pos[s], rpy[s], vel[s], in_goal[s])

    done = np.zeros(n, dtype=bool)
    first = 0
    if snapshots is not None and Path(snapshots.path).is_file():
        first, saved = _load_snapshot(snapshots, world, driver, done, frames)
        if "metrics" in saved:
            for m, state in zip(metrics, saved["metrics"], strict=True):
                m.load_state_dict(state)
        else:  # written by record_episode: feed its frames
            from tqdm import tqdm

            f = {name: saved["frames"][name].numpy() for name in ("pos", "rpy", "vel", "in_goal")}
            for k in tqdm(range(first), desc="metrics of the snapshot's frames", unit="frame", disable=not progress,
                          leave=False):
                feed(f["pos"][k], f["rpy"][k], f["vel"][k], f["in_goal"][k])
        del saved

    def on_frame(k: int) -> np.ndarray:
        frame = _frame_of(world)
        feed(*frame)  # EpisodeMetrics.add takes the float32 values to float64, as the recorded arrays hold them
        return frame[3] | world.turned_over()

    _episode_loop(world, driver, frames, on_frame, progress=progress, stop_when_done=stop_when_done,
                  snapshots=snapshots, done=done, first=first,
                  payload=lambda k: {"metrics": [m.state_dict() for m in metrics]}, walk_on=walk_on)
    return metrics


def _aggregate(per_seed: list[dict]) -> dict:
    """Mean (and, where defined for every seed, min/max) of the numeric per-seed metrics; outcome counts summed."""
    out = {"seeds": len(per_seed), "outcomes": {}}
    for key in per_seed[0]["outcomes"]:
        out["outcomes"][key] = int(sum(s["outcomes"][key] for s in per_seed))
    for key, value in per_seed[0].items():
        if key == "outcomes" or isinstance(value, (dict, list, str)):
            continue
        values = [s[key] for s in per_seed]
        defined = [v for v in values if v is not None]
        out[f"{key}_mean"] = float(np.mean(defined)) if defined else None
        out[f"{key}_defined_in"] = len(defined)
    return out


def evaluate(scene_name: str, n: int, *, policy: str | None = None, controller: str | None = None,
             loco: str | None = "default", seeds: int = 1, seconds: float | None = None, device: str | None = None,
             seed: int = 0, progress: bool = True, max_speed: float | None = None,
             supersample: int | None = None, ppo: str | None = None, snapshot: str | Path | None = None,
             snapshot_every_s: float = 300.0, substeps: int = 4, finished: str = "stay") -> dict:
    """Run the evaluation (module doc) and return ``{"config", "per_seed", "aggregate", "traces"}``.

    ``substeps``: physics steps per 60 Hz frame (the trainers' ``--sim.substeps``).
    ``finished``: what a robot does once it reached its goal region: ``"stay"`` (the default, every committed
    result): the navigation policy keeps steering it to its goal point and a baseline controller stops it, so
    finished robots stand on the finish line; ``"walk_on"``: it walks on past it along its course
    (:meth:`SwarmWorld.walk_on`).

    ``traces`` holds per seed the completion curve and minimum-distance traces (numpy arrays, for the plot).
    With ``snapshot`` the running episode is saved there every ``snapshot_every_s`` s and continued from it when the
    file exists (:class:`EpisodeSnapshots`); the caller removes it once the result is written.

    Raises:
        EvalError: unknown scene or controller, too many robots, missing checkpoint, or both/neither of ``policy``
            and ``controller`` given (neither runs the straight target velocity).
    """
    from warpswarm.baselines import ControllerDriver, check_controller_name, make_controller
    from warpswarm.rollout import PolicyDriver
    from warpswarm.runs import CheckpointNotFoundError
    from warpswarm.scenes import SceneError, find_scene, load_scene
    from warpswarm.world import CONTROL_DT, SwarmWorld, WorldError

    if sum(x is not None for x in (policy, controller, ppo)) > 1:
        raise EvalError("give one of a navigation policy, a PPO checkpoint or a controller")
    if controller is not None:
        try:
            check_controller_name(controller)
        except ValueError as e:
            raise EvalError(str(e)) from None
    if finished not in FINISHED_MODES:
        raise EvalError(f"unknown finished mode {finished!r}; choose one of {', '.join(FINISHED_MODES)}")
    if seeds < 1 or n < 1:
        raise EvalError(f"need at least one seed and one robot, got seeds={seeds}, n={n}")
    if max_speed is not None and not max_speed > 0:
        raise EvalError(f"max speed must be positive, got {max_speed} m/s")
    try:
        scene = load_scene(find_scene(scene_name))
    except (SceneError, FileNotFoundError) as e:
        raise EvalError(str(e)) from e
    if n > scene.max_robots:
        raise EvalError(f"scene {scene.name!r} can spawn at most {scene.max_robots} robots, asked for {n}")
    try:
        from warpswarm.checkpoints import load_loco_policy, load_nav_policy

        nav_policy = load_nav_policy(policy) if policy is not None else None
        loco_policy = load_loco_policy(loco) if loco not in (None, "none") else None
        if ppo is not None:
            from warpswarm.ppo import load_ppo_actor

            ppo_actor, ppo_config = load_ppo_actor(ppo)
    except (CheckpointNotFoundError, FileNotFoundError) as e:
        raise EvalError(str(e)) from e
    horizon = float(seconds) if seconds is not None else scene.horizon
    if not horizon > 0:
        raise EvalError(f"the horizon must be > 0 s, got {horizon}")
    try:
        world = SwarmWorld(scene, n_envs=seeds, robots_per_env=n, device=device, seed=seed, substeps=substeps)
    except WorldError as e:
        raise EvalError(str(e)) from e
    method = f"policy:{policy}" if policy else f"ppo:{ppo}" if ppo else f"controller:{controller or 'straight'}"
    if policy is not None or ppo is not None:
        sensor = None
        if supersample is not None:
            import dataclasses

            from warpswarm.camera import POLICY_CAMERA
            from warpswarm.rollout import make_sensor

            sensor = make_sensor(world, dataclasses.replace(POLICY_CAMERA, supersample=int(supersample)))
        if ppo is not None:
            from warpswarm.ppo import PPODriver

            driver = PPODriver.from_config(world, ppo_actor, ppo_config, loco=loco_policy, sensor=sensor, seed=seed,
                                           max_speed=max_speed)
        else:
            driver = PolicyDriver(world, loco=loco_policy, nav=nav_policy, seed=seed, max_speed=max_speed,
                                  sensor=sensor)
    else:
        driver = ControllerDriver(world, make_controller(controller or "straight", world), loco=loco_policy,
                                  seed=seed, max_speed=max_speed)
    # what the episode is: the head of the result's config and of a snapshot's key
    episode = {"scene": scene.name, "robots": n, "method": method, "loco": loco, "seeds": seeds, "seed": seed,
               "max_speed": max_speed, "horizon_s": horizon}
    if substeps != 4:  # named only when not the default, so that snapshots and results from before still match
        episode["substeps"] = substeps
    if finished != "stay":  # likewise named only when not the default
        episode["finished"] = finished
    snaps = None
    if snapshot is not None:
        from warpswarm.checkpoints import DEFAULT_LOCO_CHECKPOINT, DEFAULT_NAV_CHECKPOINT, resolve_checkpoint
        from warpswarm.export import file_sha256

        policy_file = resolve_checkpoint(policy, DEFAULT_NAV_CHECKPOINT) if policy else ppo
        loco_file = None if loco in (None, "none") else resolve_checkpoint(loco, DEFAULT_LOCO_CHECKPOINT)
        key = {**episode, "supersample": supersample,
               # the files' contents, not only their names: a retrained checkpoint at the same path is another episode
               "policy_sha256": None if policy_file is None else file_sha256(policy_file),
               "loco_sha256": None if loco_file is None else file_sha256(loco_file)}
        snaps = EpisodeSnapshots(path=Path(snapshot), key=key, every_s=float(snapshot_every_s))
    t0 = time.perf_counter()
    metrics = run_episode(world, driver, int(round(horizon / CONTROL_DT)), progress=progress, snapshots=snaps,
                          walk_on=finished == "walk_on")
    wall = time.perf_counter() - t0 + (snaps.earlier_wall_s if snaps is not None else 0.0)
    per_seed, traces = [], []
    for e, m in enumerate(metrics):
        prox = m.proximity()
        summary = m.summary(prox)
        summary["seed"] = [seed, e]
        per_seed.append(summary)
        t, share = m.progress_curve()
        traces.append({"t": t, "share": share, "min_robot": prox.min_robot_distance,
                       "min_obstacle": prox.min_obstacle_distance, "event_frames": m.event_frames()})
    from warpswarm.bench import device_name

    config = {**episode, "device": str(world.device), "card": device_name(str(world.device)),
              "date": time.strftime("%Y-%m-%d"), "wall_s": round(wall, 2),
              "sim_frames_per_s": round(metrics[0].frames / wall, 1) if wall > 0 else None}
    if snaps is not None and snaps.resumed_frame:
        config["resumed_at_frame"] = snaps.resumed_frame  # wall_s counts every process of the episode
    load = world.constraint_load(reset=False)
    if load is not None:  # MuJoCo-Warp: how full its constraint buffers got (this process's share of the episode)
        config["constraint_rows_peak_share"] = round(float(load["nefc_peak"].max() / load["njmax"]), 4)
        config["overflow_worlds"] = int(load["overflow"].sum())
    return {"config": config, "per_seed": per_seed, "aggregate": _aggregate(per_seed), "traces": traces}


def write_json_atomic(obj: dict, path: str | Path) -> None:
    """Write ``obj`` as JSON via a temporary file in the same folder and ``os.replace`` (no half-written file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def plot_evaluation(result: dict, path: str | Path) -> None:
    """Completion curves and minimum robot/obstacle distance traces (one line per seed) with the safety lines.

    Written to a temporary file and renamed, like the JSON.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = result["config"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    traces = result["traces"]
    for e, tr in enumerate(traces):
        # the episodes of one evaluation share its --seed; name it (an index alone read as the seed)
        label = f"seed {cfg.get('seed', 0)}" + (f", episode {e}" if len(traces) > 1 else "")
        axes[0].plot(tr["t"], 100.0 * tr["share"], label=label)
        axes[1].plot(tr["t"], tr["min_robot"], label=label)
        axes[2].plot(tr["t"], tr["min_obstacle"], label=label)
    axes[0].set_ylabel("robots completed [%]")
    axes[0].set_ylim(-2, 102)
    axes[0].set_title(f"{cfg['scene']}, {cfg['robots']} robots, {cfg['method']}", fontsize=9)
    axes[1].axhline(ROBOT_SAFETY_DISTANCE, color="k", ls="--", lw=1, label=f"{ROBOT_SAFETY_DISTANCE} m")
    axes[1].set_ylabel("min robot-robot distance [m]")
    axes[1].set_title("nearest robot (centre to centre)", fontsize=9)
    axes[2].axhline(OBSTACLE_SAFETY_DISTANCE, color="k", ls="--", lw=1, label=f"{OBSTACLE_SAFETY_DISTANCE} m")
    axes[2].set_ylabel("min robot-obstacle distance [m]")
    axes[2].set_title("nearest obstacle (centre to surface)", fontsize=9)
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    from warpswarm.plots import save_figure

    save_figure(fig, path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point (``train/eval.py``); returns the exit status (2 on a bad request, nothing written)."""
    parser = argparse.ArgumentParser(prog="python train/eval.py", allow_abbrev=False, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", required=True, help="scene name (python -m warpswarm.scenes list) or .usda path")
    parser.add_argument("--n", type=int, default=None, help="robots per episode (default: the scene's default)")
    method = parser.add_mutually_exclusive_group()
    method.add_argument("--policy", default=None,
                        help="navigation checkpoint (default, without --controller: the committed policy)")
    method.add_argument("--controller", default=None,
                        help="baseline: straight, flocking, depth_bins or queue; or the privileged, map-aware "
                             "references geodesic, geodesic_flocking and geodesic_queue (shortest-path targets)")
    method.add_argument("--ppo", default=None,
                        help="PPO baseline checkpoint (train/ppo.py: runs/NAME/checkpoints/model_latest.pt)")
    parser.add_argument("--loco", default="default",
                        help="locomotion checkpoint (default: the committed policy; none: robots hold the stance)")
    parser.add_argument("--seeds", type=int, default=1, help="independent episodes (environments of one world)")
    parser.add_argument("--camera-supersample", type=int, default=None,
                        help="rays per pixel side of the policy's camera (default: POLICY_CAMERA's 4)")
    parser.add_argument("--seed", type=int, default=0, help="base seed of the spawn sampler")
    parser.add_argument("--seconds", type=float, default=None, help="horizon [s] (default: the scene's)")
    parser.add_argument("--json", required=True, help="summary JSON output")
    parser.add_argument("--plot", required=True, help="PNG output")
    parser.add_argument("--device", default=None, help="Warp device (default: the GPU when there is one)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--substeps", type=int, default=4, help="physics substeps per 60 Hz frame")
    parser.add_argument("--finished", default="stay", choices=("stay", "walk-on"),
                        help="what robots that reached their goal region do: stay (default: the policy keeps "
                             "steering them to their goal point on the finish line, a controller stops them "
                             "there) or walk on past it along their course")
    parser.add_argument("--snapshot", default=None,
                        help="save the running episode to this file and continue from it when it exists "
                             "(removed once the JSON is written)")
    parser.add_argument("--snapshot-every", type=float, default=300.0, help="seconds between snapshots")
    parser.add_argument("--max-speed", type=float, default=None,
                        help="every robot's maximum speed [m/s], the navigation policy's speed input (default: the "
                             "scene's target speed; training samples 0.51-1.5)")
    args = parser.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    n = args.n
    if n is None:
        try:
            from warpswarm.scenes import SceneError, find_scene, load_scene

            n = load_scene(find_scene(args.scene)).default_robots
        except (SceneError, FileNotFoundError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    try:
        chosen = args.policy is not None or args.controller is not None or args.ppo is not None
        policy = args.policy if chosen else "default"
        result = evaluate(args.scene, n, policy=policy, controller=args.controller, loco=args.loco,
                          seeds=args.seeds, seconds=args.seconds, device=args.device, seed=args.seed,
                          progress=not args.no_progress, supersample=args.camera_supersample, ppo=args.ppo,
                          snapshot=args.snapshot, snapshot_every_s=args.snapshot_every, substeps=args.substeps,
                          finished=args.finished.replace("-", "_"), max_speed=args.max_speed)
    except EvalError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    report = {k: result[k] for k in ("config", "per_seed", "aggregate")}
    write_json_atomic(report, args.json)
    plot_evaluation(result, args.plot)
    if args.snapshot:
        Path(args.snapshot).unlink(missing_ok=True)
    agg = result["aggregate"]
    rate = agg.get("success_rate_mean")
    print(f"{result['config']['scene']} x{n} ({result['config']['method']}, {args.seeds} seed(s)): "
          f"outcomes {agg['outcomes']}, success rate {'n/a' if rate is None else f'{rate:.3f}'}, "
          f"min robot distance {_fmt(agg.get('min_robot_distance_m_mean'))} m, "
          f"robot collisions {_fmt(agg.get('robot_collisions_mean'))}")
    print(f"wrote {args.json} and {args.plot}")
    return 0


def _fmt(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"
