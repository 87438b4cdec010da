# SPDX-License-Identifier: Apache-2.0
"""Depth-rendering benchmark: :class:`~warpswarm.sensor.DepthSensor` against Newton's ray-traced camera.

Both render the same planar depth, with the same rays, for the same robots standing in a scene (one
environment per ``scene.max_robots`` robots, each a Newton world): ours is the robot-BVH refit plus one
ray-casting launch, captured in a CUDA graph on CUDA devices; Newton's :class:`newton.sensors.SensorCamera`
frame is ``model.bvh_refit_shapes`` + the camera poses + ``SensorCamera.update`` (forward depth only), also
captured in a graph when Newton allows it. Wired into ``python -m warpswarm.bench depth``.

Newton's camera cannot hide a robot from its own camera, and the Go2 camera site (0.33, 0, 0.04) lies inside
the head cylinder (radius 0.05 at x = 0.285): from there Newton reads nothing but the inside of the head. Both
renderers are therefore timed with the camera moved to ``BENCH_MOUNT`` (7 cm forward, clear of the head and
with no part of the own robot in view), which gives them the same work and comparable images;
``agreement`` is the fraction of pixels on which the two agree within 1 cm.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import warp as wp
import warpswarm_kernels.raycast as rc

from warpswarm.camera import CameraConfig, DepthNoiseConfig
from warpswarm.sensor import DepthSensor, EnvGeometry
from warpswarm.world import STANCE_HEIGHT, STANCE_Q

GO2_MJCF = Path(__file__).resolve().parent / "assets" / "go2.xml"

AGREEMENT_TOL = 0.01  # [m]
BENCH_MOUNT = (0.40, 0.0, 0.04)  # [m] in the trunk frame, just in front of the head cylinder

_SWARMS: dict = {}  # the last built benchmark swarm, reused by calls with the same scene, n, seed and device


def synthetic_maze(rng: np.random.Generator, cells: int = 8, cell: float = 2.5) -> tuple[EnvGeometry, np.ndarray]:
    """A maze-like stand-in when no scene file is given: walls on a grid with random gaps, plus pillars.

    Args:
        rng: random generator.
        cells: cells per side.
        cell: cell size [m].

    Returns:
        (geometry, free cell centres [cells * cells, 2] [m]).
    """
    half = 0.5 * cells * cell
    pos, quat, ext = [], [], []
    for i in range(cells + 1):
        for j in range(cells):
            for horizontal in (True, False):
                border = i in (0, cells)
                if not border and rng.random() < 0.45:
                    continue
                a, b = -half + i * cell, -half + (j + 0.5) * cell
                pos.append([b, a, 0.5] if horizontal else [a, b, 0.5])
                ext.append([0.5 * cell, 0.05, 0.5] if horizontal else [0.05, 0.5 * cell, 0.5])
                quat.append([0.0, 0.0, 0.0, 1.0])
    pillars = rng.uniform(-half + 0.5, half - 0.5, (cells * 2, 2))
    centres = np.stack(np.meshgrid(np.arange(cells), np.arange(cells)), -1).reshape(-1, 2) * cell - half + cell / 2
    geometry = EnvGeometry(
        box_pos=pos, box_quat=quat, box_half=ext,
        cylinder_pos=np.c_[pillars, np.full(len(pillars), 0.6)],
        cylinder_quat=np.tile([0, 0, 0, 1.0], (len(pillars), 1)),
        cylinder_radius=rng.uniform(0.08, 0.25, len(pillars)), cylinder_half_height=np.full(len(pillars), 0.6),
    )  # fmt: skip
    return geometry, centres


def _scene_setup(scene_path: str, n: int, rng: np.random.Generator):
    """Per-environment geometry and robot spawns (x, y, yaw) for ``n`` robots."""
    if scene_path and scene_path != "synthetic":
        from warpswarm.scenes import load_scene

        scene = load_scene(scene_path)
        per_env = min(n, scene.max_robots)
        counts = [per_env] * (n // per_env) + ([n % per_env] if n % per_env else [])
        geometry = EnvGeometry.from_scene(scene.static_primitives())
        spawns = []
        for k in counts:
            episode = scene.sample_episode(k, rng)
            spawns.append(np.c_[episode.spawn_xy, episode.spawn_yaw])
        return scene.name, [geometry] * len(counts), spawns
    geometry, centres = synthetic_maze(rng)
    per_env = min(n, 4 * len(centres))
    counts = [per_env] * (n // per_env) + ([n % per_env] if n % per_env else [])
    spawns = []
    for k in counts:
        cell_of = rng.permutation(np.arange(k) % len(centres))
        xy = centres[cell_of] + rng.uniform(-0.6, 0.6, (k, 2))
        spawns.append(np.c_[xy, rng.uniform(-math.pi, math.pi, k)])
    return "synthetic_maze", [geometry] * len(counts), spawns


def build_swarm(geometry: list[EnvGeometry], spawns: list[np.ndarray], device: str):
    """Newton model: one world per environment with its robots (stance) and static shapes, a shared ground.

    Returns:
        (model, state after forward kinematics, trunk bodies [n], robot_env [n], robot_of_body [body_count]).
    """
    import newton

    robot = newton.ModelBuilder()
    robot.add_mjcf(str(GO2_MJCF))
    bodies_per_robot = robot.body_count
    builder = newton.ModelBuilder()
    robot_env = []
    for e, (geo, xyyaw) in enumerate(zip(geometry, spawns, strict=True)):
        builder.begin_world()
        for x, y, yaw in xyyaw:
            rot = wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), float(yaw))
            builder.add_builder(robot, xform=wp.transform(wp.vec3(float(x), float(y), STANCE_HEIGHT), rot))
            robot_env.append(e)
        for c, q, h in zip(geo.box_pos, geo.box_quat, geo.box_half, strict=True):
            builder.add_shape_box(-1, xform=wp.transform(wp.vec3(*c), wp.quat(*q)), hx=h[0], hy=h[1], hz=h[2])
        for c, q, r, hh in zip(geo.cylinder_pos, geo.cylinder_quat, geo.cylinder_radius, geo.cylinder_half_height,
                               strict=True):  # fmt: skip
            builder.add_shape_cylinder(-1, xform=wp.transform(wp.vec3(*c), wp.quat(*q)), radius=r, half_height=hh)
        if len(geo.mesh_triangles):
            mesh = newton.Mesh(geo.mesh_vertices.astype(np.float32), geo.mesh_triangles.reshape(-1))
            builder.add_shape_mesh(-1, mesh=mesh)
        builder.end_world()
    builder.add_ground_plane()
    n = len(robot_env)
    q = np.asarray(builder.joint_q, dtype=np.float64).reshape(n, -1)
    q[:, 7:] = STANCE_Q
    builder.joint_q = q.reshape(-1).tolist()
    model = builder.finalize(device=device)
    state = model.state()
    newton.eval_fk(model, state.joint_q, state.joint_qd, state)
    trunks = np.arange(n) * bodies_per_robot
    robot_of_body = np.repeat(np.arange(n), bodies_per_robot)
    return model, state, trunks, np.asarray(robot_env, dtype=np.int32), robot_of_body


def time_step(step, device: wp.Device, repeats: int, blocks: int = 5) -> dict:
    """Time ``step`` eagerly and, on CUDA, as replays of a captured CUDA graph.

    Each figure is the median over ``blocks`` of the mean over ``repeats`` calls, after warm-up, timed with
    CUDA events (host clock and a synchronize on the CPU).

    Returns:
        ``eager_us`` and ``graph_us`` [us per call]; ``graph_us`` is None on the CPU or when capture fails
        (then ``graph_error`` says why).
    """

    def measure(run) -> float:
        for _ in range(10):
            run()
        wp.synchronize_device(device)
        means = []
        for _ in range(blocks):
            if device.is_cuda:
                start, end = wp.Event(device, enable_timing=True), wp.Event(device, enable_timing=True)
                wp.record_event(start)
                for _ in range(repeats):
                    run()
                wp.record_event(end)
                wp.synchronize_device(device)
                means.append(1e3 * wp.get_event_elapsed_time(start, end) / repeats)
            else:
                t0 = time.perf_counter()
                for _ in range(repeats):
                    run()
                wp.synchronize_device(device)
                means.append(1e6 * (time.perf_counter() - t0) / repeats)
        return float(np.median(means))

    out = {"eager_us": measure(step), "graph_us": None}
    if device.is_cuda:
        try:
            with wp.ScopedCapture(device) as capture:
                step()
            graph = capture.graph
            out["graph_us"] = measure(lambda: wp.capture_launch(graph))
        except Exception as err:  # noqa: BLE001 - a renderer may do host work that cannot be captured
            out["graph_error"] = f"{type(err).__name__}: {err}"[:200]
    return out


def _newton_camera(model, state, trunks, robot_env, camera: CameraConfig):
    """Newton SensorCamera set up for the same rays and forward (planar) depth; returns (frame, image)."""
    from newton.sensors import SensorCamera

    device = model.device
    sensor = SensorCamera(model, load_textures=False)
    cfg = SensorCamera.RenderConfig(
        max_distance=camera.max_range, enable_shadows=False, enable_textures=False, enable_ambient_lighting=False,
        enable_particles=False,
    )  # fmt: skip
    # our camera frame (x forward, y left, z up) -> Newton's (x right, y up, looking along -z)
    dirs = camera.ray_directions()
    dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    rays = np.zeros((camera.height * camera.supersample, camera.width * camera.supersample, 1, 2, 3), np.float32)
    rays[:, :, 0, 1] = np.stack([-dirs[..., 1], dirs[..., 2], -dirs[..., 0]], -1)
    rays_wp = wp.array(rays, dtype=wp.vec3f, device=device)
    our_to_newton = wp.quat_from_matrix(wp.mat33(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0))
    mount = wp.transform(wp.vec3(*camera.mount_pos), wp.quat(*camera.mount_quat()) * our_to_newton)
    cam_body = wp.array(trunks, dtype=wp.int32, device=device)
    world_indices = wp.array(robot_env, dtype=wp.int32, device=device)
    poses = wp.empty(len(trunks), dtype=wp.transformf, device=device)
    image = sensor.allocate_image_depth_forward(len(trunks), camera.width, camera.height)

    def frame():
        model.bvh_refit_shapes(state)
        wp.launch(rc.compute_camera_transforms, dim=len(trunks), inputs=[state.body_q, cam_body, mount],
                  outputs=[poses], device=device)  # fmt: skip
        sensor.update(state, poses, rays_wp, forward_depth_image=image, world_indices=world_indices,
                      render_config=cfg, sync_deformables=False)  # fmt: skip

    return frame, image


def run_depth_bench(
    scene_path: str,
    n: int,
    device: str,
    *,
    supersample: int = 1,
    noise: bool = True,
    repeats: int = 200,
    compare_newton: bool = True,
    rebuild: bool | None = None,
    block_dim: int | None = None,
    seed: int = 0,
) -> dict:
    """Time :class:`DepthSensor` and Newton's camera on ``n`` robots in a scene, in the same call.

    Args:
        scene_path: scene file (``warpswarm.scenes.find_scene("maze")``), or "" / "synthetic" for
            :func:`synthetic_maze`.
        n: robots (split into environments of at most ``scene.max_robots``).
        device: Warp device.
        supersample: our rays per pixel along each axis (Newton is always timed at 1, its multisampling
            averages rather than keeping the nearest hit).
        noise: time our render with the noise model on (its cost is included).
        repeats: timed renders.
        compare_newton: also time Newton's camera.
        rebuild: rebuild the robot BVH every frame instead of refitting it (None: the sensor's default).
        block_dim: CUDA block size of our ray-casting launch (default the sensor's).
        seed: spawn and noise seed.

    Returns:
        ``device``, ``n``, ``our_us`` (per render), ``our_rays_per_s``, ``newton_us``, ``speedup`` and details:
        scene, environments, pixels, supersample, whether each side ran as a CUDA graph, build times, agreement.
    """
    dev = wp.get_device(device)
    t0 = time.perf_counter()
    key = (scene_path, int(n), seed, str(dev))
    if key not in _SWARMS:
        _SWARMS.clear()  # keep one model alive at a time
        scene_name, geometry, spawns = _scene_setup(scene_path, n, np.random.default_rng(seed))
        _SWARMS[key] = (scene_name, geometry, *build_swarm(geometry, spawns, device))
    scene_name, geometry, model, state, trunks, robot_env, robot_of_body = _SWARMS[key]
    model_s = time.perf_counter() - t0

    camera = CameraConfig(
        supersample=supersample, mount_pos=BENCH_MOUNT, noise=DepthNoiseConfig(enabled=noise, seed=seed)
    )
    t0 = time.perf_counter()
    sensor = DepthSensor(
        model, trunks, robot_env, robot_of_body, geometry, camera, device=device, rebuild_every_frame=rebuild,
        **({} if block_dim is None else {"block_dim": block_dim}),
    )
    sensor_s = time.perf_counter() - t0
    ours_t = time_step(lambda: sensor.render(state), dev, repeats)
    our_us = ours_t["graph_us"] if ours_t["graph_us"] is not None else ours_t["eager_us"]
    result = {
        "bench": "depth",
        "device": dev.name if dev.is_cuda else str(dev),
        "n": int(n),
        "scene": scene_name,
        "envs": len(geometry),
        "pixels": f"{camera.width}x{camera.height}",
        "supersample": supersample,
        "noise": noise,
        "robot_bvh": "rebuild" if sensor.rebuild_every_frame else "refit",
        "block_dim": sensor.block_dim,
        "our_us": round(our_us, 2),
        "our_rays_per_s": round(sensor.rays_per_render / (our_us * 1e-6), 1),
        "our_cuda_graph": ours_t["graph_us"] is not None,
        "our_eager_us": round(ours_t["eager_us"], 2),
        "model_build_s": round(model_s, 2),
        "sensor_build_s": round(sensor_s, 3),
        "newton_us": None,
        "speedup": None,
    }
    if compare_newton:
        newton_cam = replace_supersample(camera, 1)
        frame, image = _newton_camera(model, state, trunks, robot_env, newton_cam)
        newton_t = time_step(frame, dev, repeats)
        newton_graph = newton_t["graph_us"] is not None
        newton_us = newton_t["graph_us"] if newton_graph else newton_t["eager_us"]
        clean = replace_supersample(newton_cam, 1, noise_off=True)
        ours = DepthSensor(model, trunks, robot_env, robot_of_body, geometry, clean, device=device).render(state)
        frame()
        theirs = image.numpy()
        theirs = np.where((theirs > 0.0) & (theirs < camera.max_range), theirs, camera.max_range)
        theirs = np.clip(theirs, camera.min_range, camera.max_range)
        result.update(
            newton_us=round(newton_us, 2),
            newton_cuda_graph=newton_graph,
            newton_eager_us=round(newton_t["eager_us"], 2),
            newton_graph_error=newton_t.get("graph_error"),
            speedup=round(newton_us / our_us, 2),
            agreement=round(float(np.mean(np.abs(ours.numpy() - theirs) < AGREEMENT_TOL)), 4),
        )
    return result


def replace_supersample(camera: CameraConfig, supersample: int, noise_off: bool = False) -> CameraConfig:
    """``camera`` with another supersampling factor (and optionally no noise)."""
    from dataclasses import replace

    noise = replace(camera.noise, enabled=False) if noise_off else camera.noise
    return replace(camera, supersample=supersample, noise=noise)
