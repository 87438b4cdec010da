# SPDX-License-Identifier: Apache-2.0
"""Algorithm 1's locomotion branch: train the locomotion policy while the navigation policy trains
(``train/nav.py --no-freeze-loco``).

Inside the navigation rollout every control frame's joint targets come from the locomotion policy *with* gradient,
on the (detached) navigation command of that frame; the frame's simulated state, foot contacts and swing
references are recorded exactly as :meth:`warpswarm.loco_train.LocoTrainer.rollout` records them. Every
``loco_sim_steps_per_opt_step`` (S_l = 20) frames the window goes through the rigid-body surrogate
(:class:`warpswarm.bridge.LocomotionSurrogate`) with the locomotion loss (``loco_loss``, the committed policy's
coefficients: the paper's with α_ω = 0.01), the commanded-feet swing term and the anchor term to the policy the
run started from (``loco_anchor_weight``), and one AdamW step updates the locomotion policy; the graph is cut
there. S_n (80) must be a multiple of S_l, so locomotion windows never straddle the navigation window's resets.
"""

from __future__ import annotations

import copy

import torch
import warp as wp

from warpswarm.rollout import foot_positions
from warpswarm.world import CONTROL_DT


def robots_in_contact(world) -> torch.Tensor:
    """[n] bool: robots with a geom touching (signed distance <= 0) a geom of another robot at the last physics
    step (:meth:`warpswarm.world.SwarmWorld.robot_contacts`)."""
    a, b, dist = world.robot_contacts()
    out = torch.zeros(world.n_robots, dtype=torch.bool)
    hit = dist <= 0.0
    out[torch.as_tensor(a[hit], dtype=torch.long)] = True
    out[torch.as_tensor(b[hit], dtype=torch.long)] = True
    return out


class JointLocoTraining:
    """Trains ``driver.loco`` from the frames of a navigation rollout.

    Args:
        driver: the navigation trainer's :class:`warpswarm.rollout.PolicyDriver` (its ``loco`` is trained in place).
        cfg: the :class:`warpswarm.config.NavTrainConfig` (``loco_*`` fields).
        world_size: training processes; the locomotion gradients are averaged over them like the navigation ones.
    """

    def __init__(self, driver, cfg, world_size: int = 1) -> None:
        from warpswarm.bridge import LocomotionSurrogate
        from warpswarm.losses import locomotion_loss_registry
        from warpswarm.policies import LocoPolicy

        if driver.loco is None:
            driver.loco = LocoPolicy().to(driver.device)
        self.driver = driver
        self.world_size = world_size
        self.world = driver.world
        self.device = driver.device
        self.policy = driver.loco.train().requires_grad_(True)
        self.anchor = copy.deepcopy(self.policy).eval().requires_grad_(False)
        self.anchor_weight = float(cfg.loco_anchor_weight)
        self.steps = int(cfg.loco_sim_steps_per_opt_step)
        updates = cfg.opt_steps * (cfg.sim_steps_per_opt_step // self.steps)
        self.optimizer = torch.optim.AdamW(self.policy.parameters(), lr=cfg.loco_lr, betas=cfg.betas,
                                           weight_decay=cfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(self.optimizer, T_max=max(1, updates),
                                                                    eta_min=cfg.loco_lr_min)
        import dataclasses

        self.skip_contact = bool(cfg.loco_skip_contact)
        if self.skip_contact:
            self.world.robot_contacts()  # fails now (WorldError) where the backend has no MuJoCo contacts to read
        self.swing_weight = cfg.loco_loss.swing
        loss = dataclasses.replace(cfg.loco_loss, swing=0.0)  # the swing term is evaluated on commanded feet
        self.registry = locomotion_loss_registry(loss)
        self.surrogate = LocomotionSurrogate(num_robots=self.world.n_robots, num_steps=self.steps, dt=CONTROL_DT,
                                             loss=loss, device=self.device, use_graph=self.device.type == "cuda")
        from warpswarm.runs import NanGuard

        self.guard = NanGuard()
        self._clear()
        self.history: list[dict[str, float]] = []

    def _clear(self) -> None:
        self.snaps = [self._snapshot()]
        self.targets, self.contact, self.swing, self.foot_ref = [], [], [], []
        self.v_ref, self.yaw_ref, self.yaw_rate_ref, self.obs = [], [], [], []
        self.touched = torch.zeros(self.world.n_robots, dtype=torch.bool, device=self.device)

    def _snapshot(self) -> dict[str, torch.Tensor]:
        from warpswarm.loco_train import robot_snapshot

        return robot_snapshot(self.driver.robot)

    def before_step(self) -> None:
        """This frame's joint targets (with gradient) from the current, detached navigation command."""
        from warpswarm.loco_train import CONTACT_HEIGHT
        from warpswarm.policies import yaw_frame_to_world

        drv = self.driver
        obs = drv.loco_inputs().detach()
        obs = torch.where(torch.isfinite(obs).all(dim=1, keepdim=True), obs, torch.zeros_like(obs))
        q_target = self.policy.joint_targets(self.policy(obs))
        self.obs.append(obs)
        self.targets.append(q_target)
        self.contact.append((foot_positions(self.world)[..., 2] < CONTACT_HEIGHT).float())
        self._v_world = yaw_frame_to_world(drv.cmd_vel_yaw, drv.cmd_heading)
        self.yaw_ref.append(drv.cmd_heading.clone())
        self.yaw_rate_ref.append(drv.cmd_yaw_rate.clone())
        self.v_ref.append(torch.cat([self._v_world, torch.zeros_like(self._v_world[:, :1])], dim=-1))
        self.world.set_leg_targets(wp.from_torch(q_target.detach().contiguous()))

    def after_step(self) -> None:
        """Advance the gait, record the frame and, after S_l frames, update the locomotion policy."""
        from warpswarm.gait import hip_positions

        drv = self.driver
        events = drv.gait.advance(CONTROL_DT, drv.cmd_vel_yaw.norm(dim=-1))
        drv.gait.latch_liftoff(foot_positions(self.world), events.lifted)
        r = drv.robot
        self.foot_ref.append(drv.gait.swing_reference(hip_positions(r.pos, r.quat), r.lin_vel, self._v_world))
        self.swing.append(drv.gait.swing.float())
        self.snaps.append(self._snapshot())
        if self.skip_contact:
            self.touched |= robots_in_contact(self.world).to(self.device)
        if len(self.targets) == self.steps:
            self.history.append(self.update())
            self._clear()

    def update(self) -> dict[str, float]:
        """One AdamW step of the locomotion policy on the recorded window; returns its loss terms."""
        from warpswarm.loco_train import GRAD_CLIP, anchor_loss, load_window, sanitize_window, swing_loss

        w = {key: torch.stack([s[key] for s in self.snaps]) for key in self.snaps[0]}
        w.update(stance=torch.stack(self.contact), swing=torch.stack(self.swing), foot_ref=torch.stack(self.foot_ref),
                 v_ref=torch.stack(self.v_ref), yaw_ref=torch.stack(self.yaw_ref),
                 yaw_rate_ref=torch.stack(self.yaw_rate_ref))
        w, bad = sanitize_window(w)
        joint_target = torch.stack(self.targets)
        if self.skip_contact:  # the touched robots' joint targets carry no gradient: no surrogate term trains on them
            joint_target = torch.where(self.touched[None, :, None], joint_target.detach(), joint_target)
        load_window(self.surrogate, w)
        result = self.registry(self.surrogate(joint_target))
        swing = swing_loss(joint_target, w)
        anchor = anchor_loss(self.anchor, joint_target, torch.stack(self.obs))
        total = result.total + self.swing_weight * swing + self.anchor_weight * anchor
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        if self.world_size > 1:
            from warpswarm.nav_train import average_gradients

            average_gradients(self.policy, self.world_size)
        torch.nn.utils.clip_grad_norm_(self.policy.parameters(), GRAD_CLIP)
        guard = self.guard.step(self.optimizer, total)  # steps only on a finite loss and finite gradients
        out = {f"loco/{k}": float(v) for k, v in result.terms.items()}
        out.update({"loco/swing": float(swing.detach()), "loco/anchor": float(anchor.detach()),
                    "loco/total": float(total.detach()), "loco/nan_robots": float(bad.float().mean()),
                    "loco/skipped": float(not guard.updated)})
        if self.skip_contact:
            out["loco/contact_excluded"] = float(self.touched.float().mean())
        self.scheduler.step()
        return out

    def pop_metrics(self) -> dict[str, float]:
        """Mean of the locomotion updates since the last call (``loco/updates``: how many)."""
        hist, self.history = self.history, []
        if not hist:
            return {"loco/updates": 0.0}
        keys = hist[0].keys()
        out = {k: sum(h[k] for h in hist) / len(hist) for k in keys}
        out["loco/updates"] = float(len(hist))
        return out

    def on_reset(self, ids: torch.Tensor) -> None:
        """Latch the reset robots' feet as lift-off points (their swing references start from where they stand)."""
        if ids.numel():
            self.driver.gait.latch_liftoff(foot_positions(self.world),
                                           torch.zeros(self.world.n_robots, 4, dtype=torch.bool,
                                                       device=self.device).index_fill_(0, ids.to(self.device), True))
