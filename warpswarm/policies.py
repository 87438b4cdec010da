# SPDX-License-Identifier: Apache-2.0
"""Locomotion and navigation policies (paper Supplementary Table 2) and their observation/command conventions.

Frames and conventions: world is Z-up; quaternions are ``(x, y, z, w)`` as in Newton/Warp; the *yaw frame* is the
world frame rotated by the robot's yaw only (x forward along the heading, y left, z up), so it ignores roll and
pitch. Joint order everywhere: FL, FR, RL, RR x (hip, thigh, calf).

Locomotion policy
-----------------
:class:`LocoPolicy` is an MLP 35 -> 256 -> 256 -> 12 with ReLU. Its output is the joint-target *offset from the
stance pose* ``q_ref`` [rad] that the paper's action loss ``||q_ref||^2`` penalises; the raw network output is
multiplied by :data:`LOCO_ACTION_SCALE` = 0.25 rad per unit, as Unitree's Go2 RL setup does (``default + 0.25 *
action``), so a unit-scale network output moves a joint by ~14 deg. The PD target is
``STANCE_JOINT_POS + q_ref``.

The 35 inputs follow Supp. Table 2 in order (:data:`LOCO_OBS_FIELDS`, built by :func:`loco_observation`):

===================  ====  ==================================================================  =====
field                size  content [unit]                                                      scale
===================  ====  ==================================================================  =====
``gait_phase``       2     sin, cos of 2 pi phase; phase is the trot clock in cycles [-]       1
``target_velocity``  3     commanded vx, vy in the yaw frame [m/s] and yaw rate [rad/s]        1
``target_yaw``       1     heading error wrap(yaw_ref - yaw) [rad]                             1
``base_ang_vel``     3     base angular velocity in the body frame [rad/s]                     0.25
``roll_pitch``       2     base roll, pitch [rad]                                              1
``joint_pos``        12    joint angles minus the stance pose [rad]                            1
``joint_vel``        12    joint velocities [rad/s]                                            0.05
===================  ====  ==================================================================  =====

The "3 target velocity components + 1 target yaw" are read as legged_gym's command vector ``(lin_vel_x,
lin_vel_y, ang_vel_yaw, heading)``: the table lists a separate target yaw, and the paper's locomotion losses need
both a planned yaw rate (the yaw component of omega_ref) and a planned yaw (the reference orientation). The target
yaw enters as an error relative to the current yaw because the observation carries no absolute yaw. The scales are
legged_gym's ``obs_scales`` (ang_vel 0.25, dof_vel 0.05), bringing every input to order one.

Navigation policy
-----------------
:class:`NavPolicy` is Supp. Table 2's network::

    depth [n,1,12,16] -> Conv(1->32,k2,s2) -> LReLU -> Conv(32->64,k3) -> LReLU -> Conv(64->128,k3) -> LReLU
                      -> flatten (128 x 2 x 4 = 1024) -> Linear(1024->192) --+
    obs [n,9] -> Linear(9->192, weights x 0.5 at init) ---------------------+-> sum -> LReLU -> GRUCell(192)
                                                               h_new -> LReLU -> Linear(192->4) -> out [n,4]

"Linear (192->4) with LeakyReLU activation" is read as the LeakyReLU applied to the GRU state *before* the output
layer, so the outputs stay unbounded and signed (the bounded maps below do the limiting); a LeakyReLU after the
last layer would make negative velocities and yaw rates 20x weaker than positive ones. As in the predecessor
DiffPhysDrone: LeakyReLU slope 0.05, a LeakyReLU also after the sum, bias-free convolutions and image projection,
and the output layer's weights scaled by 0.01 at init so the first commands are near zero.

Observation (9, :data:`NAV_OBS_FIELDS`, built by :func:`nav_observation`):

===================  ====  ==============================================================================
field                size  content [unit]
===================  ====  ==============================================================================
``target_velocity``  2     goal direction x min(distance, max_speed), yaw frame [m/s] (DiffPhysDrone's cap)
``max_speed``        1     this robot's maximum speed, drawn in 0.51-1.5 m/s [m/s]
``base_velocity``    2     current base linear velocity, yaw frame [m/s]
``yaw_rate``         1     current base yaw rate (world z angular velocity) [rad/s]
``up_body``          3     world +z expressed in the body frame [-]; (0, 0, 1) when level
===================  ====  ==============================================================================

Why these: the paper names the goal velocity (2, yaw frame) and the current velocity as inputs; the maximum speed
varies per robot (Supp. Table 1), so the policy must be told it to track it; the yaw rate is the rotational half of
odometry (the policy commands a yaw rate, and the lagged response is only observable through it); the up vector
is DiffPhysDrone's attitude input, here telling the network how trunk pitch/roll during the trot tilts the camera
rows (12 rows over 58 deg, ~4.8 deg each). A previous-command input is left out because the GRU state already
determines the previous output exactly (``out = head(lrelu(h))``).

Output (4, :data:`NAV_ACTION_FIELDS`, mapped by :func:`nav_command`): the four locomotion command inputs,
so the navigation policy drives the locomotion policy directly:

* ``out[0:2]`` = u -> velocity setpoint in the yaw frame ``v = max_speed * u * tanh(|u|) / |u|`` [m/s]: radial
  saturation keeps the direction, bounds the speed by the robot's maximum speed and is smooth everywhere;
* ``out[2]`` -> yaw-rate command ``max_yaw_rate * tanh(out[2])`` [rad/s];
* ``out[3]`` -> planned heading ``yaw + max_heading_offset * tanh(out[3])`` [rad]: the paper's locomotion
  reference orientation is "flat with a yaw angle planned by the navigation policy", and its direction losses
  align the forward axis with the planned and target velocities, so the planned yaw is the fourth output.

Depth input: ``[n, 1, 12, 16]`` (:data:`NAV_DEPTH_SHAPE`, fixed by the 1024-wide flatten) as produced by
:func:`warpswarm.camera.normalize_depth` (``3 / clamp(d, 0.3, 24) - 0.6``, DiffPhysDrone's inverse depth) on the
sensor's 16 x 12 image; the camera model and the normalisation live in :mod:`warpswarm.camera`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import nn
from warpswarm_kernels.legs import STANCE_POSE

__all__ = [
    "ObsField",
    "field_slices",
    "STANCE_JOINT_POS",
    "LOCO_ACTION_SCALE",
    "LOCO_OBS_FIELDS",
    "LOCO_OBS_SLICES",
    "LOCO_OBS_DIM",
    "LOCO_ACTION_DIM",
    "NAV_OBS_FIELDS",
    "NAV_OBS_SLICES",
    "NAV_OBS_DIM",
    "NAV_ACTION_FIELDS",
    "NAV_ACTION_SLICES",
    "NAV_ACTION_DIM",
    "NAV_HIDDEN_DIM",
    "NAV_LEAKY_SLOPE",
    "NAV_DEPTH_SHAPE",
    "DEFAULT_MAX_YAW_RATE",
    "DEFAULT_MAX_HEADING_OFFSET",
    "LocoPolicy",
    "NavPolicy",
    "NavCommand",
    "loco_observation",
    "nav_observation",
    "nav_command",
    "target_velocity",
    "world_to_yaw_frame",
    "yaw_frame_to_world",
    "quat_rotate",
    "quat_rotate_inverse",
    "quat_to_rpy",
    "wrap_angle",
]


class ObsField(NamedTuple):
    """One named block of a flat observation or action vector."""

    name: str
    size: int
    unit: str
    description: str
    scale: float = 1.0


def field_slices(fields: Sequence[ObsField]) -> dict[str, slice]:
    """Column slices of each field in a flat vector laid out as ``fields``.

    Args:
        fields: Ordered field list.

    Returns:
        ``{name: slice(start, stop)}``.
    """
    out, start = {}, 0
    for f in fields:
        out[f.name] = slice(start, start + f.size)
        start += f.size
    return out


# Go2 stance pose (hip +0.1 left / -0.1 right, thigh 0.8 front / 1.0 rear, calf -1.5 rad), flattened in the order
# FL, FR, RL, RR x (hip, thigh, calf).
STANCE_JOINT_POS: tuple[float, ...] = tuple(angle for leg in STANCE_POSE for angle in leg)
LOCO_ACTION_SCALE = 0.25  # rad per unit network output (unitree_rl_gym go2_config action_scale)
LOCO_ACTION_DIM = 12

LOCO_OBS_FIELDS: tuple[ObsField, ...] = (
    ObsField("gait_phase", 2, "-", "sin(2 pi phase), cos(2 pi phase) of the trot clock"),
    ObsField("target_velocity", 3, "m/s, m/s, rad/s", "commanded vx, vy (yaw frame) and yaw rate"),
    ObsField("target_yaw", 1, "rad", "heading error wrap(yaw_ref - yaw)"),
    ObsField("base_ang_vel", 3, "rad/s", "base angular velocity, body frame", 0.25),
    ObsField("roll_pitch", 2, "rad", "base roll and pitch"),
    ObsField("joint_pos", 12, "rad", "joint angles minus STANCE_JOINT_POS"),
    ObsField("joint_vel", 12, "rad/s", "joint velocities", 0.05),
)
LOCO_OBS_SLICES = field_slices(LOCO_OBS_FIELDS)
LOCO_OBS_DIM = sum(f.size for f in LOCO_OBS_FIELDS)

NAV_OBS_FIELDS: tuple[ObsField, ...] = (
    ObsField("target_velocity", 2, "m/s", "goal direction x min(distance, max_speed), yaw frame (x fwd, y left)"),
    ObsField("max_speed", 1, "m/s", "this robot's maximum speed"),
    ObsField("base_velocity", 2, "m/s", "current base linear velocity, yaw frame"),
    ObsField("yaw_rate", 1, "rad/s", "current base yaw rate (world z angular velocity)"),
    ObsField("up_body", 3, "-", "world +z axis expressed in the body frame; (0, 0, 1) when level"),
)
NAV_OBS_SLICES = field_slices(NAV_OBS_FIELDS)
NAV_OBS_DIM = sum(f.size for f in NAV_OBS_FIELDS)

NAV_ACTION_FIELDS: tuple[ObsField, ...] = (
    ObsField("velocity", 2, "-", "u; velocity setpoint (yaw frame) = max_speed * u * tanh(|u|) / |u| [m/s]"),
    ObsField("yaw_rate", 1, "-", "yaw-rate command = max_yaw_rate * tanh(out) [rad/s]"),
    ObsField("heading_offset", 1, "-", "planned heading = yaw + max_heading_offset * tanh(out) [rad]"),
)
NAV_ACTION_SLICES = field_slices(NAV_ACTION_FIELDS)
NAV_ACTION_DIM = sum(f.size for f in NAV_ACTION_FIELDS)
NAV_HIDDEN_DIM = 192
NAV_LEAKY_SLOPE = 0.05  # DiffPhysDrone's LeakyReLU slope

NAV_DEPTH_SHAPE = (1, 12, 16)  # (channels, height, width) of one depth input

DEFAULT_MAX_YAW_RATE = 1.0  # [rad/s]; unitree_rl_gym Go2 ang_vel_yaw command range
DEFAULT_MAX_HEADING_OFFSET = math.pi / 2  # [rad]

_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------------------------------
# Small batched geometry helpers (torch, quaternions xyzw)
# ---------------------------------------------------------------------------------------------------------------


def wrap_angle(angle: torch.Tensor) -> torch.Tensor:
    """Wrap angles to [-pi, pi).

    Args:
        angle: Any shape [rad].

    Returns:
        Same shape [rad].
    """
    return torch.remainder(angle + math.pi, _TWO_PI) - math.pi


@functools.lru_cache(maxsize=256)
def _constant(values: tuple, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    # an ordinary tensor even when first asked for under torch.inference_mode (rsl-rl rolls out in it): a cached
    # inference tensor could not be saved for backward by a later training step
    with torch.inference_mode(False):
        return torch.tensor(values, dtype=dtype, device=device)


def device_constant(values: Sequence, dtype: torch.dtype, device: torch.device | str) -> torch.Tensor:
    """A constant tensor made once per (values, dtype, device) and reused (read-only: never modify it in place).

    Building a small tensor from Python numbers on a CUDA device is a host-to-device copy from pageable memory,
    which waits for the stream to drain; the per-frame paths (gait, observations, foot positions) use this instead.
    """
    key = tuple(tuple(v) if isinstance(v, (list, tuple)) else v for v in values)
    return _constant(key, dtype, torch.device(device))


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors by unit quaternions.

    Args:
        q: [..., 4] (x, y, z, w).
        v: [..., 3], broadcastable against q's batch shape.

    Returns:
        [..., 3] ``R(q) v``.
    """
    qv, v = torch.broadcast_tensors(q[..., :3], v)
    w = q[..., 3:4]
    t = 2.0 * torch.linalg.cross(qv, v, dim=-1)
    return v + w * t + torch.linalg.cross(qv, t, dim=-1)


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors by the inverse of unit quaternions (world -> body for a body-to-world q).

    Args:
        q: [..., 4] (x, y, z, w).
        v: [..., 3].

    Returns:
        [..., 3] ``R(q)^T v``.
    """
    q_conj = torch.cat([-q[..., :3], q[..., 3:4]], dim=-1)
    return quat_rotate(q_conj, v)


def quat_to_rpy(q: torch.Tensor) -> torch.Tensor:
    """Roll, pitch, yaw (intrinsic z-y'-x'', i.e. R = Rz(yaw) Ry(pitch) Rx(roll)) of unit quaternions.

    Args:
        q: [..., 4] (x, y, z, w).

    Returns:
        [..., 3] (roll, pitch, yaw) [rad].
    """
    x, y, z, w = q.unbind(-1)
    roll = torch.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = torch.asin(torch.clamp(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return torch.stack([roll, pitch, yaw], dim=-1)


def world_to_yaw_frame(vec_xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Express horizontal world vectors in the yaw frame.

    Args:
        vec_xy: [n, 2] world-frame x, y.
        yaw: [n] [rad].

    Returns:
        [n, 2] (forward, left) components.
    """
    c, s = torch.cos(yaw), torch.sin(yaw)
    x, y = vec_xy[..., 0], vec_xy[..., 1]
    return torch.stack([c * x + s * y, -s * x + c * y], dim=-1)


def yaw_frame_to_world(vec_xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Express yaw-frame horizontal vectors in the world frame (inverse of :func:`world_to_yaw_frame`).

    Args:
        vec_xy: [n, 2] (forward, left).
        yaw: [n] [rad].

    Returns:
        [n, 2] world x, y.
    """
    c, s = torch.cos(yaw), torch.sin(yaw)
    x, y = vec_xy[..., 0], vec_xy[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)


# ---------------------------------------------------------------------------------------------------------------
# Locomotion
# ---------------------------------------------------------------------------------------------------------------


def _scaled(fields: Sequence[ObsField], parts: Sequence[torch.Tensor]) -> torch.Tensor:
    blocks = []
    for f, part in zip(fields, parts, strict=True):
        if part.shape[-1] != f.size:
            raise ValueError(f"observation field {f.name!r}: expected last dim {f.size}, got {tuple(part.shape)}")
        blocks.append(part * f.scale if f.scale != 1.0 else part)
    return torch.cat(blocks, dim=-1)


def loco_observation(
    phase: torch.Tensor,
    cmd_vel_xy: torch.Tensor,
    cmd_yaw_rate: torch.Tensor,
    yaw_error: torch.Tensor,
    base_ang_vel: torch.Tensor,
    roll_pitch: torch.Tensor,
    joint_pos: torch.Tensor,
    joint_vel: torch.Tensor,
    stance: torch.Tensor | None = None,
) -> torch.Tensor:
    """Build the 35 locomotion inputs in Supp. Table 2 order (layout :data:`LOCO_OBS_FIELDS`).

    Args:
        phase: [n] trot clock in cycles (any real; only its fractional part matters) [-].
        cmd_vel_xy: [n, 2] commanded velocity in the yaw frame [m/s].
        cmd_yaw_rate: [n] commanded yaw rate [rad/s].
        yaw_error: [n] wrap(yaw_ref - yaw) [rad].
        base_ang_vel: [n, 3] base angular velocity in the body frame [rad/s].
        roll_pitch: [n, 2] base roll and pitch [rad].
        joint_pos: [n, 12] absolute joint angles [rad].
        joint_vel: [n, 12] joint velocities [rad/s].
        stance: [12] stance pose subtracted from ``joint_pos``; defaults to :data:`STANCE_JOINT_POS`.

    Returns:
        [n, 35] float tensor, each field multiplied by its layout scale.
    """
    if stance is None:
        stance = device_constant(STANCE_JOINT_POS, joint_pos.dtype, joint_pos.device)
    angle = _TWO_PI * phase
    parts = (
        torch.stack([torch.sin(angle), torch.cos(angle)], dim=-1),
        torch.cat([cmd_vel_xy, cmd_yaw_rate.unsqueeze(-1)], dim=-1),
        yaw_error.unsqueeze(-1),
        base_ang_vel,
        roll_pitch,
        joint_pos - stance,
        joint_vel,
    )
    return _scaled(LOCO_OBS_FIELDS, parts)


class LocoPolicy(nn.Module):
    """Locomotion MLP (Supp. Table 2): 35 -> [256, 256] ReLU -> 12 joint-target offsets from stance [rad].

    Args:
        hidden: Hidden layer widths.
        action_scale: Radians per unit network output.
        output_init_scale: Multiplier on the output layer's initial weights and zeroed bias, so an untrained policy
            commands (almost) the stance pose rather than random joint targets.
    """

    def __init__(self, hidden: Sequence[int] = (256, 256), action_scale: float = LOCO_ACTION_SCALE,
                 output_init_scale: float = 0.01) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = LOCO_OBS_DIM
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        out = nn.Linear(width, LOCO_ACTION_DIM)
        with torch.no_grad():
            out.weight.mul_(output_init_scale)
            out.bias.zero_()
        layers.append(out)
        self.net = nn.Sequential(*layers)
        self.action_scale = float(action_scale)
        self.register_buffer("stance", torch.tensor(STANCE_JOINT_POS, dtype=torch.float32), persistent=False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Joint-target offsets from the stance pose.

        Args:
            obs: [n, 35] from :func:`loco_observation`.

        Returns:
            [n, 12] q_ref offsets [rad].
        """
        return self.action_scale * self.net(obs)

    def joint_targets(self, q_offset: torch.Tensor) -> torch.Tensor:
        """Absolute PD targets for offsets returned by :meth:`forward`.

        Args:
            q_offset: [n, 12] [rad].

        Returns:
            [n, 12] ``STANCE_JOINT_POS + q_offset`` [rad].
        """
        return self.stance.to(q_offset.dtype) + q_offset


# ---------------------------------------------------------------------------------------------------------------
# Navigation
# ---------------------------------------------------------------------------------------------------------------


def target_velocity(goal_xy: torch.Tensor, pos_xy: torch.Tensor, max_speed: torch.Tensor) -> torch.Tensor:
    """Velocity towards the goal, capped at the maximum speed (slows within ``max_speed`` metres of the goal).

    Args:
        goal_xy: [n, 2] world [m].
        pos_xy: [n, 2] world [m].
        max_speed: [n] [m/s].

    Returns:
        [n, 2] world-frame target velocity [m/s]; zero at the goal.
    """
    delta = goal_xy - pos_xy
    dist = torch.linalg.vector_norm(delta, dim=-1)
    speed = torch.minimum(dist, max_speed)
    return delta * (speed / dist.clamp_min(1e-9)).unsqueeze(-1)


def nav_observation(
    target_vel: torch.Tensor,
    max_speed: torch.Tensor,
    base_vel: torch.Tensor,
    yaw: torch.Tensor,
    yaw_rate: torch.Tensor,
    up_body: torch.Tensor,
) -> torch.Tensor:
    """Build the 9 navigation inputs (layout :data:`NAV_OBS_FIELDS`).

    Args:
        target_vel: [n, 2] world-frame target velocity from :func:`target_velocity` [m/s].
        max_speed: [n] [m/s].
        base_vel: [n, 2] or [n, 3] world-frame base linear velocity (z ignored) [m/s].
        yaw: [n] base yaw [rad].
        yaw_rate: [n] base yaw rate [rad/s].
        up_body: [n, 3] world +z in the body frame, e.g. ``quat_rotate_inverse(q, e_z)`` [-].

    Returns:
        [n, 9].
    """
    parts = (
        world_to_yaw_frame(target_vel, yaw),
        max_speed.unsqueeze(-1),
        world_to_yaw_frame(base_vel[..., :2], yaw),
        yaw_rate.unsqueeze(-1),
        up_body,
    )
    return _scaled(NAV_OBS_FIELDS, parts)


class NavCommand(NamedTuple):
    """Physical commands decoded from the navigation output (all batched over robots)."""

    vel_world: torch.Tensor
    """[n, 2] velocity setpoint in the world frame [m/s]."""
    vel_yaw_frame: torch.Tensor
    """[n, 2] the same in the yaw frame (locomotion ``target_velocity[0:2]``) [m/s]."""
    yaw_rate: torch.Tensor
    """[n] yaw-rate command [rad/s]."""
    heading_offset: torch.Tensor
    """[n] planned heading minus the yaw at command time (locomotion ``target_yaw`` at that time) [rad]."""
    heading: torch.Tensor
    """[n] planned absolute heading, wrapped to [-pi, pi) [rad]."""


def nav_command(out: torch.Tensor, yaw: torch.Tensor, max_speed: torch.Tensor, *,
                max_yaw_rate: float = DEFAULT_MAX_YAW_RATE,
                max_heading_offset: float = DEFAULT_MAX_HEADING_OFFSET) -> NavCommand:
    """Map raw navigation outputs to bounded physical commands (differentiable everywhere).

    Args:
        out: [n, 4] raw :class:`NavPolicy` output.
        yaw: [n] robot yaw when the command is issued [rad].
        max_speed: [n] or scalar maximum speed [m/s].
        max_yaw_rate: Yaw-rate bound [rad/s].
        max_heading_offset: Planned-heading offset bound [rad].

    Returns:
        :class:`NavCommand`; ``|vel| < max_speed``, ``|yaw_rate| < max_yaw_rate``.
    """
    u = out[..., NAV_ACTION_SLICES["velocity"]]
    # sqrt(|u|^2 + eps) keeps the gradient finite at u = 0, where tanh(r) / r -> 1.
    r = torch.sqrt((u * u).sum(-1, keepdim=True) + 1e-12)
    max_speed = torch.as_tensor(max_speed, dtype=out.dtype, device=out.device)
    vel_yaw = u * (torch.tanh(r) / r) * (max_speed.unsqueeze(-1) if max_speed.dim() else max_speed)
    yaw_rate = max_yaw_rate * torch.tanh(out[..., NAV_ACTION_SLICES["yaw_rate"]].squeeze(-1))
    offset = max_heading_offset * torch.tanh(out[..., NAV_ACTION_SLICES["heading_offset"]].squeeze(-1))
    return NavCommand(yaw_frame_to_world(vel_yaw, yaw), vel_yaw, yaw_rate, offset, wrap_angle(yaw + offset))


class NavPolicy(nn.Module):
    """Recurrent depth navigation network of Supp. Table 2 (module docstring gives the layout and choices).

    Args:
        obs_dim: Observation width (9).
        hidden_dim: GRU width (192).
        action_dim: Output width (4).
        obs_init_scale: Multiplier on the observation projection's initial weights (0.5 in the paper).
        head_init_scale: Multiplier on the output layer's initial weights (0.01, DiffPhysDrone).
    """

    def __init__(self, obs_dim: int = NAV_OBS_DIM, hidden_dim: int = NAV_HIDDEN_DIM, action_dim: int = NAV_ACTION_DIM,
                 obs_init_scale: float = 0.5, head_init_scale: float = 0.01) -> None:
        super().__init__()
        slope = NAV_LEAKY_SLOPE
        self.stem = nn.Sequential(
            nn.Conv2d(1, 32, kernel_size=2, stride=2, bias=False),  # 1x12x16 -> 32x6x8
            nn.LeakyReLU(slope),
            nn.Conv2d(32, 64, kernel_size=3, bias=False),  # -> 64x4x6
            nn.LeakyReLU(slope),
            nn.Conv2d(64, 128, kernel_size=3, bias=False),  # -> 128x2x4
            nn.LeakyReLU(slope),
            nn.Flatten(),
            nn.Linear(128 * 2 * 4, hidden_dim, bias=False),
        )
        self.obs_proj = nn.Linear(obs_dim, hidden_dim)
        self.gru = nn.GRUCell(hidden_dim, hidden_dim)
        self.head = nn.Linear(hidden_dim, action_dim, bias=False)
        self.act = nn.LeakyReLU(slope)
        with torch.no_grad():
            self.obs_proj.weight.mul_(obs_init_scale)
            self.head.weight.mul_(head_init_scale)
        self.hidden_dim = hidden_dim

    def init_hidden(self, n: int, device: torch.device | str | None = None,
                    dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """Zero GRU state for ``n`` robots (also the state after a robot reset).

        Returns:
            [n, hidden_dim].
        """
        return torch.zeros(n, self.hidden_dim, device=device, dtype=dtype)

    def image_features(self, depth: torch.Tensor) -> torch.Tensor:
        """CNN branch only.

        Args:
            depth: [n, 1, 12, 16] normalised depth (:func:`warpswarm.camera.normalize_depth`).

        Returns:
            [n, hidden_dim].
        """
        return self.stem(depth)

    def forward(self, depth: torch.Tensor, obs: torch.Tensor,
                h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One recurrent step.

        Args:
            depth: [n, 1, 12, 16] normalised depth (:func:`warpswarm.camera.normalize_depth`).
            obs: [n, 9] from :func:`nav_observation`.
            h: [n, 192] GRU state (:meth:`init_hidden` at episode start).

        Returns:
            (out [n, 4] raw outputs for :func:`nav_command`, h_new [n, 192]).
        """
        x = self.act(self.stem(depth) + self.obs_proj(obs))
        h_new = self.gru(x, h)
        return self.head(self.act(h_new)), h_new
