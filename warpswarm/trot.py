# SPDX-License-Identifier: Apache-2.0
"""A model-based trot controller for the Go2: Raibert footholds, quadratic swing curves and analytic leg IK.

It serves two purposes: a reference behaviour the locomotion policy is initialised from (``train/loco.py
--init heuristic`` distils it into the MLP before the surrogate-gradient training starts, see
:mod:`warpswarm.loco_distill`), and a baseline the trained policy is compared with in ``train/loco.py --eval``.

Per control step, in the trunk frame, each foot follows the gait clock of :class:`warpswarm.gait.TrotGait`:

* stance (stance progress ``u`` 0 -> 1): the foot slides backwards under its nominal foothold,
  ``p = p_nom - (v_cmd + w_cmd x r) T_stance (u - 1/2)``, which pushes the trunk at the commanded velocity;
* swing (swing progress ``s`` 0 -> 1): from the lift-off point ``p_nom - d/2`` to the Raibert landing point
  ``p_nom + d/2 + k (v - v_cmd)`` (``d = (v_cmd + w_cmd x r) T_stance``, ``k`` the capture-point gain), straight
  in xy, with the parabola of :func:`warpswarm.gait.quadratic_swing` in z (apex ``apex_height``);

and the joint targets are the inverse kinematics of those foot points (:func:`leg_ik`). The nominal footholds are
the feet of the stance pose (:data:`warpswarm_kernels.legs.STANCE_POSE`) lowered by ``stance_push``: with two
legs carrying the robot the PD springs (kp 40) compress about twice as much as in a four-legged stand.
"""

from __future__ import annotations

import math

import torch
from warpswarm_kernels.legs import (
    CALF_LENGTH,
    FOOT_SPHERE_OFFSET,
    HIP_ORIGINS,
    HIP_TO_THIGH_Y,
    STANCE_POSE,
    THIGH_LENGTH,
)

from warpswarm.policies import device_constant

_SIDE = (1.0, -1.0, 1.0, -1.0)
HEADING_GAIN = 2.0
"""Yaw-rate correction per radian of heading error added to the yaw-rate command [1/s]."""
_CALF_EFF = math.hypot(CALF_LENGTH, FOOT_SPHERE_OFFSET[0])
_CALF_DELTA = math.atan2(-FOOT_SPHERE_OFFSET[0], CALF_LENGTH)


def leg_fk(q: torch.Tensor) -> torch.Tensor:
    """Foot-sphere centres in the trunk frame for joint angles ``q`` [..., 12] (FL, FR, RL, RR x hip, thigh,
    calf); returns [..., 4, 3] [m]. Same chain as :func:`warpswarm_kernels.legs.leg_kernels`."""
    q = q.reshape(*q.shape[:-1], 4, 3)
    hip, thigh, calf = q[..., 0], q[..., 1], q[..., 2]
    side = device_constant(_SIDE, q.dtype, q.device)
    origin = device_constant(HIP_ORIGINS, q.dtype, q.device)
    t12 = thigh + calf
    x = -THIGH_LENGTH * torch.sin(thigh) + FOOT_SPHERE_OFFSET[0] * torch.cos(t12) - CALF_LENGTH * torch.sin(t12)
    z = -THIGH_LENGTH * torch.cos(thigh) - FOOT_SPHERE_OFFSET[0] * torch.sin(t12) - CALF_LENGTH * torch.cos(t12)
    d = side * HIP_TO_THIGH_Y
    ch, sh = torch.cos(hip), torch.sin(hip)
    return torch.stack([origin[:, 0] + x, origin[:, 1] + ch * d - sh * z, sh * d + ch * z], dim=-1)


def leg_ik(feet: torch.Tensor) -> torch.Tensor:
    """Joint angles that put the foot-sphere centres at ``feet`` [..., 4, 3] (trunk frame) [m]; returns [..., 12].

    Knee-backwards branch (calf angle negative), as the Go2 stands. Unreachable points are clamped to the leg's
    reach, so the result is always finite.
    """
    origin = device_constant(HIP_ORIGINS, feet.dtype, feet.device)
    side = device_constant(_SIDE, feet.dtype, feet.device)
    rel = feet - origin
    ty, tz = rel[..., 1], rel[..., 2]
    d = side * HIP_TO_THIGH_Y
    # hip roll: (ty, tz) is the hip-frame point (d, hz) rotated by the hip angle about x
    hz = -torch.sqrt(torch.clamp(ty * ty + tz * tz - d * d, min=1e-6))
    hip = torch.atan2(tz, ty) - torch.atan2(hz, d)
    hip = torch.atan2(torch.sin(hip), torch.cos(hip))
    # sagittal two-link: thigh l1, effective calf L at angle offset delta (the foot sphere sits 2 mm behind)
    x = rel[..., 0]
    l1, L = THIGH_LENGTH, _CALF_EFF
    r2 = torch.clamp(x * x + hz * hz, min=(0.05) ** 2, max=(l1 + L - 1e-4) ** 2)
    cos_knee = torch.clamp((r2 - l1 * l1 - L * L) / (2 * l1 * L), -1.0, 1.0)
    phi = -torch.acos(cos_knee)
    beta = torch.atan2(L * torch.sin(phi), l1 + L * torch.cos(phi))
    thigh = torch.atan2(-x, -hz) - beta
    calf = phi - _CALF_DELTA
    return torch.stack([hip, thigh, calf], dim=-1).reshape(*feet.shape[:-2], 12)


class TrotController:
    """Heuristic trot (module docstring), batched over robots.

    Args:
        stance_push: How far below the stance-pose feet the stance feet are commanded [m].
        apex_height: Swing apex above the stance foot height [m].
        gain: Raibert velocity-error gain [s].
        lead: The targets are those of this much later in the gait cycle (the PD-driven legs lag the targets) [s].
        x_shift: ``None``: the nominal footholds are the stance-pose feet; a number: they sit under the hip joints,
            shifted by this in x [m].
        slow_yaw_gain, slow_stance_lead: ``yaw_gain`` and ``stance_lead`` for commanded speeds up to ``slow_until``;
            between ``slow_until`` and ``fast_from`` they blend linearly into ``yaw_gain`` / ``stance_lead``, which
            hold from ``fast_from`` on. ``None``: one value at every speed. (A strong yaw-rate feedback and a longer
            stance lead halve the yaw wobble and sway at 0.5-1 m/s but topple robots at 1.5 m/s:
            results/loco/teacher_sweep.md.)
        slow_until, fast_from: Commanded speeds bounding the blend [m/s].
        slow_forward_only: Weight the slow values further by the forward share of the command, ``(max(vx, 0) /
            |v|)^2`` (1 standing): walking forward gets them, sideways and backwards the fast values. (The strong
            yaw feedback makes the controller's joint targets hard to regress from the policy's observation; a
            policy distilled from it stops walking sideways: docs/locomotion.md.)
        device: torch device.
    """

    def __init__(self, *, stance_push: float = 0.03, apex_height: float = 0.08, gain: float = 0.17,
                 x_shift: float | None = None, vel_gain: float = 0.0, yaw_gain: float = 0.0, lead: float = 0.0,
                 stance_lead: float | None = None, anchor: float = 0.0, attitude_gain: float = 0.0,
                 x_offset: float = 0.0, max_dv: float | None = None, slow_yaw_gain: float | None = None,
                 slow_stance_lead: float | None = None, slow_until: float = 1.0, fast_from: float = 1.5,
                 slow_forward_only: bool = False, device: torch.device | str = "cpu") -> None:
        if not 0.0 <= slow_until < fast_from:
            raise ValueError(f"need 0 <= slow_until < fast_from, got {slow_until}, {fast_from}")
        if slow_stance_lead is not None and stance_lead is None:
            raise ValueError("slow_stance_lead blends into stance_lead: give stance_lead too")
        self.device = torch.device(device)
        stance = torch.tensor(STANCE_POSE, dtype=torch.float32, device=self.device).reshape(12)
        self.nominal = leg_fk(stance)  # [4, 3]
        if x_shift is not None:
            self.nominal[:, 0] = torch.tensor([o[0] for o in HIP_ORIGINS], device=self.device) + x_shift
        self.nominal[:, 0] += x_offset
        self.nominal[:, 2] -= stance_push
        self.apex_height = float(apex_height)
        self.gain = float(gain)
        self.vel_gain = float(vel_gain)
        self.yaw_gain = float(yaw_gain)
        self.lead = float(lead)
        self.stance_lead = stance_lead
        self.anchor = float(anchor)
        self.attitude_gain = float(attitude_gain)
        self.max_dv = max_dv
        self.slow_yaw_gain = slow_yaw_gain
        self.slow_stance_lead = slow_stance_lead
        self.slow_until = float(slow_until)
        self.fast_from = float(fast_from)
        self.slow_forward_only = bool(slow_forward_only)

    def _by_command(self, slow: float | None, fast: float, cmd_vel: torch.Tensor):
        """``fast`` where no slow value is set; else per robot ([n] tensor), ``slow`` up to ``slow_until``
        blending into ``fast`` at ``fast_from`` (commanded speed ``|cmd_vel|``; with ``slow_forward_only`` the
        slow share is also scaled by the command's forward share)."""
        if slow is None:
            return fast
        speed = cmd_vel.norm(dim=-1)
        t = ((speed - self.slow_until) / (self.fast_from - self.slow_until)).clamp(0.0, 1.0)
        if self.slow_forward_only:
            forward = torch.where(speed > 1e-3, cmd_vel[:, 0].clamp(min=0.0) / speed.clamp(min=1e-3),
                                  torch.ones_like(speed))
            t = 1.0 - (1.0 - t) * forward * forward
        return float(slow) + (float(fast) - float(slow)) * t

    def yaw_command(self, cmd_vel_body: torch.Tensor, cmd_yaw_rate: torch.Tensor,
                    yaw_rate: torch.Tensor | None) -> torch.Tensor:
        """The yaw rate [n] the stance legs are asked to produce: the command plus ``yaw_gain`` (scheduled by
        ``slow_yaw_gain``) times its error against the realised ``yaw_rate`` (none without it) [rad/s]."""
        if yaw_rate is None or not (self.yaw_gain or self.slow_yaw_gain):
            return cmd_yaw_rate
        gain = self._by_command(self.slow_yaw_gain, self.yaw_gain, cmd_vel_body)
        return cmd_yaw_rate + gain * (cmd_yaw_rate - yaw_rate)

    def targets(self, gait, cmd_vel_body: torch.Tensor, cmd_yaw_rate: torch.Tensor,
                vel_body: torch.Tensor, yaw_rate: torch.Tensor | None = None,
                joint_q: torch.Tensor | None = None, roll_pitch: torch.Tensor | None = None) -> torch.Tensor:
        """Joint targets [n, 12] for the gait's current phase.

        Args:
            gait: :class:`warpswarm.gait.TrotGait` (phases, swing ratio, frequencies).
            cmd_vel_body: [n, 2] commanded velocity in the yaw (≈ trunk) frame [m/s].
            cmd_yaw_rate: [n] [rad/s].
            vel_body: [n, 2] realised trunk velocity in the same frame [m/s].
            yaw_rate: [n] realised yaw rate [rad/s] (for ``yaw_gain``).
        """
        nom = self.nominal.unsqueeze(0)  # [1, 4, 3]
        w = self.yaw_command(cmd_vel_body, cmd_yaw_rate, yaw_rate)[:, None]
        dv = (1.0 + self.vel_gain) * (cmd_vel_body - vel_body)
        if self.max_dv is not None:
            dv = dv.clamp(-self.max_dv, self.max_dv)
        v = vel_body + dv
        # foot velocity the stance legs must produce: v + w x r (r the nominal foothold)
        foot_v = torch.stack([v[:, None, 0] - w * nom[..., 1],
                              v[:, None, 1] + w * nom[..., 0]], dim=-1)  # [n, 4, 2]
        t_stance = gait.stance_duration[:, None, None]
        stride = foot_v * t_stance
        fp = gait.foot_phase
        if self.lead:
            fp = torch.remainder(fp + self.lead * gait.freq[:, None], 1.0)
        ratio = gait.swing_ratio
        stance = fp < (1.0 - ratio)
        u = (fp / (1.0 - ratio)).clamp(0, 1)
        s = ((fp - (1.0 - ratio)) / ratio).clamp(0, 1)
        xy_stance = nom[..., :2] - stride * (u[..., None] - 0.5)
        if self.stance_lead is not None:
            # feedback form: a little behind where the foot is now, so the PD drives it backwards at about foot_v
            stance_lead = self._by_command(self.slow_stance_lead, self.stance_lead, cmd_vel_body)
            if torch.is_tensor(stance_lead):
                stance_lead = stance_lead[:, None, None]
            fb = leg_fk(joint_q)[..., :2] - foot_v * stance_lead
            xy_stance = self.anchor * xy_stance + (1.0 - self.anchor) * fb
            # a foot in the air (spawn drop, stumble) is not carried backwards by the feedback past its stroke
            reach = 0.6 * stride.abs() + 0.03
            xy_stance = torch.maximum(torch.minimum(xy_stance, nom[..., :2] + reach), nom[..., :2] - reach)
        err = (vel_body - v)[:, None, :]
        lift = nom[..., :2] - 0.5 * stride
        land = nom[..., :2] + 0.5 * stride + self.gain * err
        xy_swing = lift + s[..., None] * (land - lift)
        z = nom[..., 2] + self.apex_height * 4.0 * s * (1.0 - s)
        z = torch.where(stance, nom[..., 2].expand_as(z), z)
        xy = torch.where(stance[..., None], xy_stance, xy_swing)
        feet = torch.cat([xy, z[..., None]], dim=-1)
        if roll_pitch is not None and self.attitude_gain:
            # tilt the planned footholds against the trunk tilt: extends the legs on the low side (levels the trunk)
            rp = -self.attitude_gain * roll_pitch
            cr, sr = torch.cos(rp[:, 0])[:, None], torch.sin(rp[:, 0])[:, None]
            cp, sp = torch.cos(rp[:, 1])[:, None], torch.sin(rp[:, 1])[:, None]
            x, y, zz = feet[..., 0], feet[..., 1], feet[..., 2]
            # Ry(-pitch), then Rx(-roll)
            x1 = cp * x - sp * zz
            z1 = sp * x + cp * zz
            y2 = cr * y + sr * z1
            z2 = -sr * y + cr * z1
            feet = torch.stack([x1, y2, z2], dim=-1)
        return leg_ik(feet)

    def act(self, gait, robot, cmd_vel_yaw: torch.Tensor, cmd_yaw_rate: torch.Tensor,
            heading: torch.Tensor) -> torch.Tensor:
        """Joint targets from a robot's state (:class:`warpswarm.rollout.RobotTensors`) and commands: velocity in
        the frame of the planned ``heading``, yaw rate plus :data:`HEADING_GAIN` times the heading error; the
        interface of :func:`warpswarm.loco_eval.evaluate_policy`."""
        cmd_body, yaw_rate, vel_body = self.body_commands(robot, cmd_vel_yaw, cmd_yaw_rate, heading)
        return self.targets(gait, cmd_body, yaw_rate, vel_body, robot.ang_vel_body[:, 2], robot.leg_q,
                            robot.rpy[:, :2])

    @staticmethod
    def body_commands(robot, cmd_vel_yaw: torch.Tensor, cmd_yaw_rate: torch.Tensor, heading: torch.Tensor):
        """What :meth:`act` hands :meth:`targets`: the commanded velocity in the robot's yaw frame [n, 2], the yaw
        rate with :data:`HEADING_GAIN` times the heading error added [n] and the realised velocity [n, 2]."""
        from warpswarm.policies import world_to_yaw_frame, wrap_angle, yaw_frame_to_world

        cmd_body = world_to_yaw_frame(yaw_frame_to_world(cmd_vel_yaw, heading), robot.yaw)
        yaw_rate = cmd_yaw_rate + HEADING_GAIN * wrap_angle(heading - robot.yaw)
        return cmd_body, yaw_rate, world_to_yaw_frame(robot.lin_vel[:, :2], robot.yaw)
