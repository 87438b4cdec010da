# SPDX-License-Identifier: Apache-2.0
"""Depth-camera ray casting against analytic primitives, triangle meshes and other robots.

One thread per output pixel of every camera: each thread casts ``supersample**2`` rays through its pixel,
keeps the nearest hit (min pooling, as the DiffPhysDrone renderer did) and writes one depth value.
Geometry is found through BVHs grouped by environment id (``wp.Bvh(groups=...)``, ``wp.Mesh(groups=...)``):
the static primitives of all environments share one BVH that never changes; the robots' collision
primitives share a second BVH whose leaves are refit from ``body_q`` every frame. A ray starts its
traversal at the root of its own environment's subtree, so robots of other environments are never
visited and the cost does not grow with the number of environments.

Conventions (all lengths in metres, quaternions ``xyzw`` as in Warp):

- Camera frame: ``+x`` forward (optical axis), ``+y`` left, ``+z`` up. Pixel ``(row, col) = (0, 0)`` is the
  top-left of the image; column ``c`` of ``W`` looks at ``y = (1 - 2 (c + 0.5) / W) * tan(hfov / 2)`` and row
  ``r`` of ``H`` at ``z = (1 - 2 (r + 0.5) / H) * tan(vfov / 2)`` on the plane ``x = 1``.
- Depth is planar (distance along the optical axis, what a D435i reports) when ``planar == 1``, or the
  Euclidean range along the ray when ``planar == 0``. Planar rays use the un-normalised direction
  ``(1, y, z)`` so that the ray parameter ``t`` *is* the planar depth.
- Primitive sizes, ``size: vec3`` per primitive: sphere ``(radius, -, -)``; box ``(hx, hy, hz)`` half extents;
  cylinder ``(radius, half_height, -)`` with its axis along local ``z``; capsule ``(radius, half_height, -)``
  (half height of the cylindrical part) along local ``z``.
- A ray that starts inside a primitive hits it at ``t = 0`` (reads as ``min_range`` after clipping).
"""

import warp as wp

PRIM_SPHERE = wp.constant(0)
PRIM_BOX = wp.constant(1)
PRIM_CYLINDER = wp.constant(2)
PRIM_CAPSULE = wp.constant(3)

NO_ROOT = wp.constant(-2)
"""Group-root sentinel: the environment has no item in this BVH/mesh (``-1`` would mean the global root)."""

NO_OWNER = wp.constant(-1)
"""Owner id of static primitives: never equal to a robot index."""

_SKIP_NONE = wp.constant(-2)
"""``skip_owner`` that matches no primitive (used for static geometry)."""

MISS = wp.constant(1.0e30)

_PARALLEL_EPS = wp.constant(1.0e-12)


@wp.struct
class CameraParams:
    """Pinhole depth camera shared by all robots.

    Attributes:
        mount: camera pose in the trunk frame (camera frame: +x forward, +y left, +z up) [m, quat xyzw].
        tan_half_h: tan(horizontal FOV / 2) [-].
        tan_half_v: tan(vertical FOV / 2) [-].
        supersample: rays per pixel along each image axis [-]; the pixel keeps the nearest of supersample**2.
        planar: 1 for planar depth along the optical axis, 0 for range along the ray.
        min_range: depths below this read as it [m].
        max_range: misses and depths beyond this read as it [m].
    """

    mount: wp.transform
    tan_half_h: float
    tan_half_v: float
    supersample: int
    planar: int
    min_range: float
    max_range: float


@wp.struct
class NoiseParams:
    """Depth noise: ``d + N(0, 1) * (std_base + std_quadratic * d^2)`` per ray, then holes per pixel.

    Attributes:
        enabled: 0 disables every noise term (the render is then deterministic).
        seed: base seed [-]; the per-frame seed is derived from it and the frame counter.
        std_base: constant part of the standard deviation [m].
        std_quadratic: coefficient of the squared depth in the standard deviation [1/m].
        hole_prob: probability that an output pixel is invalid [-].
        hole_value: depth written to an invalid pixel [m].
    """

    enabled: int
    seed: int
    std_base: float
    std_quadratic: float
    hole_prob: float
    hole_value: float


@wp.struct
class PrimitiveSet:
    """Analytic primitives behind one BVH grouped by environment id.

    Attributes:
        bvh: ``wp.Bvh.id`` over the primitives' world AABBs (0 when the set is empty).
        roots: per-environment group root, ``NO_ROOT`` for environments without primitives, shape [n_envs].
        world: world pose of each primitive, shape [n_prims] [m, quat xyzw].
        kind: ``PRIM_*`` type of each primitive, shape [n_prims].
        size: size of each primitive (see module docstring), shape [n_prims] [m].
        owner: robot index that owns each primitive (never seen by that robot), ``NO_OWNER`` for static ones,
            shape [n_prims].
    """

    bvh: wp.uint64
    roots: wp.array(dtype=wp.int32)
    world: wp.array(dtype=wp.transform)
    kind: wp.array(dtype=wp.int32)
    size: wp.array(dtype=wp.vec3)
    owner: wp.array(dtype=wp.int32)


@wp.struct
class MeshSet:
    """Static triangle meshes of all environments in one ``wp.Mesh`` grouped by environment id.

    Attributes:
        mesh: ``wp.Mesh.id`` in world coordinates (0 when there is no mesh).
        roots: per-environment group root, ``NO_ROOT`` for environments without triangles, shape [n_envs].
    """

    mesh: wp.uint64
    roots: wp.array(dtype=wp.int32)


@wp.struct
class GroundParams:
    """Horizontal ground plane per environment.

    Attributes:
        height: plane height z per environment [m], shape [n_envs].
        present: 1 where the environment has a ground plane, shape [n_envs].
    """

    height: wp.array(dtype=float)
    present: wp.array(dtype=wp.int32)


@wp.func
def _ray_sphere(o: wp.vec3, d: wp.vec3, radius: float) -> float:
    """Entry parameter of the ray ``o + t d`` into a sphere at the origin, ``MISS`` if none."""
    c = wp.dot(o, o) - radius * radius
    if c <= 0.0:
        return 0.0
    b = wp.dot(o, d)
    if b >= 0.0:
        return MISS
    a = wp.dot(d, d)
    disc = b * b - a * c
    if disc < 0.0:
        return MISS
    # c / (-b + sqrt) is the near root without cancellation when the origin is close to the surface
    return c / (-b + wp.sqrt(disc))


@wp.func
def _ray_box(o: wp.vec3, d: wp.vec3, half: wp.vec3) -> float:
    """Entry parameter of the ray ``o + t d`` into a box centred at the origin (slab test), ``MISS`` if none."""
    t_near = float(-MISS)
    t_far = float(MISS)
    for i in range(3):
        if wp.abs(d[i]) < _PARALLEL_EPS:
            if wp.abs(o[i]) > half[i]:
                return MISS
        else:
            inv = 1.0 / d[i]
            t0 = (-half[i] - o[i]) * inv
            t1 = (half[i] - o[i]) * inv
            t_near = wp.max(t_near, wp.min(t0, t1))
            t_far = wp.min(t_far, wp.max(t0, t1))
    if t_near > t_far or t_far < 0.0:
        return MISS
    return wp.max(t_near, 0.0)


@wp.func
def _ray_side(o: wp.vec3, d: wp.vec3, radius: float, half_height: float) -> float:
    """Entry parameter into the lateral surface of a z-axis cylinder, limited to ``|z| <= half_height``."""
    a = d[0] * d[0] + d[1] * d[1]
    if a < _PARALLEL_EPS:
        return MISS
    b = o[0] * d[0] + o[1] * d[1]
    c = o[0] * o[0] + o[1] * o[1] - radius * radius
    if c <= 0.0 or b >= 0.0:
        # inside the infinite cylinder (handled by the callers) or moving away from its axis
        return MISS
    disc = b * b - a * c
    if disc < 0.0:
        return MISS
    t = c / (-b + wp.sqrt(disc))
    z = o[2] + t * d[2]
    if wp.abs(z) > half_height:
        return MISS
    return t


@wp.func
def _ray_cylinder(o: wp.vec3, d: wp.vec3, radius: float, half_height: float) -> float:
    """Entry parameter into a solid z-axis cylinder centred at the origin (side and caps), ``MISS`` if none."""
    rr = radius * radius
    inside_radius = o[0] * o[0] + o[1] * o[1] <= rr
    if inside_radius and wp.abs(o[2]) <= half_height:
        return 0.0
    t_best = _ray_side(o, d, radius, half_height)
    if wp.abs(d[2]) > _PARALLEL_EPS:
        for k in range(2):
            zc = half_height
            if k == 1:
                zc = -half_height
            t = (zc - o[2]) / d[2]
            if t >= 0.0 and t < t_best:
                x = o[0] + t * d[0]
                y = o[1] + t * d[1]
                if x * x + y * y <= rr:
                    t_best = t
    return t_best


@wp.func
def _ray_capsule(o: wp.vec3, d: wp.vec3, radius: float, half_height: float) -> float:
    """Entry parameter into a z-axis capsule centred at the origin, ``MISS`` if none."""
    zc = wp.clamp(o[2], -half_height, half_height)
    axis_point = wp.vec3(0.0, 0.0, zc)
    if wp.length_sq(o - axis_point) <= radius * radius:
        return 0.0
    t_best = _ray_side(o, d, radius, half_height)
    top = wp.vec3(0.0, 0.0, half_height)
    t_best = wp.min(t_best, _ray_sphere(o - top, d, radius))
    t_best = wp.min(t_best, _ray_sphere(o + top, d, radius))
    return t_best


@wp.func
def intersect_ray_primitive(kind: int, pose: wp.transform, size: wp.vec3, o: wp.vec3, d: wp.vec3) -> float:
    """Entry parameter ``t`` of the world ray ``o + t d`` into one primitive, ``MISS`` if it misses.

    ``t`` is in units of ``|d|`` (``d`` need not be normalised); ``t = 0`` when ``o`` is inside.
    """
    q = wp.transform_get_rotation(pose)
    o_local = wp.quat_rotate_inv(q, o - wp.transform_get_translation(pose))
    d_local = wp.quat_rotate_inv(q, d)
    if kind == PRIM_BOX:
        return _ray_box(o_local, d_local, size)
    if kind == PRIM_CYLINDER:
        return _ray_cylinder(o_local, d_local, size[0], size[1])
    if kind == PRIM_SPHERE:
        return _ray_sphere(o_local, d_local, size[0])
    if kind == PRIM_CAPSULE:
        return _ray_capsule(o_local, d_local, size[0], size[1])
    return MISS


@wp.func
def primitive_half_extents(kind: int, q: wp.quat, size: wp.vec3) -> wp.vec3:
    """Half extents of the world AABB of a primitive with orientation ``q`` [m]."""
    if kind == PRIM_SPHERE:
        return wp.vec3(size[0], size[0], size[0])
    rot = wp.quat_to_matrix(q)
    if kind == PRIM_BOX:
        return wp.vec3(
            wp.abs(rot[0, 0]) * size[0] + wp.abs(rot[0, 1]) * size[1] + wp.abs(rot[0, 2]) * size[2],
            wp.abs(rot[1, 0]) * size[0] + wp.abs(rot[1, 1]) * size[1] + wp.abs(rot[1, 2]) * size[2],
            wp.abs(rot[2, 0]) * size[0] + wp.abs(rot[2, 1]) * size[1] + wp.abs(rot[2, 2]) * size[2],
        )
    radius = size[0]
    half_height = size[1]
    ext = wp.vec3()
    for i in range(3):
        axis_i = wp.abs(rot[i, 2])
        if kind == PRIM_CYLINDER:
            # disc of radius r spans r * sqrt(1 - a_i^2) along world axis i
            ext[i] = radius * wp.sqrt(wp.max(1.0 - axis_i * axis_i, 0.0)) + half_height * axis_i
        else:
            ext[i] = radius + half_height * axis_i
    return ext


@wp.func
def _trace_primitives(
    prims: PrimitiveSet, env: int, skip_owner: int, o: wp.vec3, d: wp.vec3, t_max: float
) -> float:
    """Nearest hit in ``prims`` of environment ``env`` closer than ``t_max``, skipping ``skip_owner``'s."""
    t_best = t_max
    root = prims.roots[env]
    if root == NO_ROOT:
        return t_best
    query = wp.bvh_query_ray(prims.bvh, o, d, root)
    item = int(0)
    while wp.bvh_query_next(query, item, t_best):
        if prims.owner[item] != skip_owner:
            t = intersect_ray_primitive(prims.kind[item], prims.world[item], prims.size[item], o, d)
            t_best = wp.min(t_best, t)
    return t_best


@wp.func
def _trace_scene(
    ground: GroundParams,
    static_prims: PrimitiveSet,
    meshes: MeshSet,
    robot_prims: PrimitiveSet,
    env: int,
    robot: int,
    o: wp.vec3,
    d: wp.vec3,
    t_max: float,
) -> float:
    """Nearest hit of one ray against everything robot ``robot`` of environment ``env`` can see."""
    t_best = t_max
    if ground.present[env] != 0:
        dz = ground.height[env] - o[2]
        if dz >= 0.0:
            t_best = 0.0
        elif d[2] < 0.0:
            t_best = wp.min(t_best, dz / d[2])
    t_best = _trace_primitives(static_prims, env, _SKIP_NONE, o, d, t_best)
    mesh_root = meshes.roots[env]
    if mesh_root != NO_ROOT:
        hit = wp.mesh_query_ray(meshes.mesh, o, d, t_best, mesh_root)
        if hit.result:
            t_best = wp.min(t_best, hit.t)
    t_best = _trace_primitives(robot_prims, env, robot, o, d, t_best)
    return t_best


@wp.kernel(enable_backward=False)
def compute_primitive_world_bounds(
    body_q: wp.array(dtype=wp.transform),
    prim_body: wp.array(dtype=wp.int32),
    prim_local: wp.array(dtype=wp.transform),
    prim_kind: wp.array(dtype=wp.int32),
    prim_size: wp.array(dtype=wp.vec3),
    # outputs
    prim_world: wp.array(dtype=wp.transform),
    lowers: wp.array(dtype=wp.vec3),
    uppers: wp.array(dtype=wp.vec3),
):
    """Pose each primitive in the world and write its AABB (the leaves of a BVH to refit).

    Launch dim=n_prims.
    body_q: [body_count] body poses in the world [m, quat xyzw].
    prim_body: [n_prims] body index of each primitive, -1 for a primitive fixed in the world.
    prim_local: [n_prims] primitive pose in its body frame (in the world when prim_body is -1) [m, quat xyzw].
    prim_kind: [n_prims] PRIM_* type. prim_size: [n_prims] sizes [m].
    prim_world: [n_prims] world poses [m, quat xyzw]. lowers, uppers: [n_prims] world AABB corners [m].
    """
    i = wp.tid()
    pose = prim_local[i]
    body = prim_body[i]
    if body >= 0:
        pose = wp.transform_multiply(body_q[body], pose)
    prim_world[i] = pose
    ext = primitive_half_extents(prim_kind[i], wp.transform_get_rotation(pose), prim_size[i])
    center = wp.transform_get_translation(pose)
    lowers[i] = center - ext
    uppers[i] = center + ext


@wp.kernel(enable_backward=False)
def compute_bvh_group_roots(
    bvh: wp.uint64,
    # outputs
    roots: wp.array(dtype=wp.int32),
):
    """Root node of each group (environment) of a grouped BVH, NO_ROOT for empty groups.

    Launch dim=n_envs. roots: [n_envs] node indices.
    """
    env = wp.tid()
    root = wp.bvh_get_group_root(bvh, env)
    if root < 0:
        root = NO_ROOT
    roots[env] = root


@wp.kernel(enable_backward=False)
def compute_mesh_group_roots(
    mesh: wp.uint64,
    # outputs
    roots: wp.array(dtype=wp.int32),
):
    """Root node of each group (environment) of a grouped wp.Mesh, NO_ROOT for empty groups.

    Launch dim=n_envs. roots: [n_envs] node indices.
    """
    env = wp.tid()
    root = wp.mesh_get_group_root(mesh, env)
    if root < 0:
        root = NO_ROOT
    roots[env] = root


@wp.kernel(enable_backward=False)
def advance_frame_counter(
    # outputs
    counter: wp.array(dtype=wp.int32),
):
    """Add one to the noise frame counter, on the device so the step can sit in a CUDA graph.

    Launch dim=1. counter: [1] frames rendered so far.
    """
    counter[0] = counter[0] + 1


@wp.kernel(enable_backward=False)
def cast_depth_rays(
    body_q: wp.array(dtype=wp.transform),
    cam_body: wp.array(dtype=wp.int32),
    cam_env: wp.array(dtype=wp.int32),
    camera: CameraParams,
    ground: GroundParams,
    static_prims: PrimitiveSet,
    meshes: MeshSet,
    robot_prims: PrimitiveSet,
    noise: NoiseParams,
    frame_counter: wp.array(dtype=wp.int32),
    robot_offset: int,
    # outputs
    depth: wp.array3d(dtype=float),
):
    """Render one depth pixel per thread for every robot camera.

    Launch dim=(n, H, W): robots ``robot_offset .. robot_offset + n - 1`` (dim=(n_robots, H, W) with offset 0 renders
    them all; the CPU sensor launches slices of the robots from several threads).
    body_q: [body_count] body poses in the world [m, quat xyzw].
    cam_body: [n_robots] body carrying each camera (the trunk). cam_env: [n_robots] environment of each robot.
    frame_counter: [1] frame index that seeds the noise (read only here, see advance_frame_counter).
    depth: [n_robots, H, W] float32 [m], in [min_range, max_range] (holes read noise.hole_value).
    """
    slot, row, col = wp.tid()
    robot = robot_offset + slot
    height = depth.shape[1]
    width = depth.shape[2]
    env = cam_env[robot]
    cam = wp.transform_multiply(body_q[cam_body[robot]], camera.mount)
    o = wp.transform_get_translation(cam)
    q = wp.transform_get_rotation(cam)

    ss = camera.supersample
    inv_w = 1.0 / float(width * ss)
    inv_h = 1.0 / float(height * ss)
    max_range = camera.max_range

    rng = wp.uint32(0)
    if noise.enabled != 0:
        frame_rng = wp.rand_init(noise.seed, frame_counter[0])
        rng = wp.rand_init(wp.randi(frame_rng), (robot * height + row) * width + col)

    pixel_depth = max_range
    for sy in range(ss):
        v = (float(row * ss + sy) + 0.5) * inv_h
        for sx in range(ss):
            u = (float(col * ss + sx) + 0.5) * inv_w
            d_cam = wp.vec3(1.0, (1.0 - 2.0 * u) * camera.tan_half_h, (1.0 - 2.0 * v) * camera.tan_half_v)
            if camera.planar == 0:
                d_cam = wp.normalize(d_cam)
            d = wp.quat_rotate(q, d_cam)
            t = _trace_scene(ground, static_prims, meshes, robot_prims, env, robot, o, d, max_range)
            if t < max_range:
                if noise.enabled != 0:
                    t += wp.randn(rng) * (noise.std_base + noise.std_quadratic * t * t)
                t = wp.clamp(t, camera.min_range, max_range)
            else:
                t = max_range
            pixel_depth = wp.min(pixel_depth, t)

    if noise.enabled != 0:
        if wp.randf(rng) < noise.hole_prob:
            pixel_depth = noise.hole_value
    depth[robot, row, col] = pixel_depth


@wp.kernel(enable_backward=False)
def compute_camera_transforms(
    body_q: wp.array(dtype=wp.transform),
    cam_body: wp.array(dtype=wp.int32),
    mount: wp.transform,
    # outputs
    cam_pose: wp.array(dtype=wp.transformf),
):
    """World pose of each robot's camera, ``body_q[cam_body] * mount`` (for renderers that take camera poses).

    Launch dim=n_robots. body_q: [body_count] [m, quat xyzw]. cam_body: [n_robots]. mount: camera in the body
    frame. cam_pose: [n_robots] world camera poses [m, quat xyzw].
    """
    r = wp.tid()
    cam_pose[r] = wp.transform_multiply(body_q[cam_body[r]], mount)


@wp.kernel(enable_backward=False)
def normalize_depth_values(
    depth: wp.array(dtype=float),
    near: float,
    far: float,
    # outputs
    out: wp.array(dtype=float),
):
    """Policy input ``3 / clamp(depth, near, far) - 0.6`` (DiffPhysDrone's inverse-depth code).

    Launch dim=n (flattened). depth: [n] [m]. out: [n] [1/m, offset]; may alias depth.
    """
    i = wp.tid()
    out[i] = 3.0 / wp.clamp(depth[i], near, far) - 0.6
