# SPDX-License-Identifier: Apache-2.0
"""Unitree Go2 leg kinematics: foot position in the trunk frame and its 3x3 Jacobian.

Leg order FL, FR, RL, RR (index 0..3); joint order per leg (hip, thigh, calf). The chain, as in
``warpswarm/assets/go2.xml``: hip joint (axis x) at ``HIP_ORIGINS[leg]`` from the trunk origin; thigh joint
(axis y) at ``(0, +-HIP_TO_THIGH_Y, 0)`` from the hip (+ for left legs); calf joint (axis y) at
``(0, 0, -THIGH_LENGTH)`` from the thigh; the foot body at ``(0, 0, -CALF_LENGTH)`` from the calf, and the foot
point used here is the centre of the foot sphere, ``FOOT_SPHERE_OFFSET`` from the foot body (``(-0.002, 0, 0)``).
The tests check these figures against Newton's forward kinematics of ``go2.xml``.

Both scalar types are built at import; fetch them with :func:`leg_kernels`.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .pointmass import types_for

NUM_LEGS = 4
HIP_ORIGINS = ((0.1934, 0.0465, 0.0), (0.1934, -0.0465, 0.0), (-0.1934, 0.0465, 0.0), (-0.1934, -0.0465, 0.0))
HIP_TO_THIGH_Y = 0.0955
THIGH_LENGTH = 0.213
CALF_LENGTH = 0.213
FOOT_SPHERE_OFFSET = (-0.002, 0.0, 0.0)
# stance joint angles per leg (hip, thigh, calf) [rad]: hip +-0.1 (left +), thigh 0.8 front / 1.0 rear, calf -1.5
STANCE_POSE = ((0.1, 0.8, -1.5), (-0.1, 0.8, -1.5), (0.1, 1.0, -1.5), (-0.1, 1.0, -1.5))
FOOT_RADIUS = 0.022
"""Foot sphere radius [m] (go2.xml)."""
STANCE_HEIGHT = 0.295
"""Settled trunk height at the stance pose under go2.xml's PD gains [m]."""

_HIP_X = wp.constant(HIP_ORIGINS[0][0])
_HIP_Y = wp.constant(HIP_ORIGINS[0][1])
_THIGH_Y = wp.constant(HIP_TO_THIGH_Y)
_L_THIGH = wp.constant(THIGH_LENGTH)
_L_CALF = wp.constant(CALF_LENGTH)
_FOOT_X = wp.constant(FOOT_SPHERE_OFFSET[0])


@functools.cache
def leg_kernels(scalar: type = wp.float32) -> SimpleNamespace:
    """Go2 leg kinematics for one scalar type.

    Returns a namespace with the ``@wp.func`` helpers ``foot_position(q, leg)`` and ``leg_jacobian(q, leg)`` and
    the kernels ``evaluate_foot_positions`` and ``evaluate_leg_jacobians``.

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    S = scalar
    V3 = types_for(S).V3
    M33 = types_for(S).M33

    @wp.func
    def _leg_signs(leg: int):
        front = S(1.0)
        if leg >= 2:
            front = S(-1.0)
        left = S(1.0)
        if leg == 1 or leg == 3:
            left = S(-1.0)
        return front, left

    @wp.func
    def foot_position(q: V3, leg: int):
        """Foot-sphere centre in the trunk frame [m] from the leg's joint angles q = (hip, thigh, calf) [rad]."""
        front, left = _leg_signs(leg)
        s0 = wp.sin(q[0])
        c0 = wp.cos(q[0])
        s1 = wp.sin(q[1])
        c1 = wp.cos(q[1])
        s12 = wp.sin(q[1] + q[2])
        c12 = wp.cos(q[1] + q[2])
        d = left * S(_THIGH_Y)
        # foot in the hip frame after the hip rotation: (x, d, z)
        x = -S(_L_THIGH) * s1 + S(_FOOT_X) * c12 - S(_L_CALF) * s12
        z = -S(_L_THIGH) * c1 - S(_FOOT_X) * s12 - S(_L_CALF) * c12
        return V3(front * S(_HIP_X) + x, left * S(_HIP_Y) + c0 * d - s0 * z, s0 * d + c0 * z)

    @wp.func
    def leg_jacobian(q: V3, leg: int):
        """d foot_position / d q, [3, 3] [m/rad]; column j is the derivative w.r.t. joint j."""
        front, left = _leg_signs(leg)
        s0 = wp.sin(q[0])
        c0 = wp.cos(q[0])
        s1 = wp.sin(q[1])
        c1 = wp.cos(q[1])
        s12 = wp.sin(q[1] + q[2])
        c12 = wp.cos(q[1] + q[2])
        d = left * S(_THIGH_Y)
        x_calf = S(_FOOT_X) * c12 - S(_L_CALF) * s12
        z_calf = -S(_FOOT_X) * s12 - S(_L_CALF) * c12
        x = -S(_L_THIGH) * s1 + x_calf
        z = -S(_L_THIGH) * c1 + z_calf
        # dx/dq1 = z, dz/dq1 = -x; dx/dq2 = z_calf, dz/dq2 = -x_calf
        return M33(
            S(0.0), z, z_calf,
            -s0 * d - c0 * z, s0 * x, s0 * x_calf,
            c0 * d - s0 * z, -c0 * x, -c0 * x_calf,
        )  # fmt: skip

    @wp.kernel
    def evaluate_foot_positions(
        joint_q: wp.array2d(dtype=V3),
        # outputs
        foot: wp.array2d(dtype=V3),
    ):
        """Foot positions in the trunk frame. Launch dim=(n_robots, 4).

        joint_q: [n, 4] (hip, thigh, calf) per leg [rad]. foot: [n, 4] foot-sphere centre, trunk frame [m].
        """
        i, leg = wp.tid()
        foot[i, leg] = foot_position(joint_q[i, leg], leg)

    @wp.kernel
    def evaluate_leg_jacobians(
        joint_q: wp.array2d(dtype=V3),
        # outputs
        jacobian: wp.array2d(dtype=M33),
    ):
        """Leg Jacobians. Launch dim=(n_robots, 4).

        joint_q: [n, 4] joint angles [rad]. jacobian: [n, 4] d foot / d q, trunk frame [m/rad].
        """
        i, leg = wp.tid()
        jacobian[i, leg] = leg_jacobian(joint_q[i, leg], leg)

    return SimpleNamespace(
        foot_position=foot_position,
        leg_jacobian=leg_jacobian,
        evaluate_foot_positions=evaluate_foot_positions,
        evaluate_leg_jacobians=evaluate_leg_jacobians,
    )


for _scalar in (wp.float32, wp.float64):
    leg_kernels(_scalar)
