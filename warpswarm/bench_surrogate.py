# SPDX-License-Identifier: Apache-2.0
"""Timing of the surrogate gradient engine: rollout + loss terms forward and backward, graphs vs plain launches.

For each surrogate (navigation point mass with proximity and navigation losses; locomotion rigid body with feet
and locomotion losses) over ``steps`` surrogate steps and ``n`` robots:

* ``launch``: a fresh tape recorded with one Python launch per kernel, then ``tape.backward()``;
* ``graph``: the forward and the backward as the two graphs the torch bridge replays, and the whole tape
  (forward, gradient seeding, backward) captured as one graph (``wp.ScopedCapture``; CUDA graphs on GPU, Warp's CPU
  graphs on CPU), as Warp's ``example_diffray`` does.

The lead wires :func:`run_surrogate_bench` into ``python -m warpswarm.bench surrogate``.
"""

from __future__ import annotations

import contextlib
import math
import statistics
import time

import numpy as np
import torch
import warp as wp
from warpswarm_kernels.legs import STANCE_POSE

from warpswarm.bridge import LocomotionSurrogate, NavigationSurrogate, go2_rigid_body, sample_point_mass_response


def _timed(fn, device: wp.Device, repeats: int) -> float:
    """Median wall time of ``fn`` over ``repeats`` runs, synchronised [ms]."""
    times = []
    for _ in range(repeats):
        wp.synchronize_device(device)
        start = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        times.append(1e3 * (time.perf_counter() - start))
    return statistics.median(times)


def _navigation(n: int, device: str, steps: int, robots_per_env: int, decimation: int, use_graph: bool, rng):
    control_steps = max(1, steps // decimation)
    nav = NavigationSurrogate(num_robots=n, robots_per_env=robots_per_env, num_control_steps=control_steps,
                              decimation=decimation, device=device, use_graph=use_graph)  # fmt: skip
    num_envs = n // robots_per_env
    side = 2.0 * math.sqrt(robots_per_env)  # about 4 m^2 per robot
    start = rng.uniform(-side / 2, side / 2, size=(n, 2))
    walk = np.cumsum(rng.normal(scale=0.02, size=(nav.num_steps + 1, n, 2)), axis=0)
    positions = np.concatenate([start[None] + walk, np.full((nav.num_steps + 1, n, 1), 0.3)], -1)
    delay, alpha = sample_point_mass_response(n, nav.dt, generator=torch.Generator().manual_seed(0))
    nav.set_episode(positions=torch.as_tensor(positions), initial_velocity=torch.zeros(n, 2),
                    command_history=torch.zeros(2, n, 2), delay=delay, alpha=alpha,
                    target_velocity=torch.ones(control_steps, n, 2))  # fmt: skip
    trees = [np.c_[rng.uniform(-side / 2, side / 2, size=(32, 2)), rng.uniform(0.1, 0.4, size=32)] for _ in
             range(num_envs)]  # fmt: skip
    h = side / 2
    walls = [[[0, h, 0, h, 0.1], [0, -h, 0, h, 0.1], [h, 0, 0, 0.1, h], [-h, 0, 0, 0.1, h]]] * num_envs
    nav.set_obstacles(cylinders=trees, boxes=walls)
    with torch.no_grad():
        nav._view(nav.cmd).copy_(torch.randn(control_steps, n, 3) * torch.tensor([1.0, 1.0, 0.0]))
        nav._view(nav.heading).copy_(torch.randn(control_steps, n, 3) * torch.tensor([1.0, 1.0, 0.0]))
    return nav, torch.tensor(list(nav.loss.weights().values()))


def _locomotion(n: int, device: str, steps: int, use_graph: bool, rng, body):
    loco = LocomotionSurrogate(num_robots=n, num_steps=steps, body=body, device=device, use_graph=use_graph)
    stance = np.asarray(STANCE_POSE).reshape(12)
    quat = np.zeros((steps + 1, n, 4))
    quat[..., 3] = 1.0
    quat += 0.02 * rng.normal(size=quat.shape)
    phase = (np.arange(steps)[:, None, None] // 12 + np.array([0, 1, 1, 0])) % 2
    loco.set_episode(
        base_pos=torch.as_tensor(np.cumsum(rng.normal(scale=0.01, size=(steps + 1, n, 3)), axis=0) + [0, 0, 0.3]),
        base_quat=torch.as_tensor(quat / np.linalg.norm(quat, axis=-1, keepdims=True)),
        base_vel=torch.as_tensor(rng.normal(scale=0.2, size=(steps + 1, n, 3))),
        base_ang_vel=torch.as_tensor(rng.normal(scale=0.3, size=(steps + 1, n, 3))),
        joint_q=torch.as_tensor(stance + rng.normal(scale=0.05, size=(steps + 1, n, 12))),
        joint_qd=torch.as_tensor(rng.normal(scale=0.5, size=(steps + 1, n, 12))),
        stance=torch.as_tensor(np.broadcast_to(phase, (steps, n, 4)).astype(np.float64)),
        foot_ref=torch.as_tensor(rng.normal(scale=0.2, size=(steps, n, 4, 3))),
        v_ref=torch.ones(steps, n, 2),
        yaw_ref=torch.zeros(steps, n),
        yaw_rate_ref=torch.zeros(steps, n),
    )
    with torch.no_grad():
        loco._view(loco.joint_target).copy_(torch.as_tensor(stance + rng.normal(scale=0.1, size=(steps, n, 12)))
                                            .reshape(steps, n, 4, 3))  # fmt: skip
    return loco, torch.tensor(list(loco.loss.weights().values()))


def _seeder(engine, weights: torch.Tensor):
    """Returns a function that writes the gradient of the weighted loss sum into the output grads (Warp only):
    the weights into terms.grad, zeros elsewhere."""
    seed = wp.array(weights.numpy(), dtype=engine.scalar, device=engine.device)

    def apply() -> None:
        for grad in engine._output_grads:
            grad.zero_()
        wp.copy(engine.terms.grad, seed)

    return apply


def _measure(engine, weights: torch.Tensor, repeats: int) -> dict[str, float]:
    device = engine.device
    seed = _seeder(engine, weights)
    out = {}
    with engine._stream_scope():
        # first call compiles and, for graphs, captures
        engine.run_forward()
        seed()
        engine.run_backward()
        out["forward_ms"] = _timed(engine.run_forward, device, repeats)
        out["backward_ms"] = _timed(lambda: (seed(), engine.run_backward()), device, repeats)
        if engine.use_graph:
            out["graph_total_ms"] = _timed(_whole_tape_graph(engine, seed), device, repeats)
        out["launches"] = len(engine.tape.launches)
    return out


def _whole_tape_graph(engine, seed):
    """Capture forward, seeding and backward of ``engine`` as one graph; returns its launcher."""
    stream = wp.Stream(engine.device) if engine.device.is_cuda else None
    scope = wp.ScopedStream(stream) if stream is not None else contextlib.nullcontext()
    with scope:
        engine._reset_tape()
        with wp.ScopedCapture(device=engine.device, force_module_load=False) as capture:
            engine._prepare()
            with engine.tape:
                engine._record()
            seed()
            engine._backward_eager()
    graph = capture.graph
    engine._keepalive = stream
    return lambda: wp.capture_launch(graph)


def run_surrogate_bench(
    n: int,
    device: str,
    steps: int = 80,
    *,
    repeats: int = 5,
    robots_per_env: int | None = None,
    decimation: int = 4,
) -> dict:
    """Forward and backward time of both surrogates and their losses for ``steps`` steps of ``n`` robots.

    Args:
        n: robots.
        device: "cpu" or "cuda:0".
        steps: surrogate steps per window (navigation: ``steps // decimation`` control steps).
        repeats: timed repetitions (the median is reported).
        robots_per_env: robots per navigation environment (default: 96 if it divides n, else gcd(n, 512)).
        decimation: navigation surrogate steps per control step.

    Returns:
        ``{"n", "device", "steps", "robots_per_env", "nav": {...}, "loco": {...}}`` where each surrogate has, per
        mode ``"launch"`` and ``"graph"``, ``forward_ms``, ``backward_ms`` (seeding included) and ``launches``
        (kernels on the tape), and for ``"graph"`` also ``graph_total_ms`` (forward + backward as one graph).
    """
    if robots_per_env is None:
        robots_per_env = 96 if n % 96 == 0 else math.gcd(n, 512)
    wp.init()
    body = go2_rigid_body()
    result = {"n": n, "device": device, "steps": steps, "robots_per_env": robots_per_env, "nav": {}, "loco": {}}
    for mode in ("launch", "graph"):
        rng = np.random.default_rng(0)
        nav, nav_weights = _navigation(n, device, steps, robots_per_env, decimation, mode == "graph", rng)
        result["nav"][mode] = _measure(nav, nav_weights, repeats)
        loco, loco_weights = _locomotion(n, device, steps, mode == "graph", rng, body)
        result["loco"][mode] = _measure(loco, loco_weights, repeats)
    return result


if __name__ == "__main__":
    import argparse
    import json

    parser = argparse.ArgumentParser(description="surrogate forward/backward timing", allow_abbrev=False)
    parser.add_argument("--n", type=int, default=96)
    parser.add_argument("--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(json.dumps(run_surrogate_bench(args.n, args.device, args.steps, repeats=args.repeats), indent=2))
