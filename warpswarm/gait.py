# SPDX-License-Identifier: Apache-2.0
"""Trot gait scheduler and swing-foot reference trajectories (torch, batched over robots, no per-robot loops).

Clock: each robot has a gait phase ``phase`` in cycles, ``phase <- (phase + f * dt) mod 1`` with a per-robot
frequency ``f`` drawn uniformly in 1.7-2.5 Hz (Supp. Table 1). A foot's phase is ``(phase + offset) mod 1`` with
trot offsets FL 0, FR 0.5, RL 0.5, RR 0 (:data:`TROT_PHASE_OFFSETS`), so the diagonal pairs FL+RR and FR+RL are
in anti-phase. Each foot cycle is stance first, then swing: stance while ``foot_phase < 1 - swing_ratio``, swing
for the remaining ``swing_ratio`` (0.5) of the cycle. Swing progress ``s = (foot_phase - (1 - swing_ratio)) /
swing_ratio`` runs 0 -> 1 from lift-off to touchdown. Durations: ``T_stance = (1 - swing_ratio) / f``,
``T_swing = swing_ratio / f``.

Swing reference (the paper's swing-leg loss, Supp. Section 3.8): a quadratic in ``s`` per coordinate through

* ``s = 0``: the lift-off point ``p0`` (the foot position latched when the foot entered swing);
* ``s = 1/2``: the apex ``((p0 + p1) / 2)`` raised by ``apex_height`` (0.08 m) in z;
* ``s = 1``: the landing point ``p1`` from Raibert's heuristic:

  ``p1_xy = p_hip_xy + v_xy * t_left + v_xy * T_stance / 2 + k * (v_xy - v_cmd_xy)``, ``p1_z = ground_height``,

  where ``p_hip`` is the leg's nominal foothold point (the thigh-joint position, :data:`HIP_OFFSETS_BODY`, in world
  coordinates), ``v`` the base velocity, ``v_cmd`` the commanded velocity, ``t_left`` the swing time left (the hip
  is extrapolated to the touchdown moment, as in MIT Cheetah 3's foothold planner), and ``k = sqrt(h / g)`` the
  capture-point gain (0.173 s for the 0.295 m stance height). The ``T_stance / 2`` term centres the stance
  footprint under the hip; the ``k`` term steps towards the velocity error to cancel it. The yaw-rate
  contribution is neglected.

In xy the three points are collinear and equally spaced, so the quadratic degenerates to the straight line
``p0 + s (p1 - p0)``; in z it is the parabola through heights z0, (z0 + z1)/2 + apex_height, z1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from warpswarm_kernels.legs import FOOT_RADIUS, STANCE_HEIGHT

from warpswarm.policies import device_constant, quat_rotate

__all__ = [
    "LEGS",
    "TROT_PHASE_OFFSETS",
    "HIP_OFFSETS_BODY",
    "FOOT_RADIUS",
    "GRAVITY",
    "STANCE_HEIGHT",
    "SPEED_LINK",
    "frequency_for_speed",
    "raibert_gain",
    "foot_phases",
    "stance_mask",
    "swing_progress",
    "phase_features",
    "hip_positions",
    "raibert_landing",
    "quadratic_swing",
    "GaitEvents",
    "TrotGait",
]

LEGS = ("FL", "FR", "RL", "RR")
TROT_PHASE_OFFSETS: tuple[float, float, float, float] = (0.0, 0.5, 0.5, 0.0)
# Thigh-joint positions in the trunk frame (hip origin (+-0.1934, +-0.0465, 0) + thigh offset (0, +-0.0955, 0),
# warpswarm/assets/make_go2.py): with the stance pose the feet sit (nearly) below these points [m].
HIP_OFFSETS_BODY: tuple[tuple[float, float, float], ...] = (
    (0.1934, 0.142, 0.0),
    (0.1934, -0.142, 0.0),
    (-0.1934, 0.142, 0.0),
    (-0.1934, -0.142, 0.0),
)
GRAVITY = 9.81  # [m/s^2]


SPEED_LINK: tuple[float, float] = (0.0, 1.5)
"""Commanded speeds [m/s] that map to the lowest and highest gait frequency (:func:`frequency_for_speed`)."""


def frequency_for_speed(speed: torch.Tensor, freq_range: tuple[float, float] = (1.7, 2.5),
                        speed_link: tuple[float, float] = SPEED_LINK) -> torch.Tensor:
    """Gait frequency for a commanded speed: linear from ``freq_range[0]`` at ``speed_link[0]`` to
    ``freq_range[1]`` at ``speed_link[1]``, clamped.

    The paper samples the frequency in 1.7-2.5 Hz and the maximum speed in 0.51-1.5 m/s; drawn independently, a
    1.7 Hz robot commanded 1.5 m/s needs ``v (1 - swing_ratio) / f`` = 0.44 m strides, past the Go2 leg's reach
    of about +-0.15 m under the hip, and in this simulation the trot controller fell at 1.0 m/s at 1.7 Hz but not at
    2.5 Hz. Tying the frequency to the command keeps every stride within reach and lets the locomotion policy infer
    the frequency from its observed command.

    Args:
        speed: [...] commanded speeds [m/s].

    Returns:
        [...] frequencies [Hz].
    """
    lo, hi = freq_range
    s0, s1 = speed_link
    u = ((speed - s0) / max(s1 - s0, 1e-9)).clamp(0.0, 1.0)
    return lo + (hi - lo) * u


def raibert_gain(height: float = STANCE_HEIGHT, gravity: float = GRAVITY) -> float:
    """Capture-point gain ``sqrt(h / g)`` for the velocity-error term of Raibert's heuristic.

    Args:
        height: Base height [m].
        gravity: Gravity magnitude [m/s^2].

    Returns:
        Gain [s].
    """
    return math.sqrt(height / gravity)


def foot_phases(phase: torch.Tensor, offsets: Sequence[float] = TROT_PHASE_OFFSETS) -> torch.Tensor:
    """Per-foot phases.

    Args:
        phase: [n] gait clock [cycles].
        offsets: Per-foot phase offsets [cycles].

    Returns:
        [n, 4] foot phases in [0, 1).
    """
    off = device_constant(tuple(offsets), phase.dtype, phase.device)
    return torch.remainder(phase.unsqueeze(-1) + off, 1.0)


def stance_mask(foot_phase: torch.Tensor, swing_ratio: float = 0.5) -> torch.Tensor:
    """Feet in stance.

    Args:
        foot_phase: [n, 4] in [0, 1).
        swing_ratio: Swing fraction of the cycle.

    Returns:
        [n, 4] bool, True in stance (``foot_phase < 1 - swing_ratio``).
    """
    return foot_phase < (1.0 - swing_ratio)


def swing_progress(foot_phase: torch.Tensor, swing_ratio: float = 0.5) -> torch.Tensor:
    """Swing progress of each foot.

    Args:
        foot_phase: [n, 4] in [0, 1).
        swing_ratio: Swing fraction of the cycle.

    Returns:
        [n, 4] in [0, 1): 0 at lift-off, -> 1 at touchdown; 0 for stance feet.
    """
    return torch.clamp((foot_phase - (1.0 - swing_ratio)) / swing_ratio, min=0.0)


def phase_features(phase: torch.Tensor) -> torch.Tensor:
    """(sin, cos) of the gait clock, the locomotion policy's first two inputs.

    Args:
        phase: [n] [cycles].

    Returns:
        [n, 2].
    """
    angle = 2.0 * math.pi * phase
    return torch.stack([torch.sin(angle), torch.cos(angle)], dim=-1)


def hip_positions(base_pos: torch.Tensor, base_quat: torch.Tensor) -> torch.Tensor:
    """World positions of the four nominal foothold points (:data:`HIP_OFFSETS_BODY`).

    Args:
        base_pos: [n, 3] trunk position [m].
        base_quat: [n, 4] trunk orientation (x, y, z, w).

    Returns:
        [n, 4, 3] [m].
    """
    offsets = device_constant(HIP_OFFSETS_BODY, base_pos.dtype, base_pos.device)
    return base_pos.unsqueeze(1) + quat_rotate(base_quat.unsqueeze(1), offsets.expand(base_pos.shape[0], 4, 3))


def raibert_landing(hip_pos: torch.Tensor, base_vel: torch.Tensor, cmd_vel: torch.Tensor,
                    stance_duration: torch.Tensor, swing_time_left: torch.Tensor, *,
                    gain: float | None = None, ground_height: float = FOOT_RADIUS) -> torch.Tensor:
    """Raibert landing points ``p_hip + v t_left + v T_stance/2 + k (v - v_cmd)`` (module docstring).

    Args:
        hip_pos: [n, 4, 3] current nominal foothold points, world [m] (:func:`hip_positions`).
        base_vel: [n, 2] or [n, 3] base velocity, world (z ignored) [m/s].
        cmd_vel: [n, 2] commanded velocity, world [m/s].
        stance_duration: [n] stance time T_stance [s].
        swing_time_left: [n, 4] time until each foot lands [s] (0 for stance feet).
        gain: Velocity-error gain k [s]; ``None`` uses :func:`raibert_gain`.
        ground_height: Landing foot-centre height [m].

    Returns:
        [n, 4, 3] landing points, world [m].
    """
    k = raibert_gain() if gain is None else gain
    v = base_vel[..., :2].unsqueeze(1)
    xy = (hip_pos[..., :2] + v * swing_time_left.unsqueeze(-1) + v * (0.5 * stance_duration)[:, None, None]
          + k * (v - cmd_vel.unsqueeze(1)))
    z = torch.full_like(xy[..., :1], ground_height)
    return torch.cat([xy, z], dim=-1)


def quadratic_swing(liftoff: torch.Tensor, landing: torch.Tensor, progress: torch.Tensor,
                    apex_height: float = 0.08) -> torch.Tensor:
    """Quadratic swing trajectory through lift-off (s=0), apex (s=1/2) and landing (s=1).

    Args:
        liftoff: [..., 3] lift-off points [m].
        landing: [..., 3] landing points [m].
        progress: [...] swing progress s in [0, 1].
        apex_height: Apex above the mean of lift-off and landing heights [m].

    Returns:
        [..., 3] reference foot positions [m].
    """
    s = progress.unsqueeze(-1)
    apex = 0.5 * (liftoff + landing)
    apex = torch.cat([apex[..., :2], apex[..., 2:] + apex_height], dim=-1)
    # Lagrange basis on the nodes 0, 1/2, 1.
    b0 = 2.0 * (s - 0.5) * (s - 1.0)
    bm = -4.0 * s * (s - 1.0)
    b1 = 2.0 * s * (s - 0.5)
    return b0 * liftoff + bm * apex + b1 * landing


class GaitEvents(NamedTuple):
    """Contact-schedule transitions produced by one :meth:`TrotGait.advance`."""

    lifted: torch.Tensor
    """[n, 4] bool: foot went from stance to swing this step."""
    touched_down: torch.Tensor
    """[n, 4] bool: foot went from swing to stance this step."""


class TrotGait:
    """Per-robot trot clocks with lift-off latching and swing references.

    Typical use per control step::

        events = gait.advance(dt)
        gait.latch_liftoff(foot_pos, events.lifted)
        ref = gait.swing_reference(hip_positions(base_pos, base_quat), base_vel, cmd_vel)
        loss_s = ((foot_pos - ref) ** 2).sum(-1)[gait.swing].mean()

    Args:
        n_robots: Number of robots.
        freq_range: Uniform range of the gait frequency [Hz].
        swing_ratio: Swing fraction of each foot's cycle.
        apex_height: Swing apex height [m].
        gain: Raibert velocity-error gain [s]; ``None`` uses :func:`raibert_gain`.
        ground_height: Landing foot-centre height [m].
        device: Torch device.
        generator: RNG for frequencies (and random phases); ``None`` uses torch's global RNG.
        speed_link: Speeds [m/s] mapped to the ends of ``freq_range`` when :meth:`advance` gets command speeds
            (:func:`frequency_for_speed`); ``None`` keeps the uniformly sampled frequencies.
    """

    def __init__(self, n_robots: int, *, freq_range: tuple[float, float] = (1.7, 2.5), swing_ratio: float = 0.5,
                 apex_height: float = 0.08, gain: float | None = None, ground_height: float = FOOT_RADIUS,
                 device: torch.device | str = "cpu", generator: torch.Generator | None = None,
                 speed_link: tuple[float, float] | None = SPEED_LINK) -> None:
        if not 0.0 < swing_ratio < 1.0:
            raise ValueError(f"swing_ratio must lie in (0, 1), got {swing_ratio}")
        if not 0.0 < freq_range[0] <= freq_range[1]:
            raise ValueError(f"freq_range must be 0 < min <= max, got {freq_range}")
        self.n_robots = n_robots
        self.speed_link = speed_link
        self.freq_range = (float(freq_range[0]), float(freq_range[1]))
        self.swing_ratio = float(swing_ratio)
        self.apex_height = float(apex_height)
        self.gain = raibert_gain() if gain is None else float(gain)
        self.ground_height = float(ground_height)
        self.device = torch.device(device)
        self.generator = generator
        self.freq = torch.empty(n_robots, device=self.device)
        self.phase = torch.zeros(n_robots, device=self.device)
        self.liftoff_pos = torch.zeros(n_robots, 4, 3, device=self.device)
        self.reset()

    def reset(self, ids: torch.Tensor | None = None, *, foot_pos: torch.Tensor | None = None,
              random_phase: bool = False) -> None:
        """Resample frequencies and restart the clocks of some robots.

        Args:
            ids: [k] robot indices (long or bool mask); ``None`` resets all.
            foot_pos: [k, 4, 3] current foot positions of those robots, latched as lift-off points (feet that
                start in swing need one). Without it, the lift-off points are left unchanged.
            random_phase: Start at a uniform random phase instead of 0.
        """
        if ids is None:
            ids = torch.arange(self.n_robots, device=self.device)
        elif ids.dtype == torch.bool:
            ids = ids.nonzero().squeeze(-1)
        k = ids.numel()
        lo, hi = self.freq_range
        u = torch.rand(k, generator=self.generator, device=self.device)
        self.freq[ids] = lo + (hi - lo) * u
        if random_phase:
            self.phase[ids] = torch.rand(k, generator=self.generator, device=self.device)
        else:
            self.phase[ids] = 0.0
        if foot_pos is not None:
            self.liftoff_pos[ids] = foot_pos.to(self.liftoff_pos.dtype)

    @property
    def foot_phase(self) -> torch.Tensor:
        """[n, 4] per-foot phases in [0, 1)."""
        return foot_phases(self.phase)

    @property
    def stance(self) -> torch.Tensor:
        """[n, 4] bool stance mask."""
        return stance_mask(self.foot_phase, self.swing_ratio)

    @property
    def swing(self) -> torch.Tensor:
        """[n, 4] bool swing mask."""
        return ~self.stance

    @property
    def progress(self) -> torch.Tensor:
        """[n, 4] swing progress in [0, 1); 0 in stance."""
        return swing_progress(self.foot_phase, self.swing_ratio)

    @property
    def stance_duration(self) -> torch.Tensor:
        """[n] T_stance [s]."""
        return (1.0 - self.swing_ratio) / self.freq

    @property
    def swing_duration(self) -> torch.Tensor:
        """[n] T_swing [s]."""
        return self.swing_ratio / self.freq

    @property
    def swing_time_left(self) -> torch.Tensor:
        """[n, 4] time until touchdown for swing feet, 0 for stance feet [s]."""
        left = (1.0 - self.progress) * self.swing_duration.unsqueeze(-1)
        return torch.where(self.swing, left, torch.zeros_like(left))

    def phase_features(self) -> torch.Tensor:
        """[n, 2] (sin, cos) of the clock for :func:`warpswarm.policies.loco_observation`."""
        return phase_features(self.phase)

    def advance(self, dt: float, command_speed: torch.Tensor | None = None) -> GaitEvents:
        """Advance every clock by ``dt``.

        Args:
            dt: Time step [s]; must satisfy ``f * dt < min(swing_ratio, 1 - swing_ratio)`` so no phase is skipped.
            command_speed: [n] commanded speeds [m/s]; when given (and ``speed_link`` is set), each robot's frequency
                first follows its command (:func:`frequency_for_speed`).

        Returns:
            :class:`GaitEvents` of this step.
        """
        if dt * self.freq_range[1] >= min(self.swing_ratio, 1.0 - self.swing_ratio):
            raise ValueError(f"dt = {dt} s skips whole stance/swing phases at {self.freq_range[1]} Hz")
        if command_speed is not None and self.speed_link is not None:
            self.freq = frequency_for_speed(command_speed.to(self.freq.dtype), self.freq_range, self.speed_link)
        before = self.stance
        self.phase = torch.remainder(self.phase + self.freq * dt, 1.0)
        after = self.stance
        return GaitEvents(lifted=before & ~after, touched_down=~before & after)

    def latch_liftoff(self, foot_pos: torch.Tensor, mask: torch.Tensor) -> None:
        """Store the current foot positions as lift-off points where ``mask`` is set.

        Args:
            foot_pos: [n, 4, 3] foot positions, world [m] (detached: the reference is a target).
            mask: [n, 4] bool, typically :attr:`GaitEvents.lifted`.
        """
        self.liftoff_pos = torch.where(mask.unsqueeze(-1), foot_pos.detach().to(self.liftoff_pos.dtype),
                                       self.liftoff_pos)

    def landing_points(self, hip_pos: torch.Tensor, base_vel: torch.Tensor, cmd_vel: torch.Tensor) -> torch.Tensor:
        """Raibert landing points for all feet (:func:`raibert_landing`).

        Args:
            hip_pos: [n, 4, 3] nominal foothold points, world [m].
            base_vel: [n, 2|3] base velocity, world [m/s].
            cmd_vel: [n, 2] commanded velocity, world [m/s].

        Returns:
            [n, 4, 3] [m].
        """
        return raibert_landing(hip_pos, base_vel, cmd_vel, self.stance_duration, self.swing_time_left,
                               gain=self.gain, ground_height=self.ground_height)

    def swing_reference(self, hip_pos: torch.Tensor, base_vel: torch.Tensor, cmd_vel: torch.Tensor) -> torch.Tensor:
        """Reference foot positions on the quadratic swing curve (meaningful where :attr:`swing` is set).

        Args:
            hip_pos: [n, 4, 3] nominal foothold points, world [m].
            base_vel: [n, 2|3] base velocity, world [m/s].
            cmd_vel: [n, 2] commanded velocity, world [m/s].

        Returns:
            [n, 4, 3] [m]; stance feet get their lift-off point (s = 0).
        """
        landing = self.landing_points(hip_pos, base_vel, cmd_vel)
        return quadratic_swing(self.liftoff_pos, landing, self.progress, self.apex_height)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Clock state for checkpoints."""
        return {"freq": self.freq.clone(), "phase": self.phase.clone(), "liftoff_pos": self.liftoff_pos.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_dict` output."""
        for name in ("freq", "phase", "liftoff_pos"):
            current = getattr(self, name)
            value = state[name]
            if value.shape != current.shape:
                raise ValueError(f"gait state {name!r}: shape {tuple(value.shape)} != {tuple(current.shape)}")
            setattr(self, name, value.to(device=current.device, dtype=current.dtype).clone())
