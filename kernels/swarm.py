# SPDX-License-Identifier: Apache-2.0
"""Batched per-robot state access and reset for a swarm laid out in Newton's generalized coordinates.

Each robot owns a contiguous block of ``coords_per_robot`` joint coordinates (free joint: position xyz, quaternion
xyzw, then the leg joints) and ``dofs_per_robot`` joint velocities (free joint: linear velocity of the trunk centre
of mass in the world frame, angular velocity in the world frame, then the leg joints).
"""

import warp as wp

FREE_COORDS = 7
FREE_DOFS = 6


@wp.func
def yaw_quat(yaw: float):
    """Quaternion (xyzw) of a rotation by ``yaw`` [rad] about +z."""
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw)


@wp.func
def roll_pitch_yaw(q: wp.quat):
    """Roll, pitch, yaw [rad] (ZYX Tait-Bryan) of a unit quaternion (xyzw)."""
    x = q[0]
    y = q[1]
    z = q[2]
    w = q[3]
    roll = wp.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = wp.clamp(2.0 * (w * y - z * x), -1.0, 1.0)
    pitch = wp.asin(s)
    yaw = wp.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return wp.vec3(roll, pitch, yaw)


@wp.kernel(enable_backward=False)
def set_leg_targets(
    targets: wp.array2d[float],
    coords_per_robot: int,
    # outputs
    joint_target_q: wp.array[float],
):
    """Copy absolute leg joint targets into Newton's joint-target array.

    Launch dim=(n_robots, n_legs_joints). targets: [n_robots, 12] float32 [rad];
    joint_target_q: [n_robots * coords_per_robot] float32 [rad] (free-joint entries untouched).
    """
    r, j = wp.tid()
    joint_target_q[r * coords_per_robot + FREE_COORDS + j] = targets[r, j]


@wp.kernel(enable_backward=False)
def read_robot_state(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    coords_per_robot: int,
    dofs_per_robot: int,
    env_origin: wp.array[wp.vec3],
    robot_env: wp.array[int],
    # outputs
    base_pos: wp.array[wp.vec3],
    base_quat: wp.array[wp.quat],
    base_lin_vel: wp.array[wp.vec3],
    base_ang_vel_body: wp.array[wp.vec3],
    base_rpy: wp.array[wp.vec3],
    leg_q: wp.array2d[float],
    leg_qd: wp.array2d[float],
):
    """Gather every robot's base and leg state in one launch.

    Launch dim=n_robots. joint_q: [n_robots * coords_per_robot]; joint_qd: [n_robots * dofs_per_robot];
    env_origin: [n_envs] vec3 [m]; robot_env: [n_robots].
    Outputs: base_pos [n_robots] vec3 [m] in the robot's environment frame (env origin subtracted);
    base_quat [n_robots] quat xyzw; base_lin_vel [n_robots] vec3 [m/s] world frame (trunk COM);
    base_ang_vel_body [n_robots] vec3 [rad/s] trunk frame; base_rpy [n_robots] vec3 [rad];
    leg_q, leg_qd: [n_robots, 12] [rad], [rad/s].
    """
    r = wp.tid()
    c = r * coords_per_robot
    d = r * dofs_per_robot
    p = wp.vec3(joint_q[c + 0], joint_q[c + 1], joint_q[c + 2]) - env_origin[robot_env[r]]
    q = wp.normalize(wp.quat(joint_q[c + 3], joint_q[c + 4], joint_q[c + 5], joint_q[c + 6]))
    v = wp.vec3(joint_qd[d + 0], joint_qd[d + 1], joint_qd[d + 2])
    w = wp.vec3(joint_qd[d + 3], joint_qd[d + 4], joint_qd[d + 5])
    base_pos[r] = p
    base_quat[r] = q
    base_lin_vel[r] = v
    base_ang_vel_body[r] = wp.quat_rotate_inv(q, w)
    base_rpy[r] = roll_pitch_yaw(q)
    for j in range(coords_per_robot - FREE_COORDS):
        leg_q[r, j] = joint_q[c + FREE_COORDS + j]
        leg_qd[r, j] = joint_qd[d + FREE_DOFS + j]


@wp.kernel(enable_backward=False)
def reset_robots(
    reset_mask: wp.array[int],
    spawn_xy: wp.array[wp.vec2],
    spawn_yaw: wp.array[float],
    spawn_height: float,
    stance: wp.array[float],
    env_origin: wp.array[wp.vec3],
    robot_env: wp.array[int],
    coords_per_robot: int,
    dofs_per_robot: int,
    # outputs
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    joint_target_q: wp.array[float],
):
    """Place the robots whose ``reset_mask`` is non-zero at a new spawn pose in the stance posture, at rest.

    Launch dim=n_robots. spawn_xy: [n_robots] vec2 [m] in the environment frame; spawn_yaw: [n_robots] [rad];
    stance: [n_leg_joints] [rad]; joint_q / joint_qd / joint_target_q as in :func:`read_robot_state`.
    """
    r = wp.tid()
    if reset_mask[r] == 0:
        return
    c = r * coords_per_robot
    d = r * dofs_per_robot
    o = env_origin[robot_env[r]]
    q = yaw_quat(spawn_yaw[r])
    joint_q[c + 0] = o[0] + spawn_xy[r][0]
    joint_q[c + 1] = o[1] + spawn_xy[r][1]
    joint_q[c + 2] = o[2] + spawn_height
    joint_q[c + 3] = q[0]
    joint_q[c + 4] = q[1]
    joint_q[c + 5] = q[2]
    joint_q[c + 6] = q[3]
    for k in range(dofs_per_robot):
        joint_qd[d + k] = 0.0
    for j in range(coords_per_robot - FREE_COORDS):
        joint_q[c + FREE_COORDS + j] = stance[j]
        joint_target_q[c + FREE_COORDS + j] = stance[j]


@wp.kernel
def track_peak(count: wp.array[int], peak: wp.array[int]):
    """``peak[i] = max(peak[i], count[i])``: the running maximum of a per-world counter (e.g. MuJoCo-Warp's
    ``nefc``, the constraint rows of the latest step). Launch dim=len(count)."""
    i = wp.tid()
    if count[i] > peak[i]:
        peak[i] = count[i]


@wp.kernel(enable_backward=False)
def add_base_velocity(dv: wp.array[wp.vec3], dofs_per_robot: int, joint_qd: wp.array[float]):
    """Add ``dv[r]`` (world frame [m/s]) to robot ``r``'s base linear velocity in ``joint_qd`` (a push; the angular
    velocity is left as it is). Launch dim=n_robots."""
    r = wp.tid()
    d = r * dofs_per_robot
    for k in range(3):
        joint_qd[d + k] = joint_qd[d + k] + dv[r][k]
