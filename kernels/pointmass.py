# SPDX-License-Identifier: Apache-2.0
"""Point-mass surrogate for the navigation policy, plus the gradient helpers every surrogate shares.

The surrogate is ``p[k+1] = p[k] + v[k] * dt + r[k]`` (paper, Navigation Policy Optimization), where ``v[k]`` is
the commanded velocity after a per-robot integer delay (in control steps) and a first-order lag
``v[k] = alpha * v[k-1] + (1 - alpha) * u[k - delay]`` (``alpha = exp(-lambda * dt)`` is the retained fraction,
as in DiffPhysDrone's ``act = act_pred * (1 - alpha) + act * alpha``), and ``r[k]`` is the detached residual
``p_sim[k+1] - (p[k] + v[k] * dt)`` that pins the surrogate to the simulated trajectory. Gradients flow through
``p[k] + v[k] * dt`` only.

Vectors are 3D (``wp.vec3`` / ``wp.vec3d``), world frame, metres; navigation commands carry ``z = 0`` and the
residual pins ``z`` to the simulation, so the surrogate is planar in effect. The proximity query ignores ``z``.

Every kernel exists for ``wp.float32`` (training) and ``wp.float64`` (gradient checks); fetch the set for a
scalar type with :func:`point_mass_kernels` / :func:`gradient_functions`. Both sets are built at import so the
Warp module hash is stable and compiles once.
"""

import functools
from types import SimpleNamespace

import warp as wp

SCALAR_TYPES = (wp.float32, wp.float64)
_TYPES = {
    wp.float32: SimpleNamespace(S=wp.float32, V2=wp.vec2, V3=wp.vec3, Q=wp.quat, M33=wp.mat33),
    wp.float64: SimpleNamespace(S=wp.float64, V2=wp.vec2d, V3=wp.vec3d, Q=wp.quatd, M33=wp.mat33d),
}


def types_for(scalar: type) -> SimpleNamespace:
    """Warp's built-in vector types for a scalar type: ``S``, ``V2``, ``V3``, ``Q`` (quaternion), ``M33``.

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    return _TYPES[scalar]


@functools.cache
def gradient_functions(scalar: type = wp.float32) -> SimpleNamespace:
    """Custom-adjoint helpers (``@wp.func`` with ``@wp.func_grad``) for one scalar type.

    Returns a namespace with:

    * ``scale_gradient(x, s)`` (vec3): identity forward; the backward multiplies the incoming adjoint by ``s``
      (gradient decay through time, DiffPhysDrone's ``GDecay``).
    * ``scale_gradient_quat(q, s)``: the same for quaternions.
    * ``add_detached_residual(pred, target)`` (vec3): returns ``pred + (target - pred)``, i.e. the target up to
      rounding, while the adjoint flows to ``pred`` only (the residual is detached).
    * ``add_detached_residual_scalar(pred, target)``: the same for scalars.
    * ``stop_gradient(x)`` / ``stop_gradient_vec3(x)``: identity forward, zero adjoint.

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    S = scalar
    V3 = types_for(S).V3
    Q = types_for(S).Q

    @wp.func
    def scale_gradient(x: V3, s: S):
        """Identity; the backward scales the adjoint of x by s."""
        return x

    @wp.func_grad(scale_gradient)
    def _adj_scale_gradient(x: V3, s: S, adj_ret: V3):
        wp.adjoint[x] += s * adj_ret

    @wp.func
    def scale_gradient_quat(x: Q, s: S):
        """Identity; the backward scales the adjoint of the quaternion x by s."""
        return x

    @wp.func_grad(scale_gradient_quat)
    def _adj_scale_gradient_quat(x: Q, s: S, adj_ret: Q):
        wp.adjoint[x] += s * adj_ret

    @wp.func
    def add_detached_residual(pred: V3, target: V3):
        """pred + (target - pred), the residual detached: the adjoint flows to pred only."""
        return pred + (target - pred)

    @wp.func_grad(add_detached_residual)
    def _adj_add_detached_residual(pred: V3, target: V3, adj_ret: V3):
        wp.adjoint[pred] += adj_ret

    @wp.func
    def add_detached_residual_scalar(pred: S, target: S):
        """Scalar add_detached_residual."""
        return pred + (target - pred)

    @wp.func_grad(add_detached_residual_scalar)
    def _adj_add_detached_residual_scalar(pred: S, target: S, adj_ret: S):
        wp.adjoint[pred] += adj_ret

    @wp.func
    def stop_gradient(x: S):
        """Identity with a zero adjoint."""
        return x

    @wp.func_grad(stop_gradient)
    def _adj_stop_gradient(x: S, adj_ret: S):
        wp.adjoint[x] += S(0.0) * adj_ret

    @wp.func
    def stop_gradient_vec3(x: V3):
        """Identity with a zero adjoint (vec3)."""
        return x

    @wp.func_grad(stop_gradient_vec3)
    def _adj_stop_gradient_vec3(x: V3, adj_ret: V3):
        wp.adjoint[x] += S(0.0) * adj_ret

    return SimpleNamespace(
        scale_gradient=scale_gradient,
        scale_gradient_quat=scale_gradient_quat,
        add_detached_residual=add_detached_residual,
        add_detached_residual_scalar=add_detached_residual_scalar,
        stop_gradient=stop_gradient,
        stop_gradient_vec3=stop_gradient_vec3,
    )


@functools.cache
def point_mass_kernels(scalar: type = wp.float32) -> SimpleNamespace:
    """Point-mass surrogate kernels for one scalar type.

    Returns a namespace with ``step_point_mass`` (one surrogate step for every robot) and
    ``copy_positions`` (forward-only copy used to detach positions).

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    S = scalar
    V3 = types_for(S).V3
    g = gradient_functions(scalar)

    @wp.func
    def _delayed_command(
        cmd: wp.array2d(dtype=V3),
        cmd_history: wp.array2d(dtype=V3),
        control_index: int,
        robot: int,
    ):
        # commands issued before this rollout window come from the (detached) history, newest last
        if control_index >= 0:
            return cmd[control_index, robot]
        h = cmd_history.shape[0] + control_index
        if h < 0:
            h = 0
        return cmd_history[h, robot]

    @wp.kernel
    def step_point_mass(
        p_prev: wp.array(dtype=V3),
        v_prev: wp.array(dtype=V3),
        cmd: wp.array2d(dtype=V3),
        cmd_history: wp.array2d(dtype=V3),
        delay: wp.array(dtype=wp.int32),
        alpha: wp.array(dtype=S),
        p_ref_next: wp.array(dtype=V3),
        step: int,
        decimation: int,
        dt: S,
        decay: S,
        pin: int,
        # outputs
        v: wp.array(dtype=V3),
        p_next: wp.array(dtype=V3),
        residual: wp.array(dtype=V3),
    ):
        """One point-mass step k -> k+1. Launch dim=n_robots.

        p_prev: [n] position p[k] [m]. v_prev: [n] velocity v[k-1] [m/s] (the initial velocity for k = 0).
        cmd: [T_c, n] commanded velocity per control step [m/s]. cmd_history: [H, n] commands of the control steps
        before the window, newest last [m/s] (read when the delay reaches before step 0). delay: [n] delay
        [control steps]. alpha: [n] lag retention per surrogate step, exp(-lambda*dt) [-]. p_ref_next: [n]
        simulated position p_sim[k+1] [m]. step: k. decimation: surrogate steps per control step. dt: surrogate
        step [s]. decay: gradient factor applied to p[k] and v[k-1] per step (0.4**dt; 1 disables) [-].
        pin: 1 adds the detached residual so p[k+1] = p_sim[k+1], 0 rolls the surrogate out freely.
        Outputs: v: [n] v[k] [m/s]; p_next: [n] p[k+1] [m]; residual: [n] r[k] [m] (zero when pin = 0).
        """
        i = wp.tid()
        u = _delayed_command(cmd, cmd_history, step // decimation - delay[i], i)
        a = alpha[i]
        vk = a * g.scale_gradient(v_prev[i], decay) + (S(1.0) - a) * u
        pred = g.scale_gradient(p_prev[i], decay) + vk * dt
        v[i] = vk
        if pin != 0:
            target = p_ref_next[i]
            residual[i] = target - pred
            p_next[i] = g.add_detached_residual(pred, target)
        else:
            residual[i] = V3()
            p_next[i] = pred

    @wp.kernel(enable_backward=False)
    def copy_positions(
        src: wp.array2d(dtype=V3),
        # outputs
        dst: wp.array2d(dtype=V3),
    ):
        """Forward-only copy (detaches positions for the proximity query). Launch dim=(T, n).

        src, dst: [T, n] positions [m].
        """
        k, i = wp.tid()
        dst[k, i] = src[k, i]

    return SimpleNamespace(step_point_mass=step_point_mass, copy_positions=copy_positions)


for _scalar in SCALAR_TYPES:
    point_mass_kernels(_scalar)
