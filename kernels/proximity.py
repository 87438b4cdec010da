# SPDX-License-Identifier: Apache-2.0
"""Distance to the nearest obstacle and approach speed toward it, for the navigation losses.

Geometry lives in the xy plane (``z`` is ignored): static vertical cylinders (trees, poles) ``(cx, cy, radius)``,
static boxes (walls, fences) with pose ``(cx, cy, yaw)`` and half extents ``(hx, hy)``, and every other robot of
the same environment as a disc of radius ``robot_radius`` at its detached position. Static geometry is grouped per
environment in CSR form (``*_offsets[e] .. *_offsets[e+1]``); robot ``i`` belongs to environment
``i // robots_per_env`` and is compared with all robots of that environment by brute force (fine for
``robots_per_env <= 512``: 80 steps x 4096 robots x 512 neighbours is ~0.17 G pair tests per rollout).

Two kernels split the job so that only the robot's own state carries gradients:

1. :func:`find_nearest_obstacle` (forward only, never on the tape) returns, at the detached query positions, the
   signed distance ``d*`` from the robot centre to the nearest obstacle surface and the outward unit normal
   ``n*`` there (the nearest point is detached, as in DiffPhysDrone). :func:`find_nearest_obstacle_kind` also
   says whether that obstacle is static or another robot, for losses that weigh the two apart.
2. :func:`evaluate_proximity` linearises around that point: ``d = d* - body_radius + n* . (p - p_query)``
   (equal to ``d*`` - body_radius in the forward pass, gradient ``n*`` w.r.t. the surrogate position ``p``) and
   ``v_obs = max(0, -v . n*)`` (approach speed, gradient w.r.t. the surrogate velocity), where ``v`` is the
   step's displacement over ``dt``: the simulated velocity in the forward pass when the surrogate is pinned, the
   surrogate's ``v[k]`` in the backward pass.

``d`` is the clearance between the robot's disc (``body_radius``) and the obstacle, negative when overlapping.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .pointmass import types_for

NO_OBSTACLE_DISTANCE = 1.0e3  # d* reported when an environment has nothing to collide with [m]
NEAREST_STATIC = wp.constant(0)  # kind: the nearest obstacle is static geometry (or there is none)
NEAREST_ROBOT = wp.constant(1)  # kind: the nearest obstacle is another robot


@functools.cache
def proximity_kernels(scalar: type = wp.float32) -> SimpleNamespace:
    """Proximity kernels for one scalar type.

    Returns a namespace with ``find_nearest_obstacle``, ``find_nearest_obstacle_kind`` (which also labels the
    nearest obstacle static or robot), ``evaluate_proximity`` and the ``@wp.func`` helpers ``cylinder_distance``,
    ``box_distance`` and ``nearest_obstacle``.

    Args:
        scalar: ``wp.float32`` or ``wp.float64``.
    """
    S = scalar
    V2 = types_for(S).V2
    V3 = types_for(S).V3

    @wp.func
    def cylinder_distance(p: V3, center: V3, radius: S):
        """Signed distance [m] from p to a vertical cylinder's surface (xy), and the outward unit normal."""
        dx = p[0] - center[0]
        dy = p[1] - center[1]
        r = wp.sqrt(dx * dx + dy * dy)
        n = V3(S(1.0), S(0.0), S(0.0))
        if r > S(1.0e-9):
            n = V3(dx / r, dy / r, S(0.0))
        return r - radius, n

    @wp.func
    def box_distance(p: V3, pose: V3, half: V2):
        """Signed distance [m] from p to a yawed box's boundary (xy), and the outward unit normal.

        pose: (cx, cy, yaw) [m, m, rad]; half: half extents along the box's own x and y [m].
        """
        c = wp.cos(pose[2])
        s = wp.sin(pose[2])
        wx = p[0] - pose[0]
        wy = p[1] - pose[1]
        # point in the box frame
        lx = c * wx + s * wy
        ly = -s * wx + c * wy
        qx = wp.abs(lx) - half[0]
        qy = wp.abs(ly) - half[1]
        sx = S(1.0)
        if lx < S(0.0):
            sx = S(-1.0)
        sy = S(1.0)
        if ly < S(0.0):
            sy = S(-1.0)
        dist = S(0.0)
        nx = S(0.0)
        ny = S(0.0)
        if qx > S(0.0) or qy > S(0.0):
            ox = wp.max(qx, S(0.0))
            oy = wp.max(qy, S(0.0))
            dist = wp.sqrt(ox * ox + oy * oy)
            nx = sx * ox / dist
            ny = sy * oy / dist
        else:
            # inside: the nearest face is the one with the largest (least negative) q
            if qx > qy:
                dist = qx
                nx = sx
            else:
                dist = qy
                ny = sy
        return dist, V3(c * nx - s * ny, s * nx + c * ny, S(0.0))

    @wp.func
    def nearest_obstacle(
        p: V3,
        k: int,
        i: int,
        p_others: wp.array2d(dtype=V3),
        cylinders: wp.array(dtype=V3),
        cylinder_offsets: wp.array(dtype=wp.int32),
        box_poses: wp.array(dtype=V3),
        box_half_extents: wp.array(dtype=V2),
        box_offsets: wp.array(dtype=wp.int32),
        robots_per_env: int,
        robot_radius: S,
    ):
        """Nearest obstacle surface to robot ``i`` at ``p`` (step ``k``): signed distance [m], outward unit normal,
        and its kind (:data:`NEAREST_STATIC` for a cylinder, a box or nothing, :data:`NEAREST_ROBOT` for another
        robot)."""
        env = i // robots_per_env
        best = S(NO_OBSTACLE_DISTANCE)
        best_n = V3()
        kind = NEAREST_STATIC
        for c in range(cylinder_offsets[env], cylinder_offsets[env + 1]):
            cyl = cylinders[c]
            d, n = cylinder_distance(p, cyl, cyl[2])
            if d < best:
                best = d
                best_n = n
        for b in range(box_offsets[env], box_offsets[env + 1]):
            d, n = box_distance(p, box_poses[b], box_half_extents[b])
            if d < best:
                best = d
                best_n = n
        first = env * robots_per_env
        for j in range(first, first + robots_per_env):
            if j != i:
                d, n = cylinder_distance(p, p_others[k, j], robot_radius)
                if d < best:
                    best = d
                    best_n = n
                    kind = NEAREST_ROBOT
        return best, best_n, kind

    @wp.kernel(enable_backward=False)
    def find_nearest_obstacle(
        p_query: wp.array2d(dtype=V3),
        p_others: wp.array2d(dtype=V3),
        cylinders: wp.array(dtype=V3),
        cylinder_offsets: wp.array(dtype=wp.int32),
        box_poses: wp.array(dtype=V3),
        box_half_extents: wp.array(dtype=V2),
        box_offsets: wp.array(dtype=wp.int32),
        robots_per_env: int,
        robot_radius: S,
        # outputs
        distance: wp.array2d(dtype=S),
        normal: wp.array2d(dtype=V3),
    ):
        """Nearest obstacle per robot and step (detached). Launch dim=(T, n_robots).

        p_query: [T, n] robot centres [m]. p_others: [T, n] positions of the robots seen as obstacles [m] (the
        robot itself is skipped). cylinders: [n_cyl] (cx, cy, radius) [m]; cylinder_offsets: [n_env + 1] CSR
        bounds into cylinders. box_poses: [n_box] (cx, cy, yaw) [m, m, rad]; box_half_extents: [n_box] (hx, hy)
        [m]; box_offsets: [n_env + 1]. robots_per_env: robots per environment (robot i is in env
        i // robots_per_env). robot_radius: disc radius of the other robots [m].
        Outputs: distance: [T, n] signed distance from the centre to the nearest surface [m]
        (NO_OBSTACLE_DISTANCE when there is none); normal: [T, n] outward unit normal there (z = 0).
        """
        k, i = wp.tid()
        best, best_n, _kind = nearest_obstacle(p_query[k, i], k, i, p_others, cylinders, cylinder_offsets,
                                               box_poses, box_half_extents, box_offsets, robots_per_env,
                                               robot_radius)  # fmt: skip
        distance[k, i] = best
        normal[k, i] = best_n

    @wp.kernel(enable_backward=False)
    def find_nearest_obstacle_kind(
        p_query: wp.array2d(dtype=V3),
        p_others: wp.array2d(dtype=V3),
        cylinders: wp.array(dtype=V3),
        cylinder_offsets: wp.array(dtype=wp.int32),
        box_poses: wp.array(dtype=V3),
        box_half_extents: wp.array(dtype=V2),
        box_offsets: wp.array(dtype=wp.int32),
        robots_per_env: int,
        robot_radius: S,
        # outputs
        distance: wp.array2d(dtype=S),
        normal: wp.array2d(dtype=V3),
        kind: wp.array2d(dtype=wp.int32),
    ):
        """:func:`find_nearest_obstacle` that also says what the nearest obstacle is. Launch dim=(T, n_robots).

        Inputs and the first two outputs as :func:`find_nearest_obstacle`. Outputs: kind: [T, n]
        :data:`NEAREST_ROBOT` where the nearest surface is another robot's disc, else :data:`NEAREST_STATIC`
        (read by ``losses_nav.accumulate_proximity_losses_by_kind``).
        """
        k, i = wp.tid()
        best, best_n, best_kind = nearest_obstacle(p_query[k, i], k, i, p_others, cylinders, cylinder_offsets,
                                                   box_poses, box_half_extents, box_offsets, robots_per_env,
                                                   robot_radius)  # fmt: skip
        distance[k, i] = best
        normal[k, i] = best_n
        kind[k, i] = best_kind

    @wp.kernel
    def evaluate_proximity(
        p: wp.array2d(dtype=V3),
        p_query: wp.array2d(dtype=V3),
        nearest_distance: wp.array2d(dtype=S),
        nearest_normal: wp.array2d(dtype=V3),
        dt: S,
        body_radius: S,
        # outputs
        d: wp.array2d(dtype=S),
        v_obs: wp.array2d(dtype=S),
    ):
        """Differentiable clearance and approach speed at the end of each step. Launch dim=(T, n_robots).

        p: [T+1, n] surrogate positions [m] (gradient). p_query: [T, n] the detached positions p[k+1] the
        nearest obstacle was found at [m]. nearest_distance, nearest_normal: [T, n] from find_nearest_obstacle.
        dt: step [s]. body_radius: the robot's own disc radius [m].
        Outputs: d: [T, n] clearance d* - body_radius + n*.(p[k+1] - p_query) [m]; v_obs: [T, n] approach speed
        max(0, -v.n*) with v = (p[k+1] - p[k]) / dt the step's velocity [m/s] (pinned to the simulation, this is
        the simulated velocity in the forward pass and the surrogate's in the backward pass).
        """
        k, i = wp.tid()
        n = nearest_normal[k, i]
        x = p[k + 1, i]
        d[k, i] = nearest_distance[k, i] - body_radius + wp.dot(n, x - p_query[k, i])
        v_obs[k, i] = wp.max(S(0.0), -wp.dot((x - p[k, i]) / dt, n))

    return SimpleNamespace(
        cylinder_distance=cylinder_distance,
        box_distance=box_distance,
        nearest_obstacle=nearest_obstacle,
        find_nearest_obstacle=find_nearest_obstacle,
        find_nearest_obstacle_kind=find_nearest_obstacle_kind,
        evaluate_proximity=evaluate_proximity,
    )


for _scalar in (wp.float32, wp.float64):
    proximity_kernels(_scalar)
