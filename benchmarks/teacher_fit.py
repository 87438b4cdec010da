# SPDX-License-Identifier: Apache-2.0
"""How well can the locomotion MLP's observation predict a trot teacher's joint targets?

The teacher (``warpswarm.loco_distill.default_controller`` with the given settings) drives the training swarm
(``--robots``, 96 by default, the training's command sampling) for ``--windows`` 20-frame windows; every frame's 35
observations and the teacher's joint-target offsets are recorded. An MLP of the policy's shape is fitted on 80 %
of the frames and scored on the rest: the held-out mean squared error is the part of the teacher a distilled
policy cannot copy (the default teacher's is the baseline). The same fit with extra inputs tells what the
observation lacks: ``vel`` (the realised trunk velocity in the yaw frame, which the teacher reads and the policy
does not see) and ``yaw`` (the teacher's yaw-rate command after its feedback, and the measured yaw rate)::

    python benchmarks/teacher_fit.py default slow_yaw_gain=6,slow_stance_lead=0.065 --json OUT.json

Prints one JSON line per teacher: label variance, held-out MSE (all frames and frames commanded sideways faster
than 0.7 m/s) for each input set.
"""

from __future__ import annotations

import json
import sys
import time


def parse_variant(spec: str) -> dict:
    """``KEY=VALUE[,KEY=VALUE]`` settings for ``default_controller`` (``default``: none); numbers, or
    ``true``/``false`` for flags. Raises ValueError on a malformed item."""
    out = {}
    for item in filter(None, spec.split(",")):
        if item == "default":
            continue
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"setting {item!r} is not KEY=VALUE")
        if value.lower() in ("true", "false"):
            out[key] = value.lower() == "true"
        else:
            try:
                out[key] = float(value)
            except ValueError:
                raise ValueError(f"setting {key!r} needs a number or true/false, got {value!r}") from None
    return out


def collect(overrides: dict, windows: int, robots: int = 96, seed: int = 0):
    """Teacher-driven frames: (obs [N,35], labels [N,12], extras {name: [N,k]}, commands [N,2])."""
    import dataclasses

    import torch

    from warpswarm.config import LocoTrainConfig
    from warpswarm.loco_distill import controller_targets, default_controller
    from warpswarm.loco_train import LocoTrainer

    cfg = LocoTrainConfig(seed=seed, robots_per_env=robots)
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, device="cpu"))
    tr = LocoTrainer(cfg, "cpu")
    ctl = default_controller("cpu", **overrides)
    stance = tr.policy.stance
    obs_l, lab_l, vel_l, yaw_l, cmd_l = [], [], [], [], []
    for _ in range(windows):
        for _ in range(cfg.sim_steps_per_opt_step):
            obs = tr.observation()
            obs = torch.where(torch.isfinite(obs), obs, torch.zeros_like(obs))
            tr.advance_heading()
            label = controller_targets(tr, ctl)
            cmd_body, yaw_cmd, vel_body = ctl.body_commands(tr.robot, tr.cmd.vel_yaw, tr.cmd.yaw_rate, tr.cmd.heading)
            measured = tr.robot.ang_vel_body[:, 2]
            obs_l.append(obs)
            lab_l.append(label - stance)
            vel_l.append(vel_body)
            yaw_l.append(torch.stack([ctl.yaw_command(cmd_body, yaw_cmd, measured), measured], dim=-1))
            cmd_l.append(tr.cmd.vel_yaw.clone())
            tr.sim_step(label)
        tr.end_window()
    cat = torch.cat
    return cat(obs_l), cat(lab_l), {"vel": cat(vel_l), "yaw": cat(yaw_l)}, cat(cmd_l)


def fit(x, y, train, test, updates: int, seed: int = 0):
    """Fit a 256-256 ReLU MLP (AdamW, lr 1e-3, batches of 2,048); returns per-frame held-out squared error."""
    import torch

    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], 256), torch.nn.ReLU(), torch.nn.Linear(256, 256),
                              torch.nn.ReLU(), torch.nn.Linear(256, y.shape[1]))
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(updates):
        b = train[torch.randint(0, train.numel(), (2048,), generator=gen)]
        loss = torch.nn.functional.mse_loss(net(x[b]), y[b])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        return ((net(x[test]) - y[test]) ** 2).mean(dim=1)


def main(argv=None) -> int:
    import argparse

    import torch

    parser = argparse.ArgumentParser(prog="benchmarks/teacher_fit.py", description=__doc__.splitlines()[0])
    parser.add_argument("variants", nargs="+", help="teachers: 'default' or KEY=VALUE[,KEY=VALUE] settings")
    parser.add_argument("--windows", type=int, default=150, help="20-frame windows of 96 robots to record")
    parser.add_argument("--robots", type=int, default=96, help="robots in the swarm")
    parser.add_argument("--updates", type=int, default=4000, help="regression updates per fit")
    parser.add_argument("--inputs", nargs="+", default=["obs", "obs+vel", "obs+yaw"],
                        choices=["obs", "obs+vel", "obs+yaw", "obs+vel+yaw"])
    parser.add_argument("--json", help="also write the lines as a JSON list here")
    args = parser.parse_args(argv)
    try:
        teachers = [(spec, parse_variant(spec)) for spec in args.variants]
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from warpswarm.loco_distill import default_controller

    for spec, over in teachers:
        try:
            default_controller("cpu", **over)
        except (TypeError, ValueError) as e:
            print(f"error: teacher {spec!r}: {e}", file=sys.stderr)
            return 2
    if args.windows < 2 or args.updates < 1 or args.robots < 1:
        print("error: need --windows >= 2, --updates >= 1 and --robots >= 1", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    lines = []
    for spec, over in teachers:
        t0 = time.perf_counter()
        obs, lab, extra, cmd = collect(over, args.windows, args.robots)
        n = obs.shape[0]
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(0))
        train, test = perm[: int(0.8 * n)], perm[int(0.8 * n):]
        side = cmd[test, 1].abs() > 0.7
        line = {"teacher": spec, "frames": n, "label_var": float(lab.var(dim=0).mean()),
                "sideways_frames": int(side.sum())}
        for inputs in args.inputs:
            x = torch.cat([obs] + [extra[k] for k in inputs.split("+")[1:]], dim=1)
            err = fit(x, lab, train, test, args.updates)
            line[f"mse_{inputs}"] = round(float(err.mean()), 6)
            line[f"mse_{inputs}_sideways"] = round(float(err[side].mean()), 6) if side.any() else None
        line["wall_s"] = round(time.perf_counter() - t0, 1)
        print(json.dumps(line), flush=True)
        lines.append(line)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(lines, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
