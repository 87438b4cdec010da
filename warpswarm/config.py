# SPDX-License-Identifier: Apache-2.0
"""Frozen configuration dataclasses and the command line generated from them.

Every field carries a unit and a one-line docstring (the string literal under the field); those docstrings are
also the ``--help`` text of the generated CLI. Figures come from the paper's Supplementary Tables 1-2 and
Supplementary Sections 2-3 unless a field's docstring names another source.

CLI rules (:func:`add_dataclass_args`): a field ``control_hz`` becomes ``--control-hz``; a nested dataclass field
``sim`` contributes ``--sim.control-hz``; ``bool`` fields get ``--flag`` / ``--no-flag``; fixed-length tuples take
that many values (``--max-speed-range 0.6 1.2``); ``Literal`` fields restrict the choices; ``str | None`` accepts
``none``. ``allow_abbrev`` is off so a misspelt flag is an error, never a silent prefix match.

Example::

    cfg = parse_config(NavTrainConfig, ["--robots-per-env", "8", "--sim.substeps", "2"])
    d = config_to_dict(cfg)            # JSON-safe
    assert config_from_dict(NavTrainConfig, d) == cfg
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import math
import textwrap
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

from warpswarm.camera import POLICY_CAMERA, CameraConfig
from warpswarm.losses import LocoLossConfig, NavLossConfig

__all__ = [
    "SimConfig",
    "NavTrainConfig",
    "LocoTrainConfig",
    "add_dataclass_args",
    "config_from_namespace",
    "parse_config",
    "config_to_dict",
    "config_from_dict",
    "field_docs",
]

T = TypeVar("T")


def _check_range(name: str, value: tuple[float, float], low: float = -math.inf) -> None:
    if len(value) != 2 or not (low <= value[0] <= value[1]):
        raise ValueError(f"{name} must be (min, max) with {low} <= min <= max, got {value}")


def _check_positive(obj: Any, *names: str) -> None:
    for name in names:
        if not getattr(obj, name) > 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be > 0, got {getattr(obj, name)}")


def _check_nonnegative(obj: Any, *names: str) -> None:
    for name in names:
        if not getattr(obj, name) >= 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be >= 0, got {getattr(obj, name)}")


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Forward simulation (Newton ``SolverMuJoCo``) settings shared by both trainers."""

    control_hz: float = 60.0
    """Control (frame) rate at which the locomotion policy acts and states are read [Hz] (Supp. Table 1)."""
    substeps: int = 4
    """Physics substeps per control frame [-]; the physics step is ``dt = 1 / (control_hz * substeps)``."""
    device: str = "auto"
    """Warp/torch device: ``cpu``, ``cuda``, ``cuda:N``, or ``auto`` (``cuda:0`` when CUDA exists, else ``cpu``)."""
    solver: Literal["auto", "mujoco_cpu", "mujoco_warp"] = "auto"
    """Forward engine: MuJoCo C on the CPU, MuJoCo-Warp, or ``auto`` (MuJoCo C on CPU devices, Warp on CUDA)."""
    constraint_solver: Literal["auto", "cg", "newton"] = "auto"
    """MuJoCo constraint solver; ``auto`` picks Newton's method on MuJoCo's C engine (sparse, fast there) and CG on
    MuJoCo-Warp, where the dense nv x nv Newton factorisation grows ~cubically with robots in one world (NOTES.md)."""
    contact_gap: float = 0.01
    """Contact detection gap [m]; the 0.1 m default made ~55 mostly inactive contacts per robot (NOTES.md)."""
    nconmax_per_robot: int = 48
    """MuJoCo-Warp contact buffer per robot [-]; Newton's automatic estimate overflowed in big worlds (NOTES.md)."""
    njmax_per_robot: int = 216
    """MuJoCo-Warp constraint-row buffer per robot [-] (NOTES.md)."""
    iterations: int | None = None
    """Cap on the constraint solver's iterations per physics step [-]; ``None`` keeps MuJoCo's 100."""
    ls_iterations: int | None = None
    """Cap on the solver's line-search iterations [-]; ``None`` keeps MuJoCo's 50."""
    tolerance: float | None = None
    """Constraint solver convergence tolerance [-]; ``None`` keeps MuJoCo's 1e-8."""
    memory_check: bool = True
    """Refuse a shared MuJoCo world whose set-up would not fit in the available memory (its pair tables grow with
    the square of the collision shapes: ~20 GB for 512 maze robots); ``--no-sim.memory-check`` builds anyway."""

    def __post_init__(self) -> None:
        _check_positive(self, "control_hz", "substeps", "contact_gap", "nconmax_per_robot", "njmax_per_robot")
        for name in ("iterations", "ls_iterations", "tolerance"):
            if getattr(self, name) is not None:
                _check_positive(self, name)

    def cpu_engine(self) -> str:
        """The engine these settings run on a CPU device, as the trainers' CPU notice names it."""
        return "MuJoCo-Warp on Warp's CPU" if self.solver == "mujoco_warp" else "MuJoCo's C engine"

    def world_kwargs(self) -> dict:
        """Keyword arguments of :class:`warpswarm.world.SwarmWorld` taken from these settings."""
        return {
            "backend": self.solver,
            "substeps": self.substeps,
            "contact_gap": self.contact_gap,
            "solver": None if self.constraint_solver == "auto" else self.constraint_solver,
            "iterations": self.iterations,
            "ls_iterations": self.ls_iterations,
            "tolerance": self.tolerance,
            "nconmax_per_robot": self.nconmax_per_robot,
            "njmax_per_robot": self.njmax_per_robot,
            "memory_check": self.memory_check,
        }

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_hz

    @property
    def dt(self) -> float:
        """Physics substep [s]."""
        return 1.0 / (self.control_hz * self.substeps)


@dataclass(frozen=True, kw_only=True)
class NavTrainConfig:
    """Navigation policy training (Supp. Table 1, navigation column)."""

    run_name: str = "nav"
    """Run folder name under the runs root (checkpoints, config.json, metrics)."""
    seed: int = 0
    """Seed for python, numpy and torch RNGs [-]."""
    scene: str = "forest"
    """Scene name (a ``scenes/<name>.usda``) or a path to a ``.usda`` file; ``training`` for the paper's training
    scenes, or a comma-separated list (``training,ring_exits_wide``) cycled over the environments."""
    envs: int = 4
    """Independent environments (worlds) [-]."""
    robots_per_env: int = 96
    """Robots per environment [-]."""
    opt_steps: int = 1250
    """Optimisation steps [-]."""
    sim_steps_per_opt_step: int = 80
    """Control frames (60 Hz) per optimisation step [-] (80 frames = 20 policy steps at 15 Hz)."""
    policy_hz: float = 15.0
    """Navigation policy rate [Hz]; must divide ``sim.control_hz``."""
    episode_timeout: float = 20.0
    """Maximum simulated time of an episode before its robots are reset [s]."""
    lr: float = 1e-3
    """AdamW learning rate at step 0 [-]."""
    lr_min: float = 1e-5
    """Cosine annealing floor reached at the last step [-]."""
    betas: tuple[float, float] = (0.5, 0.95)
    """AdamW (beta1, beta2) [-]."""
    weight_decay: float = 0.01
    """AdamW decoupled weight decay [-] (torch default; the paper gives none)."""
    max_speed_range: tuple[float, float] = (0.51, 1.5)
    """Per-robot maximum speed drawn uniformly from this range [m/s]."""
    max_yaw_rate: float = 1.0
    """Yaw-rate command bound |omega_z| [rad/s] (unitree_rl_gym's Go2 command range)."""
    max_heading_offset: float = math.pi / 2
    """Bound of the planned heading relative to the current yaw [rad]."""
    grad_decay: float = 0.4
    """Per-second decay of gradients through time, multiplied as grad_decay**dt per step [-] (DiffPhysDrone)."""
    freeze_loco: bool = True
    """Keep the locomotion policy fixed (loaded from ``loco_checkpoint``) while training navigation;
    ``--no-freeze-loco`` trains it too (Algorithm 1, :mod:`warpswarm.joint_loco`)."""
    freeze_nav: bool = False
    """Keep the navigation policy fixed (its weights from ``init_checkpoint``) and train only the locomotion policy,
    in the navigation scenes' crowds with the navigation policy's commands; needs ``--no-freeze-loco``. The
    navigation policy then runs without gradients: no navigation backward pass and no navigation update (the
    navigation losses are still computed and logged)."""
    loco_sim_steps_per_opt_step: int = 20
    """With ``--no-freeze-loco``: control frames per locomotion update (S_l) [-]; must then divide
    ``sim_steps_per_opt_step``."""
    loco_lr: float = 1e-3
    """With ``--no-freeze-loco``: locomotion AdamW learning rate at step 0 [-] (Supp. Table 1)."""
    loco_lr_min: float = 1e-4
    """With ``--no-freeze-loco``: cosine floor of the locomotion learning rate [-]."""
    loco_anchor_weight: float = 100.0
    """With ``--no-freeze-loco``: weight of the squared joint-target distance to the policy the run started from
    [1/rad^2] (as ``LocoTrainConfig.anchor_weight``; 0 disables)."""
    loco_skip_contact: bool = False
    """With ``--no-freeze-loco``: leave out of the locomotion gradient every robot that touched another robot in
    the window (a MuJoCo contact between their geoms at any frame). The single-body surrogate has no
    other robots, so it cannot explain a window in which one pushed this robot; the robots still walk, and the
    windows after a push (starting from the pushed state) still train."""
    loco_loss: LocoLossConfig = field(default_factory=lambda: LocoLossConfig(angular_velocity=0.01))
    """With ``--no-freeze-loco``: locomotion loss coefficients (the committed policy's: the paper's, α_ω = 0.01)."""
    loco_checkpoint: str | None = "default"
    """Locomotion checkpoint to load: ``default`` = the committed trained policy
    (``warpswarm/assets/policies/loco_go2.pt``), a path, or ``none`` (freshly initialised, robots hold their stance;
    only sensible with --no-freeze-loco)."""
    init_checkpoint: str | None = None
    """Navigation checkpoint whose policy weights start a new run (fine-tuning: optimiser and learning-rate schedule
    start afresh): ``default`` = the committed policy (``warpswarm/assets/policies/nav_go2.pt``), a path, or
    ``None`` (freshly initialised). Ignored on ``--resume``, which restores the run's own checkpoint."""
    checkpoint_every: int = 50
    """Write a periodic checkpoint every this many optimisation steps (``latest.pt`` is written every step) [-]."""
    target_guidance: Literal["straight", "geodesic", "committed", "right_hand"] = "straight"
    """Target velocity of the losses: ``straight`` = the paper's (toward the goal, or the scene's fixed direction);
    ``geodesic`` = along the shortest obstacle-free path to the goal region wherever the straight line is blocked
    (training only: the policy's observation keeps the straight target; :mod:`warpswarm.guidance`); ``committed`` =
    ``geodesic``, but a robot already walking round the other side of its straight line keeps that side (the way
    round a fence met head-on is then the one the robot took, which its observation shows, not the nearer one,
    which its camera may not see); ``right_hand`` = ``committed``, and a robot meeting a wall head-on that walks
    neither way yet goes round on its right."""
    target_guidance_inflate: float = 0.2
    """With ``--target-guidance`` other than ``straight``: how far the guide's shortest paths keep from the geometry
    (:class:`warpswarm.guidance.GeodesicGuide`'s ``inflate``) [m]. At 0.2 the paths round a fence pass an exit's posts
    closer than the Go2's half-length. Measured (docs/navigation.md, session 43): told to the policy at run time, 0.5
    brought as many of 96 robots out of the circular fence as 0.2 (250 and 253 of 384), and a fine-tune trained on
    0.5 brought fewer out than one on 0.2 (137 and 162 of 288)."""
    loss: NavLossConfig = field(default_factory=NavLossConfig)
    """Loss coefficients."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Forward simulation."""
    camera: CameraConfig = field(default_factory=lambda: POLICY_CAMERA)
    """Depth camera and its noise model (warpswarm.camera)."""

    def __post_init__(self) -> None:
        _check_positive(self, "envs", "robots_per_env", "opt_steps", "sim_steps_per_opt_step", "policy_hz",
                        "episode_timeout", "lr", "lr_min", "max_yaw_rate", "max_heading_offset", "checkpoint_every")
        _check_range("max_speed_range", self.max_speed_range, low=0.0)
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"betas must lie in [0, 1), got {self.betas}")
        if self.lr_min > self.lr:
            raise ValueError(f"lr_min ({self.lr_min}) must not exceed lr ({self.lr})")
        ratio = self.sim.control_hz / self.policy_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"policy_hz ({self.policy_hz}) must divide sim.control_hz ({self.sim.control_hz})")
        if self.sim_steps_per_opt_step % round(ratio):
            raise ValueError("sim_steps_per_opt_step must be a whole number of policy steps")
        _check_positive(self, "loco_sim_steps_per_opt_step", "loco_lr", "loco_lr_min")
        if not self.freeze_loco and self.sim_steps_per_opt_step % self.loco_sim_steps_per_opt_step:
            raise ValueError(f"loco_sim_steps_per_opt_step ({self.loco_sim_steps_per_opt_step}) must divide "
                             f"sim_steps_per_opt_step ({self.sim_steps_per_opt_step})")
        if self.freeze_nav and self.freeze_loco:
            raise ValueError("--freeze-nav trains only the locomotion policy: add --no-freeze-loco")
        if self.freeze_nav and self.init_checkpoint in (None, "none"):
            raise ValueError("--freeze-nav keeps the navigation policy as loaded: give --init-checkpoint (default or a "
                             "path); a fresh network would only stand still")
        if self.target_guidance_inflate < 0:
            raise ValueError(f"target_guidance_inflate must be >= 0, got {self.target_guidance_inflate}")
        if self.loco_anchor_weight < 0:
            raise ValueError(f"loco_anchor_weight must be >= 0, got {self.loco_anchor_weight}")

    @property
    def robots(self) -> int:
        """Total robots over all environments [-]."""
        return self.envs * self.robots_per_env

    @property
    def frames_per_policy_step(self) -> int:
        """Control frames per navigation policy step [-] (4 at 60 Hz / 15 Hz)."""
        return round(self.sim.control_hz / self.policy_hz)


@dataclass(frozen=True, kw_only=True)
class LocoTrainConfig:
    """Locomotion policy training (Supp. Table 1, locomotion column)."""

    run_name: str = "loco"
    """Run folder name under the runs root (checkpoints, config.json, metrics)."""
    seed: int = 0
    """Seed for python, numpy and torch RNGs [-]."""
    envs: int = 1
    """Independent environments (worlds) [-]."""
    robots_per_env: int = 96
    """Robots per environment [-]."""
    grid_spacing: float = 3.0
    """Distance between neighbouring robots' start spots on the flat ground [m]. At 3 m the robots rarely meet; a
    smaller spacing (down to 1 m) puts them among each other, as in a swarm (docs/locomotion.md, session 25: the
    policies of the 1 m/s recipe turn over among other robots). A fallen robot respawns at its spot, or at a free one
    0.8 m clear of the others."""
    opt_steps: int = 5000
    """Optimisation steps [-]."""
    sim_steps_per_opt_step: int = 20
    """Control frames (60 Hz, one policy step each) per optimisation step [-]."""
    episode_timeout: float = 20.0
    """Maximum simulated time of an episode before its robots are reset [s]."""
    lr: float = 1e-3
    """AdamW learning rate at step 0 [-]."""
    lr_min: float = 1e-4
    """Cosine annealing floor reached at the last step [-]."""
    betas: tuple[float, float] = (0.5, 0.95)
    """AdamW (beta1, beta2) [-]."""
    weight_decay: float = 0.01
    """AdamW decoupled weight decay [-] (torch default; the paper gives none)."""
    max_speed_range: tuple[float, float] = (0.51, 1.5)
    """Per-robot maximum commanded speed drawn uniformly from this range [m/s]."""
    full_speed_share: float = 0.0
    """Share of new commands whose speed is the robot's maximum speed instead of a uniform draw below it (the
    uniform draw under a maximum uniform in 0.51-1.5 m/s puts about 3 in 1,000 commands above 1.4 m/s) [-]."""
    max_yaw_rate: float = 1.0
    """Yaw-rate commands drawn from [-max_yaw_rate, max_yaw_rate] [rad/s] (unitree_rl_gym's Go2 range)."""
    max_heading_offset: float = math.pi / 2
    """Bound of the commanded heading relative to the current yaw [rad] (matches the navigation output)."""
    gait_freq_range: tuple[float, float] = (1.7, 2.5)
    """Per-robot trot frequency drawn uniformly from this range [Hz]."""
    swing_ratio: float = 0.5
    """Fraction of a gait cycle each foot spends in swing [-]."""
    reset_random_phase: bool = False
    """Start a reset robot's gait clock at a uniform random phase instead of 0, as the evaluation starts every robot
    (``python train/loco.py --eval``); with 0 every start from standing is at the same point of the trot [-]."""
    swing_apex_height: float = 0.08
    """Swing foot apex above the mean of lift-off and landing heights [m]."""
    fall_roll: float = 0.5
    """A robot whose |roll| exceeds this has fallen and is reset [rad]."""
    fall_pitch: float = 0.5
    """A robot whose |pitch| exceeds this has fallen and is reset [rad]."""
    fall_min_height: float = 0.15
    """A robot whose base is lower than this (about half the 0.295 m stance) has fallen and is reset [m]."""
    push_interval: float = 0.0
    """Mean time between random pushes of each robot [s] (0: none). A push adds a horizontal velocity of up to
    ``push_velocity`` in a random direction to the trunk in the simulation (as legged_gym's ``push_robots``), so the
    policy meets the knocks of a crowd; the surrogate does not model it."""
    push_velocity: float = 0.5
    """Largest velocity change of a push, per horizontal axis [m/s]."""
    checkpoint_every: int = 250
    """Write ``latest.pt`` and a periodic ``step_<N>.pt`` every this many optimisation steps (and at the last); a
    resumed run recomputes the steps after the last one [-]."""
    command_warmup: int = 0
    """Commanded speeds and yaw rates are scaled by min(1, step / command_warmup) (a curriculum; 0 disables) [steps]."""
    init: str = "heuristic"
    """Policy initialisation before the surrogate-gradient steps: ``none`` (fresh MLP) or ``heuristic`` (DAgger
    distillation of the model-based trot controller, :mod:`warpswarm.loco_distill`)."""
    distill_iters: int = 400
    """DAgger iterations (one 20-frame window each) for ``init = heuristic`` [-]."""
    distill_updates_per_iter: int = 8
    """Regression updates (batches of 2,048 from the DAgger buffer) after each distillation window [-]. With the slow
    teacher (below) 32 halved the final fit error against 8 (docs/locomotion.md)."""
    distill_max_speed: float = 1.5
    """Commanded speeds during distillation are capped here [m/s] (the controller walks up to 1.5 m/s since its
    stance feedback lead is 0.05 s; with 0.08 s it fell above ~1.2 m/s)."""
    distill_full_speed_share: float | None = None
    """``full_speed_share`` during the distillation (``None``: the same as the gradient stage) [-]."""
    teacher_slow_yaw_gain: float | None = None
    """With ``init = heuristic``: the trot controller's yaw-rate feedback gain at commanded speeds up to 1 m/s,
    blending into its 1.0 at 1.5 m/s (``TrotController.slow_yaw_gain``; ``None``: 1.0 at every speed). 6 with
    ``teacher_slow_stance_lead`` 0.065 halves the controller's yaw wobble and tracks 1 m/s at 0.095 m/s RMSE
    (results/loco/teacher_sweep.md) [-]."""
    teacher_slow_stance_lead: float | None = None
    """With ``init = heuristic``: the controller's stance feedback lead up to 1 m/s, blending into its 0.05 s at
    1.5 m/s (``TrotController.slow_stance_lead``; ``None``: 0.05 s at every speed) [s]."""
    teacher_slow_forward_only: bool = False
    """With the two settings above: apply them in proportion to the forward share of the command, (max(vx, 0) /
    |v|)^2, so sideways and backward commands get the usual teacher (``TrotController.slow_forward_only``; a policy
    distilled from the slow teacher at every heading stopped walking sideways: README, locomotion)."""
    anchor_weight: float = 100.0
    """With ``init = heuristic``: weight of the squared distance [1/rad^2] between the policy's joint offsets and
    the distilled policy's on each window's observations, added to the surrogate loss (a trust region that keeps
    the gait the distillation found while the surrogate gradient improves tracking; 0 disables). At 10 the
    gradient stage lost the distilled gait's 1.5 m/s and sideways-1 m/s walking within 250 updates (README)."""
    loss: LocoLossConfig = field(default_factory=lambda: LocoLossConfig(angular_velocity=0.01))
    """Loss coefficients: the paper's, except alpha_omega = 0.01 instead of 1. With alpha_omega = 1 the angular-velocity
    term (its gradient acts through ground-reaction-force moments about the trunk, ~300x the leverage of the linear
    terms) drove the joint offsets from 0.7 to 17 rad^2 and 27 % of the robots fell per window within 250 steps,
    even anchored to the distilled policy; with 0.01 the same run kept 0 falls (docs/locomotion.md)."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Forward simulation."""

    def __post_init__(self) -> None:
        if self.init not in ("none", "heuristic"):
            raise ValueError(f"init must be 'none' or 'heuristic', got {self.init!r}")
        _check_positive(self, "envs", "robots_per_env", "opt_steps", "sim_steps_per_opt_step", "episode_timeout",
                        "lr", "lr_min", "max_yaw_rate", "max_heading_offset", "swing_apex_height",
                        "fall_roll", "fall_pitch", "fall_min_height", "checkpoint_every")
        _check_range("max_speed_range", self.max_speed_range, low=0.0)
        _check_range("gait_freq_range", self.gait_freq_range, low=1e-6)
        for name in ("full_speed_share", "distill_full_speed_share"):
            value = getattr(self, name)
            if value is not None and not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {value}")
        if not 0.0 < self.swing_ratio < 1.0:
            raise ValueError(f"swing_ratio must lie in (0, 1), got {self.swing_ratio}")
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"betas must lie in [0, 1), got {self.betas}")
        if self.lr_min > self.lr:
            raise ValueError(f"lr_min ({self.lr_min}) must not exceed lr ({self.lr})")
        for name in ("teacher_slow_yaw_gain", "teacher_slow_stance_lead"):
            value = getattr(self, name)
            if value is not None and not value >= 0:
                raise ValueError(f"{name} must be >= 0 or None, got {value}")
        if self.distill_updates_per_iter < 1:
            raise ValueError(f"distill_updates_per_iter must be >= 1, got {self.distill_updates_per_iter}")
        _check_nonnegative(self, "push_interval", "push_velocity")
        if not self.grid_spacing >= 1.0:
            raise ValueError(f"grid_spacing must be >= 1 m (robots start in each other below that), got "
                             f"{self.grid_spacing}")

    @property
    def robots(self) -> int:
        """Total robots over all environments [-]."""
        return self.envs * self.robots_per_env


# ---------------------------------------------------------------------------------------------------------------
# Field docstrings
# ---------------------------------------------------------------------------------------------------------------


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass, read from its source.

    Args:
        cls: A dataclass type.

    Returns:
        ``{field_name: docstring}`` for every field documented by a string literal right below it; empty when the
        source is unavailable (e.g. a class defined in an interactive session).
    """
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    body = ast.parse(source).body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


# ---------------------------------------------------------------------------------------------------------------
# Type handling
# ---------------------------------------------------------------------------------------------------------------


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _is_optional(tp: Any) -> tuple[bool, Any]:
    """(True, inner) for ``X | None``; (False, tp) otherwise."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return True, args[0]
        raise TypeError(f"unsupported union type {tp}")
    return False, tp


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _flag(prefix: str, name: str) -> str:
    return "--" + prefix + name.replace("_", "-")


def _dest(prefix: str, name: str) -> str:
    return (prefix + name).replace(".", "__")


def _scalar_parser(tp: Any, optional: bool):
    if tp is bool:
        raise TypeError("bool inside a container is not supported")
    if tp not in (int, float, str):
        raise TypeError(f"unsupported field type {tp}")

    def parse(text: str):
        if optional and text.lower() == "none":
            return None
        return tp(text)

    parse.__name__ = tp.__name__
    return parse


def add_dataclass_args(parser: argparse.ArgumentParser, cls: type, *, prefix: str = "",
                       defaults: Any = None) -> None:
    """Add one CLI flag per field of a (possibly nested) config dataclass.

    Args:
        parser: Parser to extend; build it with ``allow_abbrev=False``.
        cls: Config dataclass type.
        prefix: Flag prefix for nested configs (``"sim."``); leave empty at the top level.
        defaults: Instance whose values are the flag defaults; ``None`` uses the field defaults.

    Raises:
        TypeError: A field type the CLI cannot represent.
    """
    if parser.allow_abbrev:
        raise ValueError("build the parser with allow_abbrev=False so misspelt flags are errors")
    docs = field_docs(cls)
    hints = _hints(cls)
    group = parser.add_argument_group(prefix.rstrip(".") or cls.__name__, (cls.__doc__ or "").strip())
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        default = getattr(defaults, f.name) if defaults is not None else _field_default(f)
        flag, dest = _flag(prefix, f.name), _dest(prefix, f.name)
        help_text = docs.get(f.name, "")
        if dataclasses.is_dataclass(tp):
            add_dataclass_args(parser, tp, prefix=prefix + f.name + ".",
                               defaults=None if default is dataclasses.MISSING else default)
            continue
        kwargs: dict[str, Any] = {"dest": dest}
        if default is dataclasses.MISSING:
            kwargs["required"] = True
        else:
            kwargs["default"] = default
            help_text += " (default: %(default)s)"
        optional, inner = _is_optional(tp)
        if inner is bool:
            if optional:
                raise TypeError(f"{cls.__name__}.{f.name}: optional bools are not supported")
            group.add_argument(flag, action=argparse.BooleanOptionalAction, help=help_text, **kwargs)
            continue
        origin = typing.get_origin(inner)
        if origin is Literal:
            choices = typing.get_args(inner)
            group.add_argument(flag, choices=choices, type=type(choices[0]), help=help_text, **kwargs)
        elif origin is tuple:
            args = typing.get_args(inner)
            if len(args) == 2 and args[1] is Ellipsis:
                nargs, item = "*", args[0]
            else:
                if len(set(args)) != 1:
                    raise TypeError(f"{cls.__name__}.{f.name}: tuples must be homogeneous")
                nargs, item = len(args), args[0]
            group.add_argument(flag, nargs=nargs, type=_scalar_parser(item, False), metavar=item.__name__.upper(),
                               help=help_text, **kwargs)
        else:
            group.add_argument(flag, type=_scalar_parser(inner, optional), metavar=f.name.upper(), help=help_text,
                               **kwargs)


def config_from_namespace(cls: type[T], namespace: argparse.Namespace, *, prefix: str = "") -> T:
    """Build a config instance from a namespace filled by :func:`add_dataclass_args`.

    Args:
        cls: Config dataclass type given to :func:`add_dataclass_args`.
        namespace: Parsed arguments.
        prefix: The prefix used when adding the flags.

    Returns:
        The config instance (validated by its ``__post_init__``).
    """
    hints = _hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            values[f.name] = config_from_namespace(tp, namespace, prefix=prefix + f.name + ".")
            continue
        value = getattr(namespace, _dest(prefix, f.name))
        if isinstance(value, list):
            value = tuple(value)
        values[f.name] = value
    return cls(**values)


def parse_config(cls: type[T], argv: Sequence[str] | None = None, *, description: str | None = None) -> T:
    """Parse a config from command-line arguments.

    Args:
        cls: Config dataclass type.
        argv: Arguments without the program name; ``None`` reads ``sys.argv[1:]``.
        description: Parser description; defaults to the class docstring.

    Returns:
        The config instance. Invalid flags or values exit with argparse's usage error (status 2).
    """
    parser = argparse.ArgumentParser(description=description or cls.__doc__, allow_abbrev=False)
    add_dataclass_args(parser, cls)
    namespace = parser.parse_args(argv)
    try:
        return config_from_namespace(cls, namespace)
    except ValueError as err:
        parser.error(str(err))
        raise  # unreachable: parser.error exits


# ---------------------------------------------------------------------------------------------------------------
# Dict round trip
# ---------------------------------------------------------------------------------------------------------------


def config_to_dict(config: Any) -> dict[str, Any]:
    """A JSON-safe nested dict of a config (tuples become lists).

    Args:
        config: Config dataclass instance.

    Returns:
        ``{field: value}`` with nested configs as nested dicts.
    """
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            value = config_to_dict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[f.name] = value
    return out


def _coerce(tp: Any, value: Any, where: str) -> Any:
    optional, inner = _is_optional(tp)
    if value is None:
        if optional:
            return None
        raise ValueError(f"{where}: None is not allowed")
    if dataclasses.is_dataclass(inner):
        if not isinstance(value, Mapping):
            raise ValueError(f"{where}: expected a mapping for {inner.__name__}")
        return config_from_dict(inner, value, _where=where)
    origin = typing.get_origin(inner)
    if origin is tuple:
        args = typing.get_args(inner)
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, where) for v in value)
        if len(value) != len(args):
            raise ValueError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, where) for a, v in zip(args, value))
    if origin is Literal:
        if value not in typing.get_args(inner):
            raise ValueError(f"{where}: {value!r} is not one of {typing.get_args(inner)}")
        return value
    if inner is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: expected a bool, got {value!r}")
        return value
    if inner is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if inner is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if inner is str and isinstance(value, str):
        return value
    raise ValueError(f"{where}: expected {getattr(inner, '__name__', inner)}, got {value!r}")


def config_from_dict(cls: type[T], data: Mapping[str, Any], *, _where: str = "") -> T:
    """Rebuild a config from :func:`config_to_dict` output (e.g. a run's ``config.json``).

    Missing keys take the field defaults; unknown keys are an error so that a renamed field is never silently
    dropped when a run is resumed.

    Args:
        cls: Config dataclass type.
        data: Nested mapping.

    Returns:
        The config instance.

    Raises:
        ValueError: Unknown key or a value of the wrong type.
    """
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{cls.__name__}{' at ' + _where if _where else ''}: unknown keys {sorted(unknown)}")
    values = {k: _coerce(hints[k], v, f"{_where}{'.' if _where else ''}{k}") for k, v in data.items()}
    return cls(**values)
