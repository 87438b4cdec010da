# SPDX-License-Identifier: Apache-2.0
"""Navigation training (paper Algorithm 1, Supp. Tables 1–2, section 2).

One loop steps the Newton swarm at 60 Hz and the navigation policy at 15 Hz. Navigation losses accumulate over
``sim_steps_per_opt_step`` (80) simulation steps and update the policy through the point-mass surrogate pinned to
the simulated trunk positions; the locomotion policy turns the (detached) navigation commands into joint targets
and stays frozen (``freeze_loco``), or trains alongside through the rigid-body surrogate every S_l frames
(``--no-freeze-loco``, :mod:`warpswarm.joint_loco`). The GRU state and the surrogate graph are cut at every
update; robots that reach their goal, time out or turn over reset individually with fresh goals.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import torch
import warp as wp

from warpswarm.config import NavTrainConfig
from warpswarm.guidance import GeodesicGuide, changed_targets
from warpswarm.rollout import NAV_EVERY, PolicyDriver
from warpswarm.world import CONTROL_DT, SwarmWorld

GRAD_CLIP = 1.0
"""Global gradient-norm clip before each AdamW step."""


def scene_obstacles_xy(scene) -> tuple[np.ndarray, np.ndarray]:
    """A scene's static geometry in the xy plane for the proximity kernels: vertical cylinders (cx, cy, r) and
    boxes (cx, cy, yaw, half_x, half_y). Mesh obstacles are approximated by their bounding boxes."""
    if scene is None:
        return np.zeros((0, 3)), np.zeros((0, 5))
    p = scene.static_primitives()
    cyl = np.concatenate([p.cylinder_centers[:, :2], p.cylinder_radii[:, None]], axis=1) if len(p.cylinder_radii) \
        else np.zeros((0, 3))
    boxes = []
    for c, q, h in zip(p.box_centers, p.box_quats, p.box_half_extents, strict=True):
        x, y, z, w = q
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        boxes.append([c[0], c[1], yaw, h[0], h[1]])
    if len(p.mesh_indices):
        v = p.mesh_vertices
        lo, hi = v.min(axis=0), v.max(axis=0)
        boxes.append([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0, (hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2])
    return cyl, np.asarray(boxes).reshape(-1, 5)


def environment_generators(seed: int, n_envs: int, env_offset: int = 0) -> list[torch.Generator]:
    """One CPU generator per environment, seeded by its global index: an environment draws the same robot
    parameters whichever process hosts it (and whichever trainer: the PPO baseline seeds its own alike)."""
    gens = []
    for e in range(n_envs):
        g = torch.Generator(device="cpu")
        g.manual_seed(seed * 1_000_003 + env_offset + e)
        gens.append(g)
    return gens


def draw_robot_parameters(ids: torch.Tensor, *, driver, env_gens: list, robots_per_env: int,
                          max_speed_range: tuple[float, float], delay: torch.Tensor, alpha: torch.Tensor) -> None:
    """Per-robot maximum speed (into ``driver.max_speed``), point-mass delay and lag (into ``delay`` / ``alpha``)
    and gait frequency (into ``driver.gait.freq``), drawn from the generator of each robot's environment."""
    from warpswarm.bridge import sample_point_mass_response

    device = delay.device
    lo, hi = max_speed_range
    f_lo, f_hi = driver.gait.freq_range
    ids = ids.cpu()
    for e in torch.unique(ids // robots_per_env).tolist():
        sel = ids[ids // robots_per_env == e]
        g = env_gens[e]
        k = sel.numel()
        driver.max_speed[sel] = (lo + (hi - lo) * torch.rand(k, generator=g)).to(device)
        d, a = sample_point_mass_response(k, CONTROL_DT, generator=g)
        delay[sel], alpha[sel] = d.to(device), a.to(device)
        driver.gait.freq[sel] = (f_lo + (f_hi - f_lo) * torch.rand(k, generator=g)).to(device)


class NavTrainer:
    """Trains :class:`warpswarm.policies.NavPolicy` in shared multi-robot scenes.

    Args:
        cfg: training configuration.
        scenes: one :class:`warpswarm.scenes.schema.Scene` per environment.
        device: Warp/torch device.
        loco: the frozen locomotion policy (``None``: robots hold their stance; the pipeline still runs, and the
            residual absorbs that the robots do not follow the commands).
    """

    def __init__(self, cfg: NavTrainConfig, scenes: list, device: str, loco=None, *, env_offset: int = 0,
                 world_size: int = 1):
        from warpswarm.bridge import NavigationSurrogate
        from warpswarm.losses import navigation_loss_registry
        from warpswarm.policies import NavPolicy
        from warpswarm.runs import NanGuard

        self.cfg = cfg
        self.world = SwarmWorld(scenes, n_envs=len(scenes), robots_per_env=cfg.robots_per_env, device=device,
                                seed=cfg.seed, env_offset=env_offset, **cfg.sim.world_kwargs())
        self.world_size = world_size
        self.env_gens = environment_generators(cfg.seed, len(scenes), env_offset)
        self.device = torch.device(wp.device_to_torch(self.world.device))
        n = self.world.n_robots
        self.n = n
        self.gen = torch.Generator(device="cpu")
        self.gen.manual_seed(cfg.seed)
        torch.manual_seed(cfg.seed)  # identical initial weights on every rank
        self.policy = NavPolicy().to(self.device)
        self.optimizer = torch.optim.AdamW(self.policy.parameters(), lr=cfg.lr, betas=cfg.betas,
                                           weight_decay=cfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(self.optimizer, T_max=cfg.opt_steps,
                                                                    eta_min=cfg.lr_min)
        from warpswarm.rollout import make_sensor

        self.driver = PolicyDriver(self.world, loco=loco, nav=self.policy, seed=cfg.seed,
                                   sensor=make_sensor(self.world, cfg.camera))
        self.policy.train()
        self.joint = None
        if not cfg.freeze_loco:
            from warpswarm.joint_loco import JointLocoTraining

            self.joint = JointLocoTraining(self.driver, cfg, world_size)
        self.control_steps = cfg.sim_steps_per_opt_step // NAV_EVERY
        self.surrogate = NavigationSurrogate(num_robots=n, num_control_steps=self.control_steps,
                                             decimation=NAV_EVERY, dt=CONTROL_DT,
                                             robots_per_env=cfg.robots_per_env, grad_decay=cfg.grad_decay,
                                             loss=cfg.loss, device=self.device,
                                             use_graph=self.device.type == "cuda")
        obstacles = [scene_obstacles_xy(s) for s in scenes]
        self.surrogate.set_obstacles(cylinders=[o[0] for o in obstacles], boxes=[o[1] for o in obstacles])
        self.registry = navigation_loss_registry(cfg.loss)
        self.guide = None
        if cfg.target_guidance != "straight":
            self.guide = GeodesicGuide(scenes, cfg.robots_per_env, self.device,
                                       inflate=cfg.target_guidance_inflate)
            self.guide.set_groups(self.world.group)
        self.guided_share = 0.0
        self.delay = torch.zeros(n, dtype=torch.int32, device=self.device)
        self.alpha = torch.zeros(n, device=self.device)
        self.draw_robot_parameters(torch.arange(n))
        self.cmd_history = torch.zeros(2, n, 3, device=self.device)
        self.v_lag = torch.zeros(n, 3, device=self.device)
        self.episode_start = torch.zeros(n, device=self.device)
        self.guard = NanGuard()
        self.sim_time = 0.0
        self.totals = {"success": 0, "timeout": 0, "turnover": 0}

    def draw_robot_parameters(self, ids: torch.Tensor) -> None:
        """Per-robot parameters of :func:`draw_robot_parameters` for robots ``ids``."""
        draw_robot_parameters(ids, driver=self.driver, env_gens=self.env_gens, robots_per_env=self.cfg.robots_per_env,
                              max_speed_range=self.cfg.max_speed_range, delay=self.delay, alpha=self.alpha)

    def rollout(self):
        """One window: 80 sim steps, 20 navigation commands with gradients; returns (cmd, heading, window)."""
        from warpswarm.policies import nav_command

        drv, world = self.driver, self.world
        positions = [drv.robot.pos.clone()]
        cmds, headings, targets = [], [], []
        drv.hidden = drv.hidden.detach()
        if self.guide is not None:
            self.guide.set_groups(world.group)  # resets may have changed a robot's spawn group
        guided = torch.zeros((), device=self.device)
        for c in range(self.control_steps):
            depth, obs = drv.nav_inputs()
            target = drv.target_velocity()
            if self.guide is not None:  # the losses' target only; obs keeps the straight one
                mode = self.cfg.target_guidance
                vel = drv.robot.lin_vel[:, :2] if mode in ("committed", "right_hand") else None
                guided_target = self.guide.target_velocity(drv.robot.pos[:, :2], target, drv.goal_xy, vel,
                                                           keep_right=mode == "right_hand")
                guided = guided + changed_targets(guided_target, target).float().mean()
                target = guided_target
            targets.append(torch.cat([target, torch.zeros(self.n, 1, device=self.device)], dim=-1))
            with torch.set_grad_enabled(not self.cfg.freeze_nav):
                out, drv.hidden = self.policy(depth, obs, drv.hidden)
            cmd = nav_command(out, drv.robot.yaw, drv.max_speed, max_yaw_rate=self.cfg.max_yaw_rate,
                              max_heading_offset=self.cfg.max_heading_offset)
            zeros = torch.zeros(self.n, 1, device=self.device)
            cmds.append(torch.cat([cmd.vel_world, zeros], dim=-1))
            headings.append(torch.stack([torch.cos(cmd.heading), torch.sin(cmd.heading), zeros[:, 0]], dim=-1))
            drv.cmd_vel_yaw = cmd.vel_yaw_frame.detach()
            drv.cmd_yaw_rate = cmd.yaw_rate.detach()
            drv.cmd_heading = cmd.heading.detach()
            for _ in range(NAV_EVERY):
                if self.joint is None:
                    drv.locomotion_step()  # the navigation command above stands for this control period
                    world.step()
                else:  # Algorithm 1: locomotion targets with gradient, updated every S_l frames
                    self.joint.before_step()
                    world.step()
                    self.joint.after_step()
                self.sim_time += CONTROL_DT
                positions.append(drv.robot.pos.clone())
        self.guided_share = float(guided) / self.control_steps  # one host sync per window
        window = {"positions": torch.stack(positions), "targets": torch.stack(targets)}
        return torch.stack(cmds), torch.stack(headings), window

    def train_step(self) -> dict[str, float]:
        t0 = time.perf_counter()
        cmd, heading, w = self.rollout()
        pos = w["positions"].clone()
        pos[..., 2] = 0.0  # the point mass moves in the ground plane
        self.surrogate.set_episode(positions=pos, initial_velocity=self.v_lag, command_history=self.cmd_history,
                                   delay=self.delay, alpha=self.alpha, target_velocity=w["targets"])
        with torch.set_grad_enabled(not self.cfg.freeze_nav):
            out = self.surrogate(cmd, heading)
            result = self.registry(out)
        if self.cfg.freeze_nav:  # only the locomotion policy trains (in the rollout); the guard still finds bad robots
            grad_norm = torch.zeros(())
            guard = self.guard.check(result.total, per_robot=[w["positions"].transpose(0, 1)], parameters=())
        else:
            self.optimizer.zero_grad(set_to_none=True)
            result.total.backward()
            if self.world_size > 1:
                average_gradients(self.policy, self.world_size)
            grad_norm = torch.nn.utils.clip_grad_norm_(self.policy.parameters(), GRAD_CLIP)
            guard = self.guard.step(self.optimizer, result.total, per_robot=[w["positions"].transpose(0, 1)])
            self.scheduler.step()
        # carry the point mass's lag state and command history into the next window (detached)
        self.v_lag = out.velocities[-1].detach().clone()
        self.cmd_history = cmd[-2:].detach().clone()
        # resets
        success = torch.as_tensor(self.world.reached_goal(), device=self.device)
        turnover = torch.as_tensor(self.world.turned_over(), device=self.device)
        timeout = (self.sim_time - self.episode_start) > self.cfg.episode_timeout
        bad = torch.zeros_like(success)
        bad[guard.bad_robots.to(self.device)] = True
        reset = success | turnover | timeout | bad
        self.totals["success"] += int(success.sum())
        self.totals["turnover"] += int((turnover & ~success).sum())
        self.totals["timeout"] += int((timeout & ~success & ~turnover).sum())
        ids = reset.nonzero().squeeze(-1)
        if ids.numel():
            self.world.reset_robots(ids.cpu().numpy())
            self.driver.reset(ids.cpu().numpy())
            if self.joint is not None:
                self.joint.on_reset(ids)
            self.episode_start[ids] = self.sim_time
            self.draw_robot_parameters(ids)
            self.v_lag[ids] = 0.0
            self.cmd_history[:, ids] = 0.0
        load = self.world.constraint_load()  # MuJoCo-Warp only: how full its constraint buffers got this window
        dt = time.perf_counter() - t0
        metrics = {f"loss/{k}": float(v) for k, v in result.terms.items()}
        if load is not None:
            metrics["sim/constraint_rows_peak_share"] = float(load["nefc_peak"].max() / load["njmax"])
            metrics["sim/overflow_worlds"] = float(load["overflow"].sum())
        clearance = out.clearance.detach()
        metrics.update({
            "loss/total": float(result.total.detach()),
            "rate/success": float(success.float().mean()),
            "rate/turnover": float(turnover.float().mean()),
            "rate/timeout": float(timeout.float().mean()),
            "rate/collision": float((clearance < 0.0).any(dim=0).float().mean()),
            "perf/robot_steps_per_s": self.n * self.cfg.sim_steps_per_opt_step / dt,
            "grad_norm": float(grad_norm),
            "lr": self.scheduler.get_last_lr()[0],
        })
        if self.guide is not None:
            metrics["rate/guided_target"] = self.guided_share
        if self.joint is not None:
            metrics.update(self.joint.pop_metrics())
        return metrics

    def state_objects(self) -> dict:
        state = {"models": {"nav": self.policy}, "optimizers": {"nav": self.optimizer},
                 "schedulers": {"nav": self.scheduler},
                 "generators": {"train": self.gen, **{f"env{e}": g for e, g in enumerate(self.env_gens)}}}
        if self.joint is not None:  # the locomotion policy trains too: it, its anchor and its optimiser resume
            j = self.joint
            state["models"].update(loco=j.policy, loco_anchor=j.anchor)
            state["optimizers"]["loco"] = j.optimizer
            state["schedulers"]["loco"] = j.scheduler
        return state


def average_gradients(module: torch.nn.Module, world_size: int) -> None:
    """Average the parameter gradients over all ranks (one flattened all-reduce).

    This is the gradient averaging DistributedDataParallel performs; it is done by hand because the recurrent
    policy is called once per control step (20 times) before a single backward, which DDP's reducer does not allow
    without ``static_graph``.
    """
    import torch.distributed as dist

    grads = [p.grad for p in module.parameters() if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= world_size
    offset = 0
    for g in grads:
        g.copy_(flat[offset:offset + g.numel()].view_as(g))
        offset += g.numel()


TRAINING_SCENES = ("position_exchange", "fence_exit_radial", "cylinder_crossing", "forest_crossing")
"""Scenes cycled over the environments when ``--scene training`` is given (the PPO comparison's three plus a
forest)."""


def scene_mix(name: str) -> tuple[str, ...]:
    """The scenes cycled over the environments: ``training`` is :data:`TRAINING_SCENES`, ``a,b,c`` those names or
    files in turn (``training`` may be one of them), anything else the one scene."""
    from pathlib import Path

    from warpswarm.scenes import SceneError

    if "," in name and not Path(name).is_file():
        parts = [p.strip() for p in name.split(",")]
        if not all(parts):
            raise SceneError(f"empty scene name in the list {name!r}")
    else:
        parts = [name]
    return tuple(nm for p in parts for nm in (TRAINING_SCENES if p == "training" else (p,)))


def build_scenes(name: str, envs: int) -> list:
    from warpswarm.scenes import find_scene
    from warpswarm.scenes.usd import load_scene

    mix = scene_mix(name)
    names = [mix[e % len(mix)] for e in range(envs)]
    cache = {}
    return [cache.setdefault(nm, load_scene(find_scene(nm))) for nm in names]


def init_distributed(device_name: str) -> dict:
    """Join the process group when launched by ``torchrun`` (``WORLD_SIZE`` > 1): gloo on CPUs, NCCL on GPUs (one
    GPU per local rank, NVLink multicast off). A single process is world size 1 with no group."""
    import os

    from warpswarm.loco_train import resolve_device

    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    device = resolve_device(device_name)
    if world_size == 1:
        return {"rank": 0, "world_size": 1, "device": device, "initialized": False}
    import torch.distributed as dist

    if device.startswith("cuda"):
        os.environ.setdefault("NCCL_NVLS_ENABLE", "0")
        local = int(os.environ.get("LOCAL_RANK", "0"))
        device = f"cuda:{local}"
        torch.cuda.set_device(local)
    dist.init_process_group(backend="nccl" if device.startswith("cuda") else "gloo")
    return {"rank": rank, "world_size": world_size, "device": device, "initialized": True}


def load_for_all_ranks(trainer, path, runs_root: str, run_name: str) -> int:
    """Resume every rank from rank 0's latest checkpoint (all ranks read the same file)."""
    from pathlib import Path

    from warpswarm.runs import load_checkpoint

    latest = Path(runs_root) / run_name / "checkpoints" / "latest.pt"
    return load_checkpoint(path or latest, **trainer.state_objects()).step


def main(argv=None) -> int:
    import argparse
    import dataclasses

    from warpswarm.config import add_dataclass_args, config_from_namespace
    from warpswarm.runs import RunDir, add_run_args, seed_everything, setup_or_discard
    from warpswarm.scenes import SceneError
    from warpswarm.world import WorldError

    parser = argparse.ArgumentParser(prog="train/nav.py", allow_abbrev=False,
                                     description="Train the swarm's depth navigation policy (Algorithm 1).")
    add_dataclass_args(parser, NavTrainConfig)
    add_run_args(parser)
    parser.add_argument("--n", type=int, default=None, help="robots per environment (alias of --robots-per-env)")
    parser.add_argument("--dump-params", default=None, help="write each rank's final policy weights to PATH.rank<r>.pt")
    parser.add_argument("--test", action="store_true",
                        help="smoke run for CI: 1 environment of --n robots (one per scene of a mix: --scene training "
                             "or a,b,c), 2 optimisation steps of 8 sim steps")
    args = parser.parse_args(argv)
    try:  # a setting out of range (NavTrainConfig.__post_init__) is a usage error, not a traceback
        cfg = config_from_namespace(NavTrainConfig, args)
        if args.n is not None:
            cfg = dataclasses.replace(cfg, robots_per_env=args.n)
        if args.test:
            test_envs = len(scene_mix(cfg.scene))
            cfg = dataclasses.replace(cfg, envs=test_envs, opt_steps=2,
                                      sim_steps_per_opt_step=8, checkpoint_every=1, run_name=cfg.run_name + "-test")
    except ValueError as e:
        parser.error(str(e))
    dist_ctx = init_distributed(cfg.sim.device)
    rank, world_size = dist_ctx["rank"], dist_ctx["world_size"]
    device = dist_ctx["device"]
    if cfg.envs % world_size:
        print(f"error: --envs {cfg.envs} does not split over {world_size} processes", file=sys.stderr)
        return 2
    envs_here = cfg.envs // world_size
    if device == "cpu":
        torch.set_num_threads(1)
        if rank == 0:
            print(f"warpswarm: no GPU in use, training on the CPU ({cfg.sim.cpu_engine()}); use a small --n",
                  file=sys.stderr)
    try:
        all_scenes = build_scenes(cfg.scene, cfg.envs)
        for s in all_scenes:
            if cfg.robots_per_env > s.max_robots:
                raise WorldError(f"scene {s.name!r} can spawn at most {s.max_robots} robots, asked for "
                                 f"{cfg.robots_per_env}")
    except (SceneError, WorldError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    scenes = all_scenes[rank * envs_here:(rank + 1) * envs_here]
    loco = None
    if cfg.loco_checkpoint:
        from warpswarm.checkpoints import load_loco_policy

        loco = load_loco_policy(cfg.loco_checkpoint)
    init_policy = None
    if cfg.init_checkpoint and cfg.init_checkpoint != "none" and not args.resume:
        from warpswarm.checkpoints import load_nav_policy
        from warpswarm.runs import CheckpointNotFoundError

        try:
            init_policy = load_nav_policy(cfg.init_checkpoint)
        except CheckpointNotFoundError as e:
            print(f"error: --init-checkpoint: {e}", file=sys.stderr)
            return 2
    run = None
    if rank == 0:
        run = RunDir.create(args.runs_root, cfg.run_name, cfg, resume=args.resume, force=args.force or args.test)
    seed_everything(cfg.seed + rank)  # per-rank seeds; the policy's initial weights use cfg.seed on every rank
    trainer = setup_or_discard(run, args.resume, lambda: NavTrainer(cfg, scenes, device, loco=loco,
                                                                    env_offset=rank * envs_here,
                                                                    world_size=world_size), (WorldError,))
    if init_policy is not None:
        trainer.policy.load_state_dict(init_policy.state_dict())
    start = 0
    if args.resume:
        path = (run.latest_path if rank == 0 else None)
        start = load_for_all_ranks(trainer, path, args.runs_root, cfg.run_name)
    log = run.metrics(start_step=start) if run else None
    bar = run.progress(cfg.opt_steps, initial=start, desc="nav") if run else None
    for step in range(start, cfg.opt_steps):
        m = trainer.train_step()
        m.update(trainer.guard.metrics())
        if run:
            log.log(step + 1, m)
            bar.update(1)
            bar.set_postfix(loss=f"{m['loss/total']:.3f}", success=f"{m['rate/success']:.3f}")
            periodic = (step + 1) % cfg.checkpoint_every == 0 or step + 1 == cfg.opt_steps
            run.save_checkpoint(step + 1, periodic=periodic, config=cfg, **trainer.state_objects())
    if args.dump_params:
        torch.save({k: v.detach().cpu() for k, v in trainer.policy.state_dict().items()},
                   f"{args.dump_params}.rank{rank}.pt")
    if dist_ctx["initialized"]:
        import torch.distributed as dist

        dist.barrier()
        dist.destroy_process_group()
    if run is None:
        return 0
    log.close()
    bar.close()
    print(f"done: {run.path} (latest checkpoint {run.latest_path})")
    return 0
