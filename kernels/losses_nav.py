# SPDX-License-Identifier: Apache-2.0
"""Navigation loss terms (paper, Supplementary Section 2) as Warp kernels.

Each kernel adds ``scale * term`` for every (step, robot) into ``terms[index]`` with ``wp.atomic_add``, so with
``scale = 1 / (steps * robots)`` every entry of ``terms`` is the mean of its term over the rollout window (the
paper averages the accumulated loss over the window, Algorithm 1). Terms whose ``enabled`` flag is 0 are
skipped. The order of ``terms`` is :data:`NAV_LOSS_TERMS`.

Per control step j and robot (``v_p`` planned velocity = the policy command, ``f`` the planned forward direction,
``v_tgt`` the target velocity, all [m/s] or unit-free for ``f``):

* velocity ``||v_tgt - v_p||^2`` (the paper's form); :func:`accumulate_moving_average_velocity_loss` is the
  predecessor's alternative, smooth-L1 between a moving average of the surrogate velocity and ``v_tgt``;
* speed ``||v_p||^2``; acceleration ``||(v_p[j] - v_p[j-1]) / dt_c||^2`` (``v_p[-1]`` from the command history);
* direction ``1 - cos(f, v_p)``; target direction ``1 - cos(f, v_tgt)``; time ``-log(||v_p|| + time_eps)``.

Per surrogate step k and robot (``d`` clearance [m], ``v_obs`` approach speed [m/s], see ``proximity.py``):

* obstacle ``v_obs * relu(margin - d)^2``; collision ``stopgrad(v_obs) * softplus(-sharpness * d)``.
  :func:`accumulate_proximity_losses_by_kind` gives the obstacle term its own margin and scale at steps whose
  nearest obstacle is another robot (not in the paper, which treats robots and obstacles alike).

Cosines use ``sqrt(||x||^2 + eps^2)`` as the norm so that a zero vector has a finite gradient.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .pointmass import gradient_functions, types_for

NAV_LOSS_TERMS = (
    "velocity",
    "obstacle",
    "collision",
    "speed",
    "acceleration",
    "direction",
    "target_direction",
    "time",
)
NAV_VELOCITY = wp.constant(0)
NAV_OBSTACLE = wp.constant(1)
NAV_COLLISION = wp.constant(2)
NAV_SPEED = wp.constant(3)
NAV_ACCELERATION = wp.constant(4)
NAV_DIRECTION = wp.constant(5)
NAV_TARGET_DIRECTION = wp.constant(6)
NAV_TIME = wp.constant(7)


@functools.cache
def nav_loss_kernels(scalar: type = wp.float32) -> SimpleNamespace:
    """Navigation loss kernels for one scalar type.

    Returns a namespace with ``accumulate_command_losses``, ``accumulate_proximity_losses``,
    ``accumulate_proximity_losses_by_kind`` (other robots weighed apart from static obstacles),
    ``accumulate_moving_average_velocity_loss`` and the helpers ``soft_cosine``, ``softplus``, ``smooth_l1``,
    ``add_proximity_terms``.

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    S = scalar
    V3 = types_for(S).V3
    g = gradient_functions(scalar)

    @wp.func
    def soft_cosine(a: V3, b: V3, eps: S):
        """cos(a, b) with the norms softened by eps (finite gradient at zero)."""
        na = wp.sqrt(wp.dot(a, a) + eps * eps)
        nb = wp.sqrt(wp.dot(b, b) + eps * eps)
        return wp.dot(a, b) / (na * nb)

    @wp.func
    def softplus(x: S):
        """log(1 + exp(x)), overflow-free."""
        return wp.max(x, S(0.0)) + wp.log(S(1.0) + wp.exp(-wp.abs(x)))

    @wp.func
    def smooth_l1(x: S):
        """Huber loss with beta = 1 (torch.nn.functional.smooth_l1_loss)."""
        ax = wp.abs(x)
        if ax < S(1.0):
            return S(0.5) * x * x
        return ax - S(0.5)

    @wp.kernel
    def accumulate_command_losses(
        cmd: wp.array2d(dtype=V3),
        cmd_history: wp.array2d(dtype=V3),
        heading: wp.array2d(dtype=V3),
        v_tgt: wp.array2d(dtype=V3),
        control_dt: S,
        time_eps: S,
        cosine_eps: S,
        enabled: wp.array(dtype=wp.int32),
        scale: S,
        # outputs
        terms: wp.array(dtype=S),
    ):
        """Terms on the planned velocity. Launch dim=(T_c, n_robots).

        cmd: [T_c, n] planned velocity v_p [m/s] (gradient). cmd_history: [H >= 1, n] earlier commands, newest
        last [m/s]. heading: [T_c, n] planned forward direction f [-] (gradient). v_tgt: [T_c, n] target velocity
        [m/s]. control_dt: control period [s]. time_eps: offset in the time loss [m/s]. cosine_eps: norm softening
        [m/s]. enabled: [8] 1 to compute a term. scale: weight of one (step, robot) sample, 1 / (T_c n).
        Outputs: terms: [8] accumulated means (velocity, speed, acceleration, direction, target_direction, time).
        """
        j, i = wp.tid()
        vp = cmd[j, i]
        prev = cmd_history[cmd_history.shape[0] - 1, i]
        if j > 0:
            prev = cmd[j - 1, i]
        f = heading[j, i]
        tgt = v_tgt[j, i]
        if enabled[NAV_VELOCITY] != 0:
            e = tgt - vp
            wp.atomic_add(terms, NAV_VELOCITY, scale * wp.dot(e, e))
        if enabled[NAV_SPEED] != 0:
            wp.atomic_add(terms, NAV_SPEED, scale * wp.dot(vp, vp))
        if enabled[NAV_ACCELERATION] != 0:
            acc = (vp - prev) / control_dt
            wp.atomic_add(terms, NAV_ACCELERATION, scale * wp.dot(acc, acc))
        if enabled[NAV_DIRECTION] != 0:
            wp.atomic_add(terms, NAV_DIRECTION, scale * (S(1.0) - soft_cosine(f, vp, cosine_eps)))
        if enabled[NAV_TARGET_DIRECTION] != 0:
            wp.atomic_add(terms, NAV_TARGET_DIRECTION, scale * (S(1.0) - soft_cosine(f, tgt, cosine_eps)))
        if enabled[NAV_TIME] != 0:
            wp.atomic_add(terms, NAV_TIME, -scale * wp.log(wp.length(vp) + time_eps))

    @wp.func
    def add_proximity_terms(dk: S, vk: S, margin: S, obstacle_scale: S, sharpness: S,
                            enabled: wp.array(dtype=wp.int32), scale: S, terms: wp.array(dtype=S)):
        """Add one (step, robot) sample's obstacle term (times ``obstacle_scale``) and collision term."""
        if enabled[NAV_OBSTACLE] != 0:
            gap = wp.max(margin - dk, S(0.0))
            wp.atomic_add(terms, NAV_OBSTACLE, scale * obstacle_scale * vk * gap * gap)
        if enabled[NAV_COLLISION] != 0:
            wp.atomic_add(terms, NAV_COLLISION, scale * g.stop_gradient(vk) * softplus(-sharpness * dk))

    @wp.kernel
    def accumulate_proximity_losses(
        d: wp.array2d(dtype=S),
        v_obs: wp.array2d(dtype=S),
        margin: S,
        sharpness: S,
        enabled: wp.array(dtype=wp.int32),
        scale: S,
        # outputs
        terms: wp.array(dtype=S),
    ):
        """Obstacle and collision terms. Launch dim=(T, n_robots).

        d: [T, n] clearance [m] (gradient). v_obs: [T, n] approach speed [m/s] (gradient; detached in the
        collision term). margin: clearance below which the obstacle term acts, 1 m in the paper [m].
        sharpness: collision softplus slope, 32 in the paper [1/m]. enabled: [8]. scale: 1 / (T n).
        Outputs: terms: [8] accumulated means (obstacle, collision).
        """
        k, i = wp.tid()
        add_proximity_terms(d[k, i], v_obs[k, i], margin, S(1.0), sharpness, enabled, scale, terms)

    @wp.kernel
    def accumulate_proximity_losses_by_kind(
        d: wp.array2d(dtype=S),
        v_obs: wp.array2d(dtype=S),
        kind: wp.array2d(dtype=wp.int32),
        margin: S,
        robot_margin: S,
        robot_scale: S,
        sharpness: S,
        enabled: wp.array(dtype=wp.int32),
        scale: S,
        # outputs
        terms: wp.array(dtype=S),
    ):
        """:func:`accumulate_proximity_losses` with other robots weighed apart from static obstacles.
        Launch dim=(T, n_robots).

        kind: [T, n] what the nearest obstacle is (``proximity.find_nearest_obstacle_kind``; 1 another robot,
        0 static). Where it is a robot the obstacle term uses ``robot_margin`` [m] instead of ``margin`` and is
        multiplied by ``robot_scale`` [-]; the collision term is the same for both. With ``robot_margin = margin``
        and ``robot_scale = 1`` this equals :func:`accumulate_proximity_losses`. Other inputs and outputs as there.
        """
        k, i = wp.tid()
        m = margin
        w = S(1.0)
        if kind[k, i] != 0:
            m = robot_margin
            w = robot_scale
        add_proximity_terms(d[k, i], v_obs[k, i], m, w, sharpness, enabled, scale, terms)

    @wp.kernel
    def accumulate_moving_average_velocity_loss(
        p: wp.array2d(dtype=V3),
        v_tgt: wp.array2d(dtype=V3),
        decimation: int,
        window: int,
        dt: S,
        enabled: wp.array(dtype=wp.int32),
        scale: S,
        # outputs
        terms: wp.array(dtype=S),
    ):
        """Predecessor's velocity term: smooth-L1(moving-average velocity - v_tgt). Launch dim=(T, n_robots).

        p: [T+1, n] surrogate positions [m] (gradient); the moving average over the last ``window`` surrogate
        steps is the displacement over the window divided by its duration (shorter at the window start) [m/s].
        v_tgt: [T_c, n] target velocity per control step [m/s]. decimation: surrogate steps per control step.
        window: averaging window [surrogate steps]. dt: surrogate step [s]. enabled: [8]. scale: 1 / (T n).
        Outputs: terms: [8] accumulated mean in the velocity slot (sum of smooth-L1 over x, y, z).
        """
        k, i = wp.tid()
        if enabled[NAV_VELOCITY] != 0:
            first = wp.max(k + 1 - window, 0)
            v_avg = (p[k + 1, i] - p[first, i]) / (S(k + 1 - first) * dt)
            e = v_avg - v_tgt[k // decimation, i]
            wp.atomic_add(terms, NAV_VELOCITY, scale * (smooth_l1(e[0]) + smooth_l1(e[1]) + smooth_l1(e[2])))

    return SimpleNamespace(
        soft_cosine=soft_cosine,
        softplus=softplus,
        smooth_l1=smooth_l1,
        accumulate_command_losses=accumulate_command_losses,
        add_proximity_terms=add_proximity_terms,
        accumulate_proximity_losses=accumulate_proximity_losses,
        accumulate_proximity_losses_by_kind=accumulate_proximity_losses_by_kind,
        accumulate_moving_average_velocity_loss=accumulate_moving_average_velocity_loss,
    )


for _scalar in (wp.float32, wp.float64):
    nav_loss_kernels(_scalar)
