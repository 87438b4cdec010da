# SPDX-License-Identifier: Apache-2.0
"""Nearest-obstacle search against a numpy reference, and the differentiable clearance / approach speed."""

import numpy as np
import pytest
import warp as wp

wp.config.verify_autograd_array_access = True

import warp.autograd  # noqa: E402
from warpswarm_kernels.pointmass import types_for  # noqa: E402
from warpswarm_kernels.proximity import NO_OBSTACLE_DISTANCE, proximity_kernels  # noqa: E402

pytestmark = pytest.mark.filterwarnings("error:Array .*corrupt gradient")


def _box_sdf(p, box):
    cx, cy, yaw, hx, hy = box
    c, s = np.cos(yaw), np.sin(yaw)
    lx = c * (p[0] - cx) + s * (p[1] - cy)
    ly = -s * (p[0] - cx) + c * (p[1] - cy)
    qx, qy = abs(lx) - hx, abs(ly) - hy
    return np.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)


def _reference(p_query, p_others, cylinders, boxes, robots_per_env, robot_radius, with_kind=False):
    steps, n = p_query.shape[:2]
    out = np.full((steps, n), NO_OBSTACLE_DISTANCE)
    kind = np.zeros((steps, n), dtype=np.int32)
    for k in range(steps):
        for i in range(n):
            env = i // robots_per_env
            p = p_query[k, i]
            static = [np.hypot(*(p[:2] - c[:2])) - c[2] for c in cylinders[env]]
            static += [_box_sdf(p, b) for b in boxes[env]]
            others = range(env * robots_per_env, (env + 1) * robots_per_env)
            robots = [np.hypot(*(p[:2] - p_others[k, j, :2])) - robot_radius for j in others if j != i]
            if static or robots:
                out[k, i] = min(out[k, i], min(static + robots))
            kind[k, i] = int(bool(robots) and min(robots) < min(static, default=NO_OBSTACLE_DISTANCE))
    return (out, kind) if with_kind else out


def _scene(rng):
    cylinders = [rng.uniform([-2, -2, 0.1], [2, 2, 0.4], size=(3, 3)), np.zeros((0, 3))]
    boxes = [
        np.array([[1.5, 0.0, 0.3, 0.1, 1.0]]),
        np.array([[0.0, 0.0, 0.0, 0.5, 0.2], [-1.0, 1.0, 1.2, 0.3, 0.05]]),
    ]
    return cylinders, boxes


def _find(scalar, device, p_query, p_others, cylinders, boxes, robots_per_env, robot_radius, with_kind=False):
    k = proximity_kernels(scalar)
    t = types_for(scalar)
    dtype = np.float32 if scalar is wp.float32 else np.float64

    def csr(rows, width):
        offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int32)
        data = np.concatenate([np.asarray(r).reshape(-1, width) for r in rows]).astype(dtype)
        return (data if len(data) else np.zeros((1, width), dtype)), offsets

    cyl, cyl_off = csr(cylinders, 3)
    box, box_off = csr(boxes, 5)
    steps, n = p_query.shape[:2]
    distance = wp.zeros((steps, n), dtype=scalar, device=device)
    normal = wp.zeros((steps, n), dtype=t.V3, device=device)
    kind = wp.full((steps, n), -1, dtype=wp.int32, device=device)
    wp.launch(
        k.find_nearest_obstacle_kind if with_kind else k.find_nearest_obstacle,
        dim=(steps, n),
        inputs=[wp.array(p_query, dtype=t.V3, device=device), wp.array(p_others, dtype=t.V3, device=device),
                wp.array(cyl, dtype=t.V3, device=device), wp.array(cyl_off, dtype=wp.int32, device=device),
                wp.array(np.ascontiguousarray(box[:, :3]), dtype=t.V3, device=device),
                wp.array(np.ascontiguousarray(box[:, 3:]), dtype=t.V2, device=device),
                wp.array(box_off, dtype=wp.int32, device=device), robots_per_env, scalar(robot_radius)],
        outputs=[distance, normal] + ([kind] if with_kind else []),
        device=device,
    )  # fmt: skip
    if with_kind:
        return distance.numpy(), normal.numpy(), kind.numpy()
    return distance.numpy(), normal.numpy()


@pytest.mark.parametrize("scalar", [wp.float32, wp.float64])
def test_nearest_distance_matches_reference(device, scalar):
    rng = np.random.default_rng(0)
    cylinders, boxes = _scene(rng)
    steps, rpe = 3, 4
    p_query = rng.uniform(-2.5, 2.5, size=(steps, 2 * rpe, 3))
    p_others = p_query + rng.normal(scale=0.05, size=p_query.shape)
    d, n = _find(scalar, device, p_query, p_others, cylinders, boxes, rpe, 0.3)
    expected = _reference(p_query, p_others, cylinders, boxes, rpe, 0.3)
    np.testing.assert_allclose(d, expected, atol=1e-5 if scalar is wp.float32 else 1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(n[..., 2], 0.0)


@pytest.mark.parametrize("scalar", [wp.float32, wp.float64])
def test_kind_labels_the_nearest_obstacle(device, scalar):
    """find_nearest_obstacle_kind: the same distance and normal as find_nearest_obstacle, plus 1 exactly where the
    nearest surface is another robot's disc (0 for static geometry and for an environment with nothing)."""
    rng = np.random.default_rng(5)
    cylinders, boxes = _scene(rng)
    steps, rpe = 3, 4
    p_query = rng.uniform(-2.5, 2.5, size=(steps, 2 * rpe, 3))
    p_others = p_query + rng.normal(scale=0.05, size=p_query.shape)
    d0, n0 = _find(scalar, device, p_query, p_others, cylinders, boxes, rpe, 0.3)
    d, n, kind = _find(scalar, device, p_query, p_others, cylinders, boxes, rpe, 0.3, with_kind=True)
    np.testing.assert_array_equal(d, d0)
    np.testing.assert_array_equal(n, n0)
    _, expected = _reference(p_query, p_others, cylinders, boxes, rpe, 0.3, with_kind=True)
    np.testing.assert_array_equal(kind, expected)
    assert 0 < kind.sum() < kind.size  # the case has both kinds
    # one robot alone in its environment with no geometry: nothing near, labelled static
    _, _, kind = _find(scalar, device, p_query[:, :1], p_query[:, :1], [np.zeros((0, 3))], [np.zeros((0, 5))], 1,
                       0.3, with_kind=True)  # fmt: skip
    np.testing.assert_array_equal(kind, 0)


def test_normal_is_the_distance_gradient():
    """n* = grad d* (central differences of the forward-only search), outside and inside, boxes and discs."""
    rng = np.random.default_rng(1)
    cylinders, boxes = _scene(rng)
    p = rng.uniform(-2.5, 2.5, size=(1, 16, 3))
    others = np.zeros_like(p)
    others[:] = rng.uniform(-2.5, 2.5, size=(1, 1, 3))  # every robot sees the others at one spot (and itself)
    _, normal = _find(wp.float64, "cpu", p, others, cylinders, boxes, 8, 0.3)
    eps = 1e-6
    for axis in range(2):
        dp = np.zeros(3)
        dp[axis] = eps
        d_plus, _ = _find(wp.float64, "cpu", p + dp, others, cylinders, boxes, 8, 0.3)
        d_minus, _ = _find(wp.float64, "cpu", p - dp, others, cylinders, boxes, 8, 0.3)
        np.testing.assert_allclose((d_plus - d_minus) / (2 * eps), normal[..., axis], atol=1e-6)


def test_environments_are_separate_and_self_is_skipped():
    p = np.array([[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [3.0, 0.0, 0.0]]])
    d, _ = _find(wp.float64, "cpu", p, p, [np.zeros((0, 3))] * 2, [np.zeros((0, 5))] * 2, 2, 0.3)
    np.testing.assert_allclose(d[0], [0.2, 0.2, 2.7, 2.7])
    d, _ = _find(wp.float64, "cpu", p, p, [np.zeros((0, 3))] * 4, [np.zeros((0, 5))] * 4, 1, 0.3)
    np.testing.assert_allclose(d[0], NO_OBSTACLE_DISTANCE)


def test_evaluate_proximity_gradcheck():
    S = wp.float64
    t = types_for(S)
    k = proximity_kernels(S)
    rng = np.random.default_rng(2)
    steps, n, dt = 2, 3, 0.1
    normal = rng.normal(size=(steps, n, 3))
    normal[..., 2] = 0.0
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    v = rng.normal(size=(steps, n, 3))
    v -= 0.5 * np.sign(np.sum(v * normal, axis=-1, keepdims=True)) * normal  # keep -v.n* away from the kink
    p = np.concatenate([rng.normal(size=(1, n, 3)), np.zeros((steps, n, 3))])
    for s in range(steps):
        p[s + 1] = p[s] + dt * v[s]
    distance = rng.uniform(0.1, 1.0, size=(steps, n))
    inputs = [
        wp.array(p, dtype=t.V3, device="cpu", requires_grad=True),
        wp.array(p[1:], dtype=t.V3, device="cpu"),
        wp.array(distance, dtype=S, device="cpu"),
        wp.array(normal, dtype=t.V3, device="cpu"),
        S(dt),
        S(0.3),
    ]
    outputs = [
        wp.zeros((steps, n), dtype=S, device="cpu", requires_grad=True),
        wp.zeros((steps, n), dtype=S, device="cpu", requires_grad=True),
    ]
    assert warp.autograd.gradcheck(
        k.evaluate_proximity, dim=(steps, n), inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-8, rtol=1e-6,
        raise_exception=False, show_summary=False, device="cpu",
    )  # fmt: skip
    wp.launch(k.evaluate_proximity, dim=(steps, n), inputs=inputs, outputs=outputs, device="cpu")
    np.testing.assert_allclose(outputs[0].numpy(), distance - 0.3, atol=1e-14)  # forward: p == p_query
    np.testing.assert_allclose(outputs[1].numpy(), np.maximum(0.0, -np.sum(v * normal, axis=-1)), atol=1e-12)
