# SPDX-License-Identifier: Apache-2.0
"""Loss-term registry: small named terms, each weighted from config, logged on its own, zero weights skipped.

Modelled on legged_gym's ``_prepare_reward_function``: the registry keeps only the terms with a non-zero weight,
evaluates each active term once, and returns the weighted sum together with every unweighted term for logging.
The surrogate terms themselves are computed in Warp (``warpswarm_kernels.losses_nav`` / ``losses_loco``) by the
torch bridge (:mod:`warpswarm.bridge`), which returns them as one vector per window; the registries made by
:func:`navigation_loss_registry` and :func:`locomotion_loss_registry` read that vector by name. Torch-side terms
can be registered next to them with :meth:`LossRegistry.with_terms`.

Default weights are the paper's coefficients (Supplementary Sections 2 and 3).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import torch
from warpswarm_kernels.losses_loco import LOCO_LOSS_TERMS
from warpswarm_kernels.losses_nav import NAV_LOSS_TERMS

__all__ = [
    "LOCO_LOSS_TERMS",
    "NAV_LOSS_TERMS",
    "LocoLossConfig",
    "LossRegistry",
    "LossResult",
    "NavLossConfig",
    "locomotion_loss_registry",
    "navigation_loss_registry",
]


def _check_weights(obj: Any) -> None:
    for name, value in vars(obj).items():
        if isinstance(value, float) and value < 0.0:
            raise ValueError(f"{type(obj).__name__}.{name} must be >= 0, got {value}")


@dataclass(frozen=True, kw_only=True)
class NavLossConfig:
    """Navigation loss coefficients (paper, Supplementary Section 2) and term options; a zero weight disables the
    term (it is then never evaluated)."""

    velocity: float = 1.0
    """alpha_v: velocity loss ||v_tgt - v_p||^2 [1/(m/s)^2]."""
    obstacle: float = 2.0
    """alpha_obs: obstacle-avoidance loss v_obs (margin - d)_+^2 [s/m^3]."""
    collision: float = 2.0
    """alpha_c: collision loss stopgrad(v_obs) softplus(-sharpness d) [s/m]."""
    speed: float = 0.01
    """alpha_spd: speed loss ||v_p||^2 [1/(m/s)^2]."""
    acceleration: float = 0.01
    """alpha_acc: acceleration loss ||dv_p/dt||^2 [1/(m/s^2)^2]."""
    direction: float = 1.0
    """alpha_dir: direction loss 1 - cos(f, v_p) [-]."""
    target_direction: float = 0.5
    """alpha_tgt: target-direction loss 1 - cos(f, v_tgt) [-]."""
    time: float = 0.2
    """alpha_t: time loss -log(||v_p|| + time_eps) [-]."""
    velocity_form: Literal["squared", "moving_average_smooth_l1"] = "squared"
    """"squared": the paper's ||v_tgt - v_p||^2 on the planned velocity; "moving_average_smooth_l1": the
    predecessor's smooth-L1 between the moving average of the surrogate velocity and v_tgt."""
    velocity_window: int = 30
    """Moving-average window for "moving_average_smooth_l1" [surrogate steps]."""
    obstacle_margin: float = 1.0
    """Clearance below which the obstacle loss acts [m]."""
    obstacle_robot_scale: float = 1.0
    """Multiplier on the obstacle loss at steps whose nearest obstacle is another robot, so that robots weigh
    ``obstacle * obstacle_robot_scale`` and static obstacles ``obstacle`` [-]. 1: robots count as obstacles like
    any other (the paper)."""
    obstacle_robot_margin: float | None = None
    """Clearance below which the obstacle loss acts when the nearest obstacle is another robot [m]; None:
    ``obstacle_margin`` (the paper)."""
    collision_sharpness: float = 32.0
    """Slope of the collision softplus [1/m]."""
    time_eps: float = 1.0e-2
    """Offset inside the time loss's log [m/s]."""
    cosine_eps: float = 1.0e-3
    """Norm softening in the cosine terms [m/s]."""

    def __post_init__(self) -> None:
        _check_weights(self)
        if self.velocity_form not in ("squared", "moving_average_smooth_l1"):
            raise ValueError(f"unknown velocity_form {self.velocity_form!r}")
        if self.velocity_window < 1:
            raise ValueError("velocity_window must be >= 1")
        if self.obstacle_robot_margin is not None and not self.obstacle_robot_margin > 0.0:
            raise ValueError(f"obstacle_robot_margin must be > 0 (or None), got {self.obstacle_robot_margin}")

    @property
    def robot_margin(self) -> float:
        """The obstacle loss's margin where the nearest obstacle is another robot [m]."""
        return self.obstacle_margin if self.obstacle_robot_margin is None else self.obstacle_robot_margin

    @property
    def robots_apart(self) -> bool:
        """Whether other robots are weighed apart from static obstacles in the obstacle loss."""
        return self.obstacle_robot_scale != 1.0 or self.robot_margin != self.obstacle_margin

    def weights(self) -> dict[str, float]:
        """Weight per term, in :data:`NAV_LOSS_TERMS` order."""
        return {name: float(getattr(self, name)) for name in NAV_LOSS_TERMS}


@dataclass(frozen=True, kw_only=True)
class LocoLossConfig:
    """Locomotion loss coefficients (paper, Supplementary Section 3); a zero weight disables the term."""

    velocity: float = 5.0
    """alpha_v: velocity tracking ||v - v_ref||^2 [1/(m/s)^2]."""
    orientation: float = 2.0
    """alpha_R: orientation 1 - cos(theta_R) [-]."""
    angular_velocity: float = 1.0
    """alpha_omega: angular velocity ||w - w_ref||^2 [1/(rad/s)^2]."""
    height: float = 1.0e2
    """alpha_h: body height (h - h_ref)^2 [1/m^2]."""
    gravity: float = 1.0
    """alpha_g: horizontal gravity projection ||g_xy||^2 (unit gravity direction) [-]."""
    action: float = 4.0
    """alpha_q: action ||q_target - q_stance||^2 [1/rad^2]."""
    torque: float = 1.0e-3
    """alpha_tau: torque ||tau||^2 [1/(N m)^2]."""
    swing: float = 1.0e2
    """alpha_s: swing-foot tracking ||p_leg - p_leg_ref||^2 [1/m^2]."""
    body_height: float = 0.273
    """h_ref: stance height of the base above the foot-sphere centres, the settled stance base height 0.295 m
    minus the foot radius 0.022 m (go2.xml) [m]."""

    def __post_init__(self) -> None:
        _check_weights(self)

    def weights(self) -> dict[str, float]:
        """Weight per term, in :data:`LOCO_LOSS_TERMS` order."""
        return {name: float(getattr(self, name)) for name in LOCO_LOSS_TERMS}


@dataclass(frozen=True)
class LossResult:
    """Weighted total and every active term, unweighted and detached (for logging).

    Attributes:
        total: scalar weighted sum (differentiable).
        terms: term name -> unweighted value (detached scalar tensor).
    """

    total: torch.Tensor
    terms: dict[str, torch.Tensor]


class LossRegistry:
    """Named loss terms weighted from config; zero-weight terms are never evaluated.

    Args:
        terms: term name -> callable returning a scalar tensor; all terms get the same call arguments.
        weights: term name -> weight; must name exactly the registered terms.
    """

    def __init__(self, terms: Mapping[str, Callable[..., torch.Tensor]], weights: Mapping[str, float]) -> None:
        unknown = sorted(set(weights) - set(terms))
        missing = sorted(set(terms) - set(weights))
        if unknown or missing:
            raise ValueError(f"loss weights do not match the terms: unknown {unknown}, missing {missing}")
        self._terms = dict(terms)
        self._weights = {name: float(weights[name]) for name in terms}
        self._active = tuple((name, self._weights[name], fn) for name, fn in self._terms.items() if self._weights[name])

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the active (non-zero weight) terms, in registration order."""
        return tuple(name for name, _, _ in self._active)

    @property
    def weights(self) -> dict[str, float]:
        """All weights, including zeros."""
        return dict(self._weights)

    def enabled(self, order: Sequence[str]) -> list[int]:
        """1 for every active term of ``order`` and 0 otherwise (the kernels' ``enabled`` flags)."""
        active = set(self.names)
        return [int(name in active) for name in order]

    def with_terms(
        self, terms: Mapping[str, Callable[..., torch.Tensor]], weights: Mapping[str, float]
    ) -> LossRegistry:
        """A registry with extra terms (same call arguments) added to these.

        Args:
            terms: additional term name -> callable.
            weights: weights of the additional terms.
        """
        clash = sorted(set(terms) & set(self._terms))
        if clash:
            raise ValueError(f"terms already registered: {clash}")
        return LossRegistry({**self._terms, **terms}, {**self._weights, **weights})

    def __call__(self, *args: Any, **kwargs: Any) -> LossResult:
        """Evaluate every active term once and return their weighted sum and the unweighted values.

        Raises:
            ValueError: if no term is active, or a term is not a scalar.
        """
        if not self._active:
            raise ValueError("every loss weight is zero")
        total = None
        logged: dict[str, torch.Tensor] = {}
        for name, weight, fn in self._active:
            value = fn(*args, **kwargs)
            if value.dim() != 0:
                raise ValueError(f"loss term {name!r} returned shape {tuple(value.shape)}, expected a scalar")
            logged[name] = value.detach()
            total = weight * value if total is None else total + weight * value
        return LossResult(total=total, terms=logged)


def _vector_entry(index: int) -> Callable[[Any], torch.Tensor]:
    def term(outputs: Any) -> torch.Tensor:
        return outputs.terms[index]

    return term


def navigation_loss_registry(config: NavLossConfig) -> LossRegistry:
    """Registry over the bridge's navigation term vector; call it with :class:`warpswarm.bridge.NavOutputs`.

    Args:
        config: weights (and options, used by the surrogate itself).
    """
    return LossRegistry({name: _vector_entry(i) for i, name in enumerate(NAV_LOSS_TERMS)}, config.weights())


def locomotion_loss_registry(config: LocoLossConfig) -> LossRegistry:
    """Registry over the bridge's locomotion term vector; call it with :class:`warpswarm.bridge.LocoOutputs`.

    Args:
        config: weights (and the body-height reference, used by the surrogate itself).
    """
    return LossRegistry({name: _vector_entry(i) for i, name in enumerate(LOCO_LOSS_TERMS)}, config.weights())

