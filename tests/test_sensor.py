# SPDX-License-Identifier: Apache-2.0
"""DepthSensor on a Newton model of Go2 robots: other robots, own body, environments, golden image, devices.

Regenerate the golden image (after an intended change of the renderer's conventions only) with
``python tests/test_sensor.py --regen``; see :func:`render_golden`.
"""

import math
import sys
from dataclasses import replace
from pathlib import Path

import newton
import numpy as np
import pytest
import warp as wp

from warpswarm.camera import CameraConfig, DepthNoiseConfig
from warpswarm.sensor import DepthSensor, EnvGeometry, PrimitiveTable, static_from_model

GO2_XML = Path(__file__).resolve().parents[1] / "warpswarm" / "assets" / "go2.xml"
GOLDEN = Path(__file__).resolve().parent / "data" / "golden_depth_two_envs.npy"
BODIES_PER_ROBOT = 17
STANCE = np.array([0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5])
TRUNK_HALF_X = 0.1881  # go2.xml trunk box half length [m]
BASE_HEIGHT = 0.295  # settled stance [m]
NO_NOISE = DepthNoiseConfig(enabled=False)
TOL = 1e-4  # [m]


@pytest.fixture(params=["cpu", "cuda:0"])
def device(request):
    if request.param.startswith("cuda") and not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    return request.param


def go2_swarm(poses, device="cpu", static_boxes=None):
    """Newton model of Go2 robots in stance at ``poses`` [(x, y, yaw)], and a state after forward kinematics.

    Args:
        poses: one (x, y, yaw) per robot [m, m, rad]; the base height is the settled stance height.
        device: Warp device.
        static_boxes: optional [(pos, half)] world boxes added as static Newton shapes.

    Returns:
        (model, state, trunk body indices, robot_of_body).
    """
    robot = newton.ModelBuilder()
    robot.add_mjcf(str(GO2_XML))
    builder = newton.ModelBuilder()
    for _ in poses:
        builder.add_builder(robot)
    for pos, half in static_boxes or []:
        builder.add_shape_box(-1, xform=wp.transform(wp.vec3(*pos), wp.quat_identity()), hx=half[0], hy=half[1],
                              hz=half[2])  # fmt: skip
    builder.add_ground_plane()
    model = builder.finalize(device=device)
    q = model.joint_q.numpy()
    for r, (x, y, yaw) in enumerate(poses):
        q[r * 19 : r * 19 + 3] = [x, y, BASE_HEIGHT]
        q[r * 19 + 3 : r * 19 + 7] = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
        q[r * 19 + 7 : r * 19 + 19] = STANCE
    state = model.state()
    state.joint_q.assign(q)
    newton.eval_fk(model, state.joint_q, state.joint_qd, state)
    n = len(poses)
    assert model.body_count == n * BODIES_PER_ROBOT
    assert all(model.body_label[r * BODIES_PER_ROBOT].endswith("trunk") for r in range(n))
    return model, state, np.arange(n) * BODIES_PER_ROBOT, np.repeat(np.arange(n), BODIES_PER_ROBOT)


def _sensor(model, state, trunks, robot_of_body, env, static, camera, device):
    return DepthSensor(model, trunks, np.asarray(env), robot_of_body, static, camera, device=device)


def test_robot_ahead_seen_at_trunk_distance(device):
    """A narrow centre ray from robot 0 hits the rear face of robot 1's trunk 2 m ahead."""
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.0), (2.0, 0.0, 0.0)], device)
    ground = [EnvGeometry(ground_height=0.0)]
    narrow = CameraConfig(width=3, height=3, hfov_deg=4.0, vfov_deg=4.0, noise=NO_NOISE)
    depth = _sensor(model, state, trunks, rob, [0, 0], ground, narrow, device).render(state).numpy()
    expected = (2.0 - TRUNK_HALF_X) - 0.33  # planar depth from the camera at x = 0.33
    assert abs(depth[0, 1, 1] - expected) < TOL
    # and the full 16x12 image agrees with the float64 brute-force reference everywhere
    full = CameraConfig(noise=NO_NOISE, supersample=4)
    sensor = _sensor(model, state, trunks, rob, [0, 0], ground, full, device)
    image = sensor.render(state).numpy()
    np.testing.assert_allclose(image, sensor.render_reference(state), atol=TOL, rtol=0.0)
    assert 1.0 < image[0, 3:8, 5:11].min() <= expected + TOL  # its legs may stand nearer than the trunk face


@pytest.mark.parametrize("rpy", [(0.0, 70.0, 0.0), (0.0, 10.0, 180.0)])
def test_robot_never_sees_itself(device, rpy):
    """Looking down at its own head and legs, or back over its own trunk, a lone robot sees nothing.

    The same primitives handed to a second robot as its own are seen, so the test would catch a failure.
    """
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.0)], device)
    cam = CameraConfig(mount_rpy_deg=rpy, noise=NO_NOISE, supersample=2)
    nothing = [EnvGeometry(ground_height=None)]
    sensor = _sensor(model, state, trunks, rob, [0], nothing, cam, device)
    np.testing.assert_array_equal(sensor.render(state).numpy(), cam.max_range)
    # second camera on the same trunk, primitives owned by robot 0: robot 1 sees them
    other = DepthSensor.from_tables(
        robots=sensor.robot_table, static=nothing, cam_body=[trunks[0], trunks[0]], cam_env=[0, 0],
        body_q=state.body_q.numpy(), camera=cam, device=device,
    )  # fmt: skip
    seen = other.render(state).numpy()
    np.testing.assert_array_equal(seen[0], cam.max_range)
    assert seen[1].min() < 0.5


def test_robot_of_other_environment_is_never_seen(device):
    """Two robots at the same poses: same environment, robot 1 is seen; different environments, it is not."""
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.0), (1.5, 0.1, 2.0)], device)
    cam = CameraConfig(noise=NO_NOISE, supersample=4)
    nothing = EnvGeometry(ground_height=None)
    same = _sensor(model, state, trunks, rob, [0, 0], [nothing], cam, device).render(state).numpy()
    split = _sensor(model, state, trunks, rob, [0, 1], [nothing, nothing], cam, device).render(state).numpy()
    assert same[0].min() < 1.5
    np.testing.assert_array_equal(split, cam.max_range)


def test_static_from_model_matches_manual_static(device):
    boxes = [((3.0, 0.5, 0.5), (0.2, 1.0, 0.5)), ((4.0, -1.0, 0.3), (0.3, 0.3, 0.3))]
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.0)], device, static_boxes=boxes)
    static = static_from_model(model)
    assert len(static) == 1 and static[0].ground_height == 0.0 and len(static[0].box_pos) == 2
    manual = [EnvGeometry(ground_height=0.0, box_pos=[b[0] for b in boxes], box_quat=[[0, 0, 0, 1]] * 2,
                               box_half=[b[1] for b in boxes])]  # fmt: skip
    cam = CameraConfig(noise=NO_NOISE)
    a = _sensor(model, state, trunks, rob, [0], static, cam, device).render(state).numpy()
    b = _sensor(model, state, trunks, rob, [0], manual, cam, device).render(state).numpy()
    np.testing.assert_array_equal(a, b)
    assert (a < 4.0).mean() > 0.3


def test_scene_static_primitives_with_env_origin(device):
    """A scene's StaticPrimitives placed at each environment's origin, as SwarmWorld lays environments out."""
    from warpswarm.scenes import StaticPrimitives

    wall = StaticPrimitives(
        box_centers=np.array([[3.0, 0.0, 0.5]]), box_quats=np.array([[0.0, 0.0, 0.0, 1.0]]),
        box_half_extents=np.array([[0.1, 2.0, 0.5]]), cylinder_centers=np.zeros((0, 3)),
        cylinder_quats=np.zeros((0, 4)), cylinder_radii=np.zeros(0), cylinder_half_heights=np.zeros(0),
        mesh_vertices=np.array([[5.0, -1, 0], [5.0, 1, 0], [5.0, 0, 1]]), mesh_indices=np.array([0, 1, 2]),
    )  # fmt: skip
    origin = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.0), (30.0, 0.0, 0.0)], device)
    cam = CameraConfig(noise=NO_NOISE)
    depth = DepthSensor(model, trunks, np.array([0, 1]), rob, [wall, None], cam, device=device,
                        env_origin=origin).render(state).numpy()  # fmt: skip
    np.testing.assert_allclose(depth[0, 4:7, 4:12], 3.0 - 0.1 - 0.33, atol=TOL)  # the wall, 2.57 m ahead
    assert np.all(depth[1, :6] == cam.max_range) and np.all(depth[1, 8:] < 2.0)  # env 1: ground only
    shifted = DepthSensor(model, trunks, np.array([0, 1]), rob, [wall, wall], cam, device=device,
                          env_origin=origin).render(state).numpy()  # fmt: skip
    np.testing.assert_allclose(shifted[1], depth[0], atol=TOL)


def test_refit_after_motion_and_rebuild_agree(device):
    """Render at the build poses, move the robots, render again: refit, rebuild and the reference agree."""
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.0), (1.2, 0.3, 0.5), (2.0, -0.4, 3.0)], device)
    cam = CameraConfig(noise=NO_NOISE, supersample=2)
    ground = [EnvGeometry(ground_height=0.0)]
    refit = _sensor(model, state, trunks, rob, [0, 0, 0], ground, cam, device)
    rebuild = DepthSensor(model, trunks, np.zeros(3, int), rob, ground, cam, device=device, rebuild_every_frame=True)
    refit.render(state)
    q = state.joint_q.numpy()
    q[19:21], q[38:40] = [0.9, -0.2], [-1.0, 0.5]  # robot 1 ahead-right, robot 2 now behind robot 0
    state.joint_q.assign(q)
    newton.eval_fk(model, state.joint_q, state.joint_qd, state)
    a, b = refit.render(state).numpy(), rebuild.render(state).numpy()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a, refit.render_reference(state), atol=TOL, rtol=0.0)


def test_default_robot_bvh_rebuilds_on_cpu_refits_on_cuda(device):
    """The default keeps a CPU render's cost from growing as robots move away from the poses the tree was built at."""
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.0), (1.5, 0.0, 0.0)], device)
    ground = [EnvGeometry(ground_height=0.0)]
    sensor = _sensor(model, state, trunks, rob, [0, 0], ground, CameraConfig(noise=NO_NOISE), device)
    assert sensor.rebuild_every_frame is (device == "cpu")
    forced = DepthSensor(model, trunks, np.zeros(2, int), rob, ground, CameraConfig(noise=NO_NOISE), device=device,
                         rebuild_every_frame=False)
    assert forced.rebuild_every_frame is False


def test_threaded_cpu_render_matches_one_launch(device):
    """Slices of the robots cast from several threads give the single launch's images, noise and holes included."""
    poses = [(1.1 * (i % 4), 0.9 * (i // 4), 0.7 * i) for i in range(9)]
    model, state, trunks, rob = go2_swarm(poses, device, static_boxes=[((2.0, 4.0, 0.4), (3.0, 0.2, 0.4))])
    ground = [EnvGeometry(ground_height=0.0)]
    cam = CameraConfig(noise=DepthNoiseConfig(enabled=True, seed=3, hole_prob=0.05))
    one = DepthSensor(model, trunks, np.zeros(9, int), rob, ground, cam, device=device, cpu_threads=1)
    many = DepthSensor(model, trunks, np.zeros(9, int), rob, ground, cam, device=device, cpu_threads=3)
    if device == "cpu":
        assert len(many._slices) == 9 and one._slices == []
    for _ in range(2):  # the second frame draws other noise: the counter advances once per render either way
        np.testing.assert_array_equal(one.render(state).numpy(), many.render(state).numpy())
    with pytest.raises(ValueError, match="cpu_threads"):
        DepthSensor(model, trunks, np.zeros(9, int), rob, ground, cam, device=device, cpu_threads=0)


def golden_scene(device="cpu"):
    """The golden scene: 3 Go2 robots in two environments with boxes, a cylinder, a sphere and a mesh ramp.

    Environment 0 holds robots 0 and 1 and all static geometry; environment 1 holds robot 2 (at robot 1's
    place, facing robot 0 across the obstacles), a ground plane 0.05 m higher and a single box.

    Returns:
        (sensor, state) with camera 16x12, 2x2 supersampling, noise off.
    """
    model, state, trunks, rob = go2_swarm([(0.0, 0.0, 0.1), (4.2, -0.2, 2.9), (4.2, -0.2, 2.9)], device)
    ramp = np.array([[2.5, -1.5, 0.0], [4.0, -1.5, 0.0], [4.0, -0.5, 0.8], [2.5, -0.5, 0.8]])
    env0 = EnvGeometry(
        ground_height=0.0,
        box_pos=[[3.5, 1.2, 0.5], [5.0, 0.0, 0.6]],
        box_quat=[[0.0, 0.0, math.sin(0.2), math.cos(0.2)], [0, 0, 0, 1]],
        box_half=[[0.3, 0.6, 0.5], [0.1, 3.0, 0.6]],
        cylinder_pos=[[2.2, -0.3, 0.4]], cylinder_quat=[[0, 0, 0, 1]], cylinder_radius=[0.12],
        cylinder_half_height=[0.4],
        sphere_pos=[[1.0, -0.6, 0.15]], sphere_radius=[0.15],
        mesh_vertices=ramp, mesh_triangles=[[0, 1, 2], [0, 2, 3]],
    )  # fmt: skip
    env1 = EnvGeometry(
        origin=(0.0, 0.0, 0.05), ground_height=0.0, box_pos=[[3.0, 0.0, 0.5]], box_quat=[[0, 0, 0, 1]],
        box_half=[[0.2, 2.0, 0.5]],
    )  # fmt: skip
    cam = CameraConfig(noise=NO_NOISE, supersample=2)
    sensor = DepthSensor(model, trunks, np.array([0, 0, 1]), rob, [env0, env1], cam, device=device)
    return sensor, state


def render_golden(device="cpu") -> np.ndarray:
    """Depth images [3, 12, 16] float32 of :func:`golden_scene`: what ``golden_depth_two_envs.npy`` holds."""
    sensor, state = golden_scene(device)
    return sensor.render(state).numpy()


def test_golden_depth_image(device):
    golden = np.load(GOLDEN)
    depth = render_golden(device)
    assert golden.shape == depth.shape == (3, 12, 16)
    np.testing.assert_allclose(depth, golden, atol=TOL, rtol=0.0)
    sensor, state = golden_scene(device)
    np.testing.assert_allclose(golden, sensor.render_reference(state), atol=TOL, rtol=0.0)
    # the scene is not trivial: many distinct depths, and the views of environments 0 and 1 differ
    assert len(np.unique(np.round(golden[:2], 2))) > 30
    assert np.any(golden[:2] == 10.0, axis=(1, 2)).all() and np.all(golden[2] < 1.0)  # env 1's box up close
    assert not np.allclose(golden[1], golden[2])


def test_cpu_and_gpu_agree_on_go2_scene():
    if not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    cpu, gpu = render_golden("cpu"), render_golden("cuda:0")
    assert np.mean(np.abs(cpu - gpu) < TOL) > 0.995


def test_render_captures_in_cuda_graph():
    if not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    sensor, state = golden_scene("cuda:0")
    noisy = DepthSensor.from_tables(
        robots=sensor.robot_table, static=sensor.static, cam_body=sensor.cam_body_np, cam_env=sensor.cam_env_np,
        body_q=state.body_q.numpy(), camera=replace(sensor.camera, noise=DepthNoiseConfig(seed=1)), device="cuda:0",
    )  # fmt: skip
    eager = [noisy.render(state).numpy().copy() for _ in range(3)]
    noisy.reset_noise(0)
    with wp.ScopedCapture("cuda:0") as capture:
        noisy.render(state)
    noisy.reset_noise(0)
    for frame in eager:
        wp.capture_launch(capture.graph)
        np.testing.assert_array_equal(noisy.depth.numpy(), frame)


def test_primitive_table_reads_go2_collision_shapes():
    model, _, _, rob = go2_swarm([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)])
    table: PrimitiveTable = DepthSensor(
        model, np.array([0, 17]), np.zeros(2, int), rob, [EnvGeometry()], CameraConfig()
    ).robot_table
    # trunk box + head cylinder + head sphere + 4 legs x (hip, thigh, 3 calf cylinders, foot); sites excluded
    assert len(table) == 2 * 27
    assert np.array_equal(np.bincount(table.owner), [27, 27])


if __name__ == "__main__":
    if "--regen" in sys.argv:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        np.save(GOLDEN, render_golden("cpu").astype(np.float32))
        print(f"wrote {GOLDEN}")
