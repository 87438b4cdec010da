# SPDX-License-Identifier: Apache-2.0
"""Locomotion evaluation: ``python train/loco.py --eval CKPT``.

Drives the robots for ``seconds`` at commanded 0.5, 1.0 and 1.5 m/s forward, sideways and turning (forward at that
speed with a yaw rate of speed / 1.5 rad/s, see :data:`CONDITIONS`) and reports, per condition, the velocity tracking
RMSE (realised trunk velocity in the yaw frame vs the command, after a 2 s settling time), the yaw-rate error, the
number of falls (roll or pitch beyond 0.5 rad or trunk below 0.15 m; a fallen robot is counted once and reset), the
RMSE split into the mean velocity's offset from the command (bias) and the spread around it (fluctuation, itself
split into the robots' own mean velocities differing from each other and each robot's sway around its own mean), and
the joint-torque RMS (PD torque ``kp (q_target - q) - kd qd`` clipped to the effort limits), as JSON, plus a plot
of commanded vs realised velocity. Each robot starts at its own random gait phase (the gait frequency follows the
command speed, so it is the same for all), so that the robots are distinct samples, not one replayed trajectory.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import torch
import warp as wp

SPEEDS = (0.5, 1.0, 1.5)
CONDITIONS = {
    "forward": lambda s: (s, 0.0, 0.0),
    "sideways": lambda s: (0.0, s, 0.0),
    "turning": lambda s: (s, 0.0, s / 1.5),
}
"""Command (vx, vy [m/s] in the yaw frame, yaw rate [rad/s]) per condition and speed."""

SETTLE = 2.0
"""Seconds excluded from the tracking statistics after the command starts [s]."""

KP, KD = 40.0, 1.0
EFFORT = np.array([23.7, 23.7, 45.43] * 4)


def robot_spread(v: np.ndarray, ok: np.ndarray, v_mean: np.ndarray) -> float:
    """RMS distance of each robot's own mean velocity from the swarm's mean ``v_mean``, weighted by the robot's
    share of the samples: ``v`` is [frames, robots, 2], ``ok`` [frames, robots] marks the samples that count.
    Zero when every robot averages the same velocity; NaN without samples."""
    if v.size == 0 or not ok.any():
        return float("nan")
    count = ok.sum(0)
    used = count > 0
    per_robot = (v * ok[..., None]).sum(0)[used] / count[used, None]
    return float(np.sqrt((count[used] * ((per_robot - v_mean) ** 2).sum(-1)).sum() / count.sum()))


def evaluate_policy(policy, *, robots: int = 96, seconds: float = 20.0, device: str = "cpu",
                    speeds=SPEEDS, conditions=tuple(CONDITIONS), seed: int = 0, substeps: int = 4) -> dict:
    """Run every (condition, speed) on a fresh flat-ground swarm; returns the metrics dict (see module doc), its
    per-condition velocity traces and fall events ``[(time [s], robots that fell then)]`` (a robot reset after a fall
    can fall again, so the events may outnumber the falls counted).

    ``policy`` is a :class:`warpswarm.policies.LocoPolicy` or any object with ``act(gait, robot, cmd_vel_yaw,
    cmd_yaw_rate, heading) -> [n, 12] joint targets`` (:class:`warpswarm.trot.TrotController`). ``substeps``: physics
    steps per 60 Hz frame (the trainers' ``--sim.substeps``; 4 unless told).
    """
    if seconds <= SETTLE:
        raise ValueError(f"the evaluation must last longer than the {SETTLE:g} s settling time (got {seconds:g} s)")
    from warpswarm.gait import TrotGait
    from warpswarm.policies import loco_observation, world_to_yaw_frame, wrap_angle
    from warpswarm.rollout import foot_positions, robot_tensors
    from warpswarm.world import CONTROL_DT, SwarmWorld

    tdev = torch.device(wp.device_to_torch(device))
    if isinstance(policy, torch.nn.Module):
        policy = policy.to(tdev).eval()
    results = {}
    traces, fall_events = {}, {}
    for name in conditions:
        for speed in speeds:
            vx, vy, wz = CONDITIONS[name](speed)
            world = SwarmWorld(None, robots_per_env=robots, device=device, grid_spacing=3.0, seed=seed,
                               substeps=substeps)
            r = robot_tensors(world)
            gen = torch.Generator(device="cpu")
            gen.manual_seed(seed)
            gait = TrotGait(robots, device=tdev, generator=gen if tdev.type == "cpu" else None)
            # each robot starts at its own random gait phase: the robots start identical and MuJoCo is
            # deterministic, so with one common phase the swarm would replay one trajectory 96 times
            gait.reset(random_phase=True, foot_pos=foot_positions(world))
            cmd_v = torch.tensor([vx, vy], device=tdev).expand(robots, 2).contiguous()
            cmd_w = torch.full((robots,), wz, device=tdev)
            heading = r.yaw.clone()
            frames = int(round(seconds / CONTROL_DT))
            settle = int(round(SETTLE / CONTROL_DT))
            w_err, torques, realised = [], [], []
            v_frames, ok_frames = [], []  # [frames] of [robots, 2] velocities and [robots] counted-sample masks
            fallen_ever = np.zeros(robots, dtype=bool)
            events = []
            t0 = time.perf_counter()
            for f in range(frames):
                with torch.no_grad():
                    heading = r.yaw + wrap_angle(heading + cmd_w * CONTROL_DT - r.yaw).clamp(-math.pi / 2,
                                                                                             math.pi / 2)
                    if isinstance(policy, torch.nn.Module):
                        obs = loco_observation(gait.phase, cmd_v, cmd_w, wrap_angle(heading - r.yaw),
                                               r.ang_vel_body, r.rpy[:, :2], r.leg_q, r.leg_qd)
                        q_target = policy.joint_targets(policy(obs))
                    else:
                        q_target = policy.act(gait, r, cmd_v, cmd_w, heading)
                world.set_leg_targets(wp.from_torch(q_target.contiguous()))
                tau = (KP * (q_target - r.leg_q) - KD * r.leg_qd).cpu().numpy()
                world.step()
                gait.advance(CONTROL_DT, cmd_v.norm(dim=-1))
                fallen = world.turned_over()
                if fallen.any():
                    events.append(((f + 1) * CONTROL_DT, int(fallen.sum())))
                    fallen_ever |= fallen
                    world.reset_robots(np.flatnonzero(fallen))
                    gait.reset(torch.as_tensor(np.flatnonzero(fallen), device=tdev))
                v_yaw = world_to_yaw_frame(r.lin_vel[:, :2], r.yaw).cpu().numpy()
                if f >= settle:
                    ok = ~fallen_ever
                    v_frames.append(v_yaw)
                    ok_frames.append(ok.copy())
                    w_err.append(((r.ang_vel_body[:, 2].cpu().numpy() - wz) ** 2)[ok])
                    torques.append((np.clip(tau, -EFFORT, EFFORT) ** 2)[ok].ravel())
                realised.append(v_yaw.mean(0))
            key = f"{name}_{speed:g}"
            cat = (lambda xs: np.concatenate(xs) if xs and sum(len(x) for x in xs) else np.array([np.nan]))
            v_frames, ok_frames = np.asarray(v_frames), np.asarray(ok_frames)
            v_all = v_frames[ok_frames]  # the counted samples, frame-major
            if len(v_all):
                rmse = float(np.sqrt(np.mean(((v_all - np.array([vx, vy])) ** 2).sum(-1))))
                v_mean = v_all.mean(0)
            else:
                rmse, v_mean = float("nan"), np.array([np.nan, np.nan])
            bias = float(np.linalg.norm(v_mean - np.array([vx, vy])))
            spread = robot_spread(v_frames, ok_frames, v_mean)
            fluctuation = float(np.sqrt(max(rmse * rmse - bias * bias, 0.0)))
            results[key] = {
                "command": {"vx": vx, "vy": vy, "yaw_rate": wz},
                "tracking_rmse_mps": rmse,
                # RMSE^2 = bias^2 + fluctuation^2 over the same samples: the mean velocity's offset from the command
                # and the spread around that mean; fluctuation^2 = robot_spread^2 + sway^2: how far each robot's own
                # mean velocity lies from the swarm's, and each robot's variation around its own mean (gait sway)
                "velocity_mean_mps": [float(v_mean[0]), float(v_mean[1])],
                "tracking_bias_mps": bias,
                "tracking_fluctuation_mps": fluctuation,
                "tracking_robot_spread_mps": spread,
                "tracking_sway_mps": float(np.sqrt(max(fluctuation * fluctuation - spread * spread, 0.0))),
                "yaw_rate_rmse_radps": float(np.sqrt(np.mean(cat(w_err)))),
                "falls": int(fallen_ever.sum()),
                "robots": robots,
                "torque_rms_nm": float(np.sqrt(np.mean(cat(torques)))),
                "wall_s": round(time.perf_counter() - t0, 2),
            }
            traces[key] = np.asarray(realised)
            fall_events[key] = events
    return {"results": results, "traces": traces, "fall_events": fall_events, "seconds": seconds}


def plot_tracking(metrics: dict, path: str | Path) -> None:
    """Commanded vs realised mean velocity over time, one panel per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = sorted({k.rsplit("_", 1)[0] for k in metrics["traces"]})
    fig, axes = plt.subplots(1, len(conds), figsize=(5 * len(conds), 3.6), squeeze=False)
    for ax, cond in zip(axes[0], conds):
        for key, trace in metrics["traces"].items():
            if not key.startswith(cond + "_"):
                continue
            t = np.arange(len(trace)) / 60.0
            c = metrics["results"][key]["command"]
            axis = 1 if cond == "sideways" else 0
            line, = ax.plot(t, trace[:, axis], label=f"{key.rsplit('_', 1)[1]} m/s realised")
            ax.axhline(c["vy"] if axis else c["vx"], color=line.get_color(), ls="--", lw=1)
        ax.set_title(f"{cond}: {'v_y' if cond == 'sideways' else 'v_x'} (dashed: command)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("mean velocity of the swarm [m/s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def evaluate_checkpoint(ckpt: str, out_dir: str, *, device: str = "cpu", robots: int = 96,
                        seconds: float = 20.0, speeds=SPEEDS, conditions=tuple(CONDITIONS),
                        substeps: int = 4) -> dict:
    """Evaluate a locomotion checkpoint; writes ``loco_eval.json`` and ``loco_tracking.png`` into ``out_dir``."""
    import os

    from warpswarm.bench import device_name
    from warpswarm.checkpoints import DEFAULT_LOCO_CHECKPOINT, load_loco_policy, resolve_checkpoint
    from warpswarm.metrics import _finite_or_none

    path = resolve_checkpoint(ckpt, DEFAULT_LOCO_CHECKPOINT)
    policy = load_loco_policy(path)  # raises CheckpointNotFoundError before anything is written (and
    # evaluate_policy a ValueError for a too-short evaluation)
    if device == "cpu":
        torch.set_num_threads(1)
    metrics = evaluate_policy(policy, robots=robots, seconds=seconds, device=device, speeds=speeds,
                              conditions=conditions, substeps=substeps)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # a condition where every robot fell has no tracking samples: null in the JSON, not NaN (a copy: the printout
    # below formats the floats)
    def clean(v):
        if isinstance(v, float):
            return _finite_or_none(v)
        return [clean(x) for x in v] if isinstance(v, list) else v

    results = {key: {k: clean(v) for k, v in r.items()} for key, r in metrics["results"].items()}
    if path == DEFAULT_LOCO_CHECKPOINT:  # say which file "default" was: warpswarm/assets/policies/loco_go2.pt
        path = path.relative_to(DEFAULT_LOCO_CHECKPOINT.parents[3])
    report = {"checkpoint": str(path), "card": device_name(device), "date": time.strftime("%Y-%m-%d"),
              "seconds": seconds, "substeps": substeps, "results": results}
    tmp = out / "loco_eval.json.tmp"
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    os.replace(tmp, out / "loco_eval.json")
    plot_tracking(metrics, out / "loco_tracking.png")
    for key, r in metrics["results"].items():
        print(f"{key:14s} rmse {r['tracking_rmse_mps']:.3f} m/s (bias {r['tracking_bias_mps']:.3f}, fluctuation "
              f"{r['tracking_fluctuation_mps']:.3f} = robot spread {r['tracking_robot_spread_mps']:.3f} + sway "
              f"{r['tracking_sway_mps']:.3f})  yaw-rate rmse {r['yaw_rate_rmse_radps']:.3f} "
              f"rad/s  falls {r['falls']}/{r['robots']}  torque rms {r['torque_rms_nm']:.2f} N m")
    return report
