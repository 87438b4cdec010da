# SPDX-License-Identifier: Apache-2.0
"""Ray-casting kernels against analytic float64 geometry, BVH traversal against brute force, noise statistics."""

import math
from dataclasses import replace

import numpy as np
import pytest
import warp as wp
import warpswarm_kernels.raycast as rc

from warpswarm.camera import CameraConfig, DepthNoiseConfig, normalize_depth
from warpswarm.sensor import DepthSensor, EnvGeometry, PrimitiveTable, render_reference_numpy

NO_NOISE = DepthNoiseConfig(enabled=False)
TOL = 1e-4  # [m]


@pytest.fixture(params=["cpu", "cuda:0"])
def device(request):
    if request.param.startswith("cuda") and not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    return request.param


def _pose(pos, yaw=0.0, pitch=0.0):
    """[7] pose (xyzw quat) from yaw about z then pitch about the rotated y (positive pitch looks down)."""
    qz = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    qy = np.array([0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)])
    x1, y1, z1, w1 = qz
    x2, y2, z2, w2 = qy
    q = np.array(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    )
    return np.concatenate([np.asarray(pos, dtype=np.float64), q])


def _no_robots():
    return PrimitiveTable.concatenate([])


def _camera(**kw):
    """Camera mounted at the body origin (so the body pose is the camera pose), noise off unless given."""
    kw.setdefault("noise", NO_NOISE)
    return CameraConfig(mount_pos=(0.0, 0.0, 0.0), **kw)


def _render(camera, static, body_q, device, cam_env=None, robots=None, frames=1):
    body_q = np.atleast_2d(np.asarray(body_q, dtype=np.float64))
    n = len(body_q)
    cam_env = np.zeros(n, dtype=np.int32) if cam_env is None else np.asarray(cam_env)
    sensor = DepthSensor.from_tables(
        robots=_no_robots() if robots is None else robots,
        static=static,
        cam_body=np.arange(n),
        cam_env=cam_env,
        body_q=body_q,
        camera=camera,
        device=device,
    )
    state = type("S", (), {"body_q": wp.array(body_q.astype(np.float32), dtype=wp.transform, device=device)})()
    images = [sensor.render(state).numpy().copy() for _ in range(frames)]
    return (images[0] if frames == 1 else np.stack(images)), sensor, state


def _world_dirs(camera, pose):
    """World ray directions [H*s, W*s, 3] of a camera at ``pose`` (mount at the body origin), float64."""
    d = camera.ray_directions()
    q = pose[3:]
    xyz, w = q[:3], q[3]
    t = 2.0 * np.cross(xyz, d)
    return d + w * t + np.cross(xyz, t)


def test_ground_plane_analytic(device):
    """Planar and range depth to the z=0 plane from a pitched camera equal h / -d_z."""
    h = 0.4
    pose = _pose([0.0, 0.0, h], yaw=0.3, pitch=math.radians(20.0))
    for planar in (True, False):
        cam = _camera(planar_depth=planar, max_range=50.0, min_range=0.0)
        depth, _, _ = _render(cam, [EnvGeometry(ground_height=0.0)], pose, device)
        d = _world_dirs(cam, pose)
        with np.errstate(divide="ignore"):
            expected = np.where(d[..., 2] < 0.0, h / -d[..., 2], np.inf)
        expected = np.where(expected < cam.max_range, expected, cam.max_range)
        assert np.any(expected < cam.max_range) and np.any(expected == cam.max_range)
        np.testing.assert_allclose(depth[0], expected, atol=TOL, rtol=0.0)


def test_fronto_parallel_box_reads_constant_planar_depth(device):
    """Every ray that hits a wall facing the camera reads the same planar depth: the wall distance."""
    cam = _camera()
    wall = EnvGeometry(
        ground_height=None, box_pos=[[3.2, 0.5, 0.0]], box_quat=[[0, 0, 0, 1]], box_half=[[0.2, 1.0, 0.8]]
    )
    pose = _pose([0.0, 0.0, 0.0])
    depth, _, _ = _render(cam, [wall], pose, device)
    d = _world_dirs(cam, pose)
    hit = (np.abs(3.0 * d[..., 1] - 0.5) <= 1.0) & (np.abs(3.0 * d[..., 2]) <= 0.8)
    assert 10 < hit.sum() < hit.size
    np.testing.assert_allclose(depth[0][hit], 3.0, atol=TOL, rtol=0.0)
    np.testing.assert_array_equal(depth[0][~hit], cam.max_range)


@pytest.mark.parametrize(
    ("kind", "expected"),
    [
        ("cylinder_side", 2.5 - 0.3),
        ("cylinder_cap", 2.5 - 0.6),
        ("sphere", 2.5 - 0.4),
        ("capsule", 2.5 - 0.25 - 0.5),
        ("mesh", 2.5),
    ],
)
def test_centre_ray_hits_primitive_at_known_range(device, kind, expected):
    """A 3x3 camera's centre ray looks straight down +x at a primitive centred 2.5 m ahead."""
    cam = _camera(width=3, height=3, hfov_deg=20.0, vfov_deg=20.0, planar_depth=False)
    lying = [0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]  # local z -> world x
    kwargs = {
        "cylinder_side": dict(
            cylinder_pos=[[2.5, 0, 0]], cylinder_quat=[[0, 0, 0, 1]], cylinder_radius=[0.3], cylinder_half_height=[0.5]
        ),
        "cylinder_cap": dict(
            cylinder_pos=[[2.5, 0, 0]], cylinder_quat=[lying], cylinder_radius=[0.3], cylinder_half_height=[0.6]
        ),
        "sphere": dict(sphere_pos=[[2.5, 0, 0]], sphere_radius=[0.4]),
        "mesh": dict(
            mesh_vertices=[[2.5, -1, -1], [2.5, 1, -1], [2.5, 1, 1], [2.5, -1, 1]],
            mesh_triangles=[[0, 1, 2], [0, 2, 3]],
        ),
    }
    if kind == "capsule":
        # capsules are robot primitives: one owned by a second (camera-less from here) robot
        robots = PrimitiveTable(
            kind=[rc.PRIM_CAPSULE], body=[1], local_pos=[[0, 0, 0]], local_quat=[lying], size=[[0.25, 0.5, 0]],
            owner=[1], env=[0],
        )  # fmt: skip
        body_q = np.stack([_pose([0, 0, 0]), _pose([2.5, 0, 0])])
        depth, _, _ = _render(cam, [EnvGeometry(ground_height=None)], body_q, device, robots=robots)
    else:
        depth, _, _ = _render(cam, [EnvGeometry(ground_height=None, **kwargs[kind])], _pose([0, 0, 0]), device)
    assert abs(depth[0, 1, 1] - expected) < TOL


def _random_scene(rng, n_box, n_cyl, n_sph, extent):
    def quats(n):
        q = rng.normal(size=(n, 4))
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    return EnvGeometry(
        ground_height=0.0,
        box_pos=rng.uniform(-extent, extent, (n_box, 3)) + [0, 0, extent],
        box_quat=quats(n_box),
        box_half=rng.uniform(0.05, 0.4, (n_box, 3)),
        cylinder_pos=rng.uniform(-extent, extent, (n_cyl, 3)) + [0, 0, extent],
        cylinder_quat=quats(n_cyl),
        cylinder_radius=rng.uniform(0.02, 0.3, n_cyl),
        cylinder_half_height=rng.uniform(0.05, 0.8, n_cyl),
        sphere_pos=rng.uniform(-extent, extent, (n_sph, 3)) + [0, 0, extent],
        sphere_radius=rng.uniform(0.05, 0.3, n_sph),
        mesh_vertices=rng.uniform(-extent, extent, (30, 3)) + [0, 0, extent],
        mesh_triangles=rng.integers(0, 30, (10, 3)),
    )


@pytest.mark.parametrize("supersample", [1, 2])
def test_bvh_traversal_matches_brute_force(device, supersample):
    """Hundreds of random primitives: the BVH render equals the float64 brute-force render."""
    rng = np.random.default_rng(7)
    scene = _random_scene(rng, 150, 100, 50, extent=4.0)
    poses = np.stack([_pose(rng.uniform(-3, 3, 3) + [0, 0, 4], yaw=rng.uniform(-3, 3)) for _ in range(4)])
    cam = _camera(supersample=supersample)
    depth, sensor, state = _render(cam, [scene], poses, device)
    ref = sensor.render_reference(state)
    assert (ref < cam.max_range).mean() > 0.5
    np.testing.assert_allclose(depth, ref, atol=TOL, rtol=0.0)


def test_environments_are_isolated(device):
    """Static geometry and robots of environment 1 are invisible from environment 0 at the same pose."""
    box = dict(box_pos=[[2.0, 0, 0]], box_quat=[[0, 0, 0, 1]], box_half=[[0.1, 3, 3]])
    static = [EnvGeometry(ground_height=None), EnvGeometry(ground_height=None, **box)]
    robots = PrimitiveTable(
        kind=[rc.PRIM_SPHERE, rc.PRIM_SPHERE], body=[2, 3], local_pos=np.zeros((2, 3)),
        local_quat=[[0, 0, 0, 1]] * 2, size=[[0.5, 0, 0]] * 2, owner=[2, 3], env=[1, 1],
    )  # fmt: skip
    body_q = np.stack([_pose([0, 0, 0]), _pose([0, 0, 0]), _pose([1.0, 0, 0]), _pose([1.0, 0.0, 0])])
    cam = _camera()
    depth, _, _ = _render(cam, static, body_q, device, cam_env=[0, 1, 1, 1], robots=robots)
    np.testing.assert_array_equal(depth[0], cam.max_range)
    assert depth[1].min() < 0.6  # the sphere robots at 1 m (radius 0.5) in environment 1


def test_robot_never_sees_its_own_primitives(device):
    """A camera inside its own box sees through it; the same box owned by another robot reads min range."""
    cam = _camera()
    box = dict(kind=[rc.PRIM_BOX], body=[0], local_pos=[[0, 0, 0]], local_quat=[[0, 0, 0, 1]], size=[[1, 1, 1]])
    static = [EnvGeometry(ground_height=None)]
    body_q = np.stack([_pose([0, 0, 0]), _pose([0, 0, 0])])
    own = PrimitiveTable(owner=[0], env=[0], **box)
    depth, _, _ = _render(cam, static, body_q, device, robots=own, cam_env=[0, 0])
    np.testing.assert_array_equal(depth[0], cam.max_range)
    np.testing.assert_allclose(depth[1], cam.min_range, atol=TOL)  # robot 1 starts inside robot 0's box


def test_clipping_to_range(device):
    """Hits nearer than min_range read min_range; misses read exactly max_range."""
    cam = _camera(min_range=0.3, max_range=10.0)
    near = EnvGeometry(ground_height=None, box_pos=[[0.2, 0, 0]], box_quat=[[0, 0, 0, 1]], box_half=[[0.05, 5, 5]])
    depth, _, _ = _render(cam, [near], _pose([0, 0, 0]), device)
    np.testing.assert_allclose(depth, 0.3, atol=1e-6)
    empty, _, _ = _render(cam, [EnvGeometry(ground_height=None)], _pose([0, 0, 0]), device)
    np.testing.assert_array_equal(empty, 10.0)


def test_supersampling_keeps_thin_obstacles(device):
    """A 5 cm pole between the 16 centre rays is only seen with 4x4 supersampling (min pooling)."""
    pole = EnvGeometry(
        ground_height=None,
        cylinder_pos=[[3.0, 0, 0]], cylinder_quat=[[0, 0, 0, 1]], cylinder_radius=[0.05], cylinder_half_height=[2.0],
    )  # fmt: skip
    coarse, _, _ = _render(_camera(supersample=1), [pole], _pose([0, 0, 0]), device)
    fine, _, _ = _render(_camera(supersample=4), [pole], _pose([0, 0, 0]), device)
    np.testing.assert_array_equal(coarse, 10.0)
    assert np.all(fine[0, :, 7:9] < 3.0) and np.all(fine[0, :, :7] == 10.0)


def _walls(d_left, d_right):
    """Two fronto-parallel walls: the left half of the image at d_left, the right half at d_right [m]."""
    return EnvGeometry(
        ground_height=None,
        box_pos=[[d_left + 0.1, 50.0, 0.0], [d_right + 0.1, -50.0, 0.0]],
        box_quat=[[0, 0, 0, 1]] * 2,
        box_half=[[0.1, 50.0, 50.0]] * 2,
    )


def test_noise_off_is_deterministic(device):
    frames, _, _ = _render(_camera(), [_walls(1.0, 5.0)], _pose([0, 0, 0]), device, frames=3)
    np.testing.assert_array_equal(frames[0], frames[1])
    np.testing.assert_array_equal(frames[0], frames[2])
    np.testing.assert_allclose(frames[0, 0, :, :8], 1.0, atol=TOL)


def test_noise_is_seeded_and_grows_with_distance(device):
    noise = DepthNoiseConfig(enabled=True, seed=3, std_base=0.002, std_quadratic=0.01, hole_prob=0.0)
    cam = _camera(noise=noise, max_range=20.0)
    scene = [_walls(1.0, 5.0)]
    a, sensor, state = _render(cam, scene, _pose([0, 0, 0]), device, frames=40)
    b, _, _ = _render(cam, scene, _pose([0, 0, 0]), device, frames=40)
    np.testing.assert_array_equal(a, b)  # same seed, same stream
    assert not np.array_equal(a[0], a[1])  # the stream advances each frame
    sensor.reset_noise(0)
    np.testing.assert_array_equal(sensor.render(state).numpy(), a[0])
    c, _, _ = _render(replace(cam, noise=replace(noise, seed=4)), scene, _pose([0, 0, 0]), device)
    assert not np.array_equal(c, a[0])
    near, far = a[:, 0, :, :8], a[:, 0, :, 8:]
    for values, dist in ((near, 1.0), (far, 5.0)):
        expected_std = noise.std_base + noise.std_quadratic * dist**2
        assert abs(values.mean() - dist) < 4.0 * expected_std / math.sqrt(values.size)
        assert abs(values.std() / expected_std - 1.0) < 0.1
    assert far.std() > 10.0 * near.std()


def test_holes_read_max_or_zero(device):
    for reads_max, value in ((True, 10.0), (False, 0.0)):
        noise = DepthNoiseConfig(enabled=True, std_base=0.0, std_quadratic=0.0, hole_prob=0.3, hole_reads_max=reads_max)
        frames, _, _ = _render(_camera(noise=noise), [_walls(2.0, 2.0)], _pose([0, 0, 0]), device, frames=20)
        holes = frames == value
        assert abs(holes.mean() - 0.3) < 0.05
        np.testing.assert_allclose(frames[~holes], 2.0, atol=TOL)


def test_normalize_depth_numpy_and_warp(device):
    d = np.array([0.0, 0.3, 1.0, 3.0, 10.0, 30.0], dtype=np.float32)
    expected = 3.0 / np.clip(d.astype(np.float64), 0.3, 24.0) - 0.6
    np.testing.assert_allclose(normalize_depth(d), expected, rtol=1e-6)
    out = normalize_depth(wp.array(d.reshape(2, 3), dtype=float, device=device))
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out.numpy().reshape(-1), expected, rtol=1e-6)


def test_cpu_and_gpu_agree():
    if not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    rng = np.random.default_rng(11)
    scene = _random_scene(rng, 80, 60, 30, extent=4.0)
    poses = np.stack([_pose(rng.uniform(-3, 3, 3) + [0, 0, 4], yaw=rng.uniform(-3, 3)) for _ in range(3)])
    noise = DepthNoiseConfig(enabled=True, seed=5)
    for cam in (_camera(supersample=2), _camera(noise=noise)):
        cpu, _, _ = _render(cam, [scene], poses, "cpu", frames=2)
        gpu, _, _ = _render(cam, [scene], poses, "cuda:0", frames=2)
        # identical rays and random streams; only float rounding differs (a hole or a grazing hit may flip)
        assert np.mean(np.abs(cpu - gpu) < TOL) > 0.995


def test_reference_renderer_sees_what_it_should():
    """The float64 reference itself: a sphere straight ahead reads its near surface."""
    cam = _camera(width=3, height=3, hfov_deg=10.0, vfov_deg=10.0, planar_depth=False)
    static = [EnvGeometry(ground_height=None, sphere_pos=[[4.0, 0, 0]], sphere_radius=[1.0])]
    ref = render_reference_numpy(
        camera=cam, body_q=_pose([0, 0, 0])[None], cam_body=[0], cam_env=[0], robots=_no_robots(), static=static
    )
    assert abs(ref[0, 1, 1] - 3.0) < 1e-12
