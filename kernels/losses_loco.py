# SPDX-License-Identifier: Apache-2.0
"""Locomotion loss terms (paper, Supplementary Section 3) as one Warp kernel.

:func:`accumulate_locomotion_losses` adds ``scale * term`` for every (step, robot) into ``terms[index]``; with
``scale = 1 / (T n)`` each entry is the window mean. Terms whose ``enabled`` flag is 0 are skipped. The order of
``terms`` is :data:`LOCO_LOSS_TERMS`. Per step k the state is the surrogate state k+1 and the references are
those of step k (the paper's ``L_l(x_{k+1}; v_k, w_k)``):

* velocity ``||v - v_ref||^2`` (world frame; ``v_ref`` is the detached navigation command);
* orientation ``1 - cos(theta)`` with ``theta`` the angle between ``q`` and the flat reference at the planned yaw,
  ``1 - cos(theta) = 2 (1 - <q, q_ref>^2)``;
* angular velocity ``||w - w_ref||^2``, ``w_ref`` = rotation vector of ``R^-1 R_ref`` (trunk frame, read as a rate
  with a 1/s gain) with its z (yaw) component replaced by the planned yaw rate; ``w_ref`` uses the detached
  simulated orientation;
* body height ``(h - h_ref)^2``, ``h`` the mean over stance feet of ``(p - foot) . up`` with the stance feet
  detached (``up`` = trunk z axis in the world); zero when no foot is in stance;
* gravity projection ``||g_xy||^2``, ``g`` the unit gravity direction in the trunk frame;
* action ``||q_target - q_stance||^2`` over the 12 joints; torque ``||tau||^2`` over the 12 joints;
* swing ``sum_legs swing_leg ||foot - foot_ref||^2`` (world frame, reference from the gait module).
"""

import functools
from types import SimpleNamespace

import warp as wp

from .pointmass import gradient_functions, types_for
from .rigidbody import rigid_body_kernels

LOCO_LOSS_TERMS = (
    "velocity",
    "orientation",
    "angular_velocity",
    "height",
    "gravity",
    "action",
    "torque",
    "swing",
)
LOCO_VELOCITY = wp.constant(0)
LOCO_ORIENTATION = wp.constant(1)
LOCO_ANGULAR_VELOCITY = wp.constant(2)
LOCO_HEIGHT = wp.constant(3)
LOCO_GRAVITY = wp.constant(4)
LOCO_ACTION = wp.constant(5)
LOCO_TORQUE = wp.constant(6)
LOCO_SWING = wp.constant(7)


@functools.cache
def loco_loss_kernels(scalar: type = wp.float32) -> SimpleNamespace:
    """Locomotion loss kernel for one scalar type.

    Returns a namespace with ``accumulate_locomotion_losses``.

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    S = scalar
    V3 = types_for(S).V3
    Q = types_for(S).Q
    g = gradient_functions(scalar)
    rb = rigid_body_kernels(scalar)

    @wp.kernel
    def accumulate_locomotion_losses(
        pos: wp.array2d(dtype=V3),
        vel: wp.array2d(dtype=V3),
        quat: wp.array2d(dtype=Q),
        ang_vel: wp.array2d(dtype=V3),
        sim_quat: wp.array2d(dtype=Q),
        joint_target: wp.array3d(dtype=V3),
        joint_stance: wp.array(dtype=V3),
        torque: wp.array3d(dtype=V3),
        foot: wp.array3d(dtype=V3),
        stance: wp.array3d(dtype=S),
        swing: wp.array3d(dtype=S),
        foot_ref: wp.array3d(dtype=V3),
        v_ref: wp.array2d(dtype=V3),
        yaw_ref: wp.array2d(dtype=S),
        yaw_rate_ref: wp.array2d(dtype=S),
        height_ref: S,
        enabled: wp.array(dtype=wp.int32),
        scale: S,
        # outputs
        terms: wp.array(dtype=S),
    ):
        """All locomotion terms. Launch dim=(T, n_robots).

        pos, vel, quat, ang_vel: [T+1, n] surrogate states (p [m], v world [m/s], q xyzw, w trunk [rad/s])
        (gradient). sim_quat: [T+1, n] simulated orientations (detached, for w_ref). joint_target: [T, n, 4] joint
        targets [rad] (gradient). joint_stance: [4] stance joint angles per leg [rad]. torque: [T, n, 4] PD
        torques [N m] (gradient). foot: [T, n, 4] world foot positions at step k+1 [m] (gradient). stance, swing:
        [T, n, 4] masks [-]. foot_ref: [T, n, 4] swing reference, world [m]. v_ref: [T, n] reference velocity
        [m/s]. yaw_ref: [T, n] planned yaw [rad]. yaw_rate_ref: [T, n] planned yaw rate [rad/s]. height_ref:
        stance body height above the foot centres [m]. enabled: [8] 1 to compute a term. scale: 1 / (T n).
        Outputs: terms: [8] accumulated means.
        """
        k, i = wp.tid()
        p = pos[k + 1, i]
        q = quat[k + 1, i]
        e_z = V3(S(0.0), S(0.0), S(1.0))
        if enabled[LOCO_VELOCITY] != 0:
            e = vel[k + 1, i] - v_ref[k, i]
            wp.atomic_add(terms, LOCO_VELOCITY, scale * wp.dot(e, e))
        q_ref = wp.quat_from_axis_angle(e_z, yaw_ref[k, i])
        if enabled[LOCO_ORIENTATION] != 0:
            c = wp.dot(q, q_ref)
            wp.atomic_add(terms, LOCO_ORIENTATION, scale * S(2.0) * (S(1.0) - c * c))
        if enabled[LOCO_ANGULAR_VELOCITY] != 0:
            rot = rb.quat_to_rotation_vector(wp.quat_inverse(sim_quat[k + 1, i]) * q_ref)
            w_ref = V3(rot[0], rot[1], yaw_rate_ref[k, i])
            e = ang_vel[k + 1, i] - w_ref
            wp.atomic_add(terms, LOCO_ANGULAR_VELOCITY, scale * wp.dot(e, e))
        if enabled[LOCO_HEIGHT] != 0:
            up = wp.quat_rotate(q, e_z)
            num = S(0.0)
            den = S(0.0)
            for leg in range(4):
                c_leg = stance[k, i, leg]
                num = num + c_leg * wp.dot(p - g.stop_gradient_vec3(foot[k, i, leg]), up)
                den = den + c_leg
            if den > S(0.0):
                dh = num / den - height_ref
                wp.atomic_add(terms, LOCO_HEIGHT, scale * dh * dh)
        if enabled[LOCO_GRAVITY] != 0:
            gb = wp.quat_rotate_inv(q, -e_z)
            wp.atomic_add(terms, LOCO_GRAVITY, scale * (gb[0] * gb[0] + gb[1] * gb[1]))
        if enabled[LOCO_ACTION] != 0:
            a = S(0.0)
            for leg in range(4):
                da = joint_target[k, i, leg] - joint_stance[leg]
                a = a + wp.dot(da, da)
            wp.atomic_add(terms, LOCO_ACTION, scale * a)
        if enabled[LOCO_TORQUE] != 0:
            t = S(0.0)
            for leg in range(4):
                tau = torque[k, i, leg]
                t = t + wp.dot(tau, tau)
            wp.atomic_add(terms, LOCO_TORQUE, scale * t)
        if enabled[LOCO_SWING] != 0:
            sw = S(0.0)
            for leg in range(4):
                e = foot[k, i, leg] - foot_ref[k, i, leg]
                sw = sw + swing[k, i, leg] * wp.dot(e, e)
            wp.atomic_add(terms, LOCO_SWING, scale * sw)

    return SimpleNamespace(accumulate_locomotion_losses=accumulate_locomotion_losses)


for _scalar in (wp.float32, wp.float64):
    loco_loss_kernels(_scalar)
