# SPDX-License-Identifier: Apache-2.0
"""Single-rigid-body surrogate for the locomotion policy (paper, Locomotion Policy Optimization).

State per robot: base position ``p`` (world) [m], linear velocity ``v`` (world) [m/s], orientation ``q``
(world-from-trunk quaternion, xyzw as Warp) and angular velocity ``w`` (trunk frame) [rad/s]. Per control step:

* PD torques from the policy's joint targets: ``tau = kp (q_target - q) + kd (0 - qd)`` [N m] (the reference joint
  velocity is zero; ``q``, ``qd`` are the simulated joint states, detached);
* ground-reaction force on the trunk of each stance leg from ``J^T f_leg = tau``: the leg pushes the ground with
  ``J^-T tau``, so the ground pushes the trunk with ``f = -J^-T tau`` (trunk frame), ``J`` the Go2 foot Jacobian at
  the simulated joint angles (legs are massless in the surrogate);
* semi-implicit Euler at the control step ``dt``: ``v+ = v + dt (R sum f / m + g)``, ``p+ = p + dt v+``,
  ``w+ = w + dt I^-1 (sum (r x f) - w x I w)``, ``q+ = normalize(q + dt/2 q (w+, 0))`` with ``r`` the foot point
  relative to the lumped centre of mass (trunk frame), and the base origin's motion taken as the centre of mass's;
* the detached residual pins every state component to the simulated next state: ``x+ = pred + (x_sim - pred)``
  (adjoint to ``pred`` only) for ``p``, ``v``, ``w``; ``q+ = delta * pred`` with the detached rotation
  ``delta = q_sim * pred^-1`` (adjoint ``delta^-1 * adj``).

Swing feet follow their joint targets kinematically: ``foot = p+ + R+ (fk(q_target) + stopgrad(fk(q_sim) -
fk(q_target)))`` equals the simulated foot in the forward pass and carries gradients through the joint targets and
the base state (:func:`compute_foot_positions`).

Both scalar types are built at import; fetch them with :func:`rigid_body_kernels`.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .legs import leg_kernels
from .pointmass import gradient_functions, types_for


@functools.cache
def rigid_body_kernels(scalar: type = wp.float32) -> SimpleNamespace:
    """Rigid-body surrogate kernels for one scalar type.

    Returns a namespace with the kernels ``step_rigid_body``, ``compute_foot_positions`` and ``copy_state`` and the
    ``@wp.func`` helpers ``pin_quaternion`` and ``quat_to_rotation_vector``.

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    S = scalar
    V3 = types_for(S).V3
    Q = types_for(S).Q
    M33 = types_for(S).M33
    g = gradient_functions(scalar)
    legs = leg_kernels(scalar)

    @wp.func
    def pin_quaternion(pred: Q, target: Q):
        """Returns delta * pred = target (up to rounding), delta = target * pred^-1 detached."""
        delta = target * wp.quat_inverse(pred)
        return delta * pred

    @wp.func_grad(pin_quaternion)
    def _adj_pin_quaternion(pred: Q, target: Q, adj_ret: Q):
        delta = target * wp.quat_inverse(pred)
        wp.adjoint[pred] += wp.quat_inverse(delta) * adj_ret

    @wp.func
    def quat_to_rotation_vector(q: Q):
        """Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion [rad]."""
        x = V3(q[0], q[1], q[2])
        w = q[3]
        if w < S(0.0):
            x = -x
            w = -w
        s = wp.length(x)
        if s < S(1.0e-9):
            return S(2.0) * x
        return x * (S(2.0) * wp.atan2(s, w) / s)

    @wp.kernel
    def step_rigid_body(
        pos: wp.array(dtype=V3),
        vel: wp.array(dtype=V3),
        quat: wp.array(dtype=Q),
        ang_vel: wp.array(dtype=V3),
        joint_target: wp.array2d(dtype=V3),
        joint_q: wp.array2d(dtype=V3),
        joint_qd: wp.array2d(dtype=V3),
        stance: wp.array2d(dtype=S),
        ref_pos: wp.array(dtype=V3),
        ref_vel: wp.array(dtype=V3),
        ref_quat: wp.array(dtype=Q),
        ref_ang_vel: wp.array(dtype=V3),
        mass: S,
        inertia: M33,
        inertia_inv: M33,
        com: V3,
        gravity: V3,
        kp: S,
        kd: S,
        dt: S,
        decay: S,
        pin: int,
        # outputs
        pos_next: wp.array(dtype=V3),
        vel_next: wp.array(dtype=V3),
        quat_next: wp.array(dtype=Q),
        ang_vel_next: wp.array(dtype=V3),
        torque: wp.array2d(dtype=V3),
        force: wp.array2d(dtype=V3),
        residual_pos: wp.array(dtype=V3),
        residual_vel: wp.array(dtype=V3),
        residual_rot: wp.array(dtype=V3),
        residual_ang_vel: wp.array(dtype=V3),
    ):
        """One rigid-body step k -> k+1. Launch dim=n_robots.

        pos, vel, quat, ang_vel: [n] state k (p [m], v world [m/s], q xyzw, w trunk frame [rad/s]).
        joint_target: [n, 4] policy joint targets per leg (hip, thigh, calf) [rad] (gradient). joint_q, joint_qd:
        [n, 4] simulated joint angles [rad] and velocities [rad/s]. stance: [n, 4] 1 for a stance foot, 0 for
        swing (fractions blend). ref_*: [n] simulated state k+1 (same units). mass [kg]; inertia, inertia_inv:
        lumped inertia about the centre of mass, trunk frame [kg m^2] and its inverse; com: centre of mass in the
        trunk frame [m]; gravity: [m/s^2] world; kp [N m/rad], kd [N m s/rad]; dt: control step [s]; decay:
        gradient factor on the incoming state per step (1 disables); pin: 1 adds the detached residual.
        Outputs: *_next: [n] state k+1; torque: [n, 4] PD torques [N m]; force: [n, 4] ground-reaction force on
        the trunk, world [N] (zero for swing legs); residual_pos/vel/ang_vel: [n] x_sim - x_pred;
        residual_rot: [n] rotation vector of q_sim * q_pred^-1 [rad] (zeros when pin = 0).
        """
        i = wp.tid()
        p = g.scale_gradient(pos[i], decay)
        v = g.scale_gradient(vel[i], decay)
        q = g.scale_gradient_quat(quat[i], decay)
        w = g.scale_gradient(ang_vel[i], decay)
        f_sum = V3()
        moment = V3()
        for leg in range(4):
            qj = joint_q[i, leg]
            tau = kp * (joint_target[i, leg] - qj) - kd * joint_qd[i, leg]
            torque[i, leg] = tau
            jac = legs.leg_jacobian(qj, leg)
            f_leg = -stance[i, leg] * (wp.inverse(wp.transpose(jac)) * tau)
            force[i, leg] = wp.quat_rotate(q, f_leg)
            f_sum = f_sum + f_leg
            moment = moment + wp.cross(legs.foot_position(qj, leg) - com, f_leg)
        v_pred = v + (wp.quat_rotate(q, f_sum) / mass + gravity) * dt
        p_pred = p + v_pred * dt
        w_pred = w + (inertia_inv * (moment - wp.cross(w, inertia * w))) * dt
        q_pred = wp.normalize(q + (S(0.5) * dt) * (q * Q(w_pred[0], w_pred[1], w_pred[2], S(0.0))))
        if pin != 0:
            residual_pos[i] = ref_pos[i] - p_pred
            residual_vel[i] = ref_vel[i] - v_pred
            residual_ang_vel[i] = ref_ang_vel[i] - w_pred
            residual_rot[i] = quat_to_rotation_vector(ref_quat[i] * wp.quat_inverse(q_pred))
            pos_next[i] = g.add_detached_residual(p_pred, ref_pos[i])
            vel_next[i] = g.add_detached_residual(v_pred, ref_vel[i])
            ang_vel_next[i] = g.add_detached_residual(w_pred, ref_ang_vel[i])
            quat_next[i] = pin_quaternion(q_pred, ref_quat[i])
        else:
            residual_pos[i] = V3()
            residual_vel[i] = V3()
            residual_ang_vel[i] = V3()
            residual_rot[i] = V3()
            pos_next[i] = p_pred
            vel_next[i] = v_pred
            ang_vel_next[i] = w_pred
            quat_next[i] = q_pred

    @wp.kernel
    def compute_foot_positions(
        pos: wp.array2d(dtype=V3),
        quat: wp.array2d(dtype=Q),
        joint_target: wp.array3d(dtype=V3),
        joint_q: wp.array3d(dtype=V3),
        pin: int,
        # outputs
        foot: wp.array3d(dtype=V3),
    ):
        """World foot positions at the end of each step. Launch dim=(T, n_robots, 4).

        pos: [T+1, n] base positions [m]; quat: [T+1, n] orientations (xyzw). joint_target: [T, n, 4] joint
        targets of step k [rad] (gradient). joint_q: [T+1, n, 4] simulated joint angles [rad]. pin: 1 pins the
        kinematic foot to fk(joint_q[k+1]) with a detached residual, 0 uses fk(joint_target[k]) alone.
        Outputs: foot: [T, n, 4] foot-sphere centres at step k+1, world [m].
        """
        k, i, leg = wp.tid()
        local = legs.foot_position(joint_target[k, i, leg], leg)
        if pin != 0:
            local = g.add_detached_residual(local, legs.foot_position(joint_q[k + 1, i, leg], leg))
        foot[k, i, leg] = pos[k + 1, i] + wp.quat_rotate(quat[k + 1, i], local)

    @wp.kernel(enable_backward=False)
    def copy_state(
        src_pos: wp.array(dtype=V3),
        src_vel: wp.array(dtype=V3),
        src_quat: wp.array(dtype=Q),
        src_ang_vel: wp.array(dtype=V3),
        # outputs
        pos: wp.array(dtype=V3),
        vel: wp.array(dtype=V3),
        quat: wp.array(dtype=Q),
        ang_vel: wp.array(dtype=V3),
    ):
        """Forward-only copy of a base state (starts a rollout from the simulation). Launch dim=n_robots.

        src_*, *: [n] position [m], world velocity [m/s], orientation (xyzw), trunk angular velocity [rad/s].
        """
        i = wp.tid()
        pos[i] = src_pos[i]
        vel[i] = src_vel[i]
        quat[i] = src_quat[i]
        ang_vel[i] = src_ang_vel[i]

    return SimpleNamespace(
        pin_quaternion=pin_quaternion,
        quat_to_rotation_vector=quat_to_rotation_vector,
        step_rigid_body=step_rigid_body,
        compute_foot_positions=compute_foot_positions,
        copy_state=copy_state,
    )


for _scalar in (wp.float32, wp.float64):
    rigid_body_kernels(_scalar)
