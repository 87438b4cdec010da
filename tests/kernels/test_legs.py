# SPDX-License-Identifier: Apache-2.0
"""Go2 leg kinematics against Newton's forward kinematics of go2.xml, and the Jacobian against finite differences."""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

wp.config.verify_autograd_array_access = True

import warp.autograd  # noqa: E402
from warpswarm_kernels.legs import FOOT_SPHERE_OFFSET, STANCE_POSE, leg_kernels  # noqa: E402

pytestmark = pytest.mark.filterwarnings("error:Array .*corrupt gradient")

GO2_XML = Path(__file__).resolve().parents[2] / "warpswarm" / "assets" / "go2.xml"
LEGS = ("FL", "FR", "RL", "RR")
# go2.xml joint ranges (hip, thigh front/rear, calf) [rad]
LOWER = {"F": (-1.0472, -1.5708, -2.7227), "R": (-1.0472, -0.5236, -2.7227)}
UPPER = {"F": (1.0472, 3.4907, -0.83776), "R": (1.0472, 4.5379, -0.83776)}


def _random_joints(rng, n):
    q = np.empty((n, 4, 3))
    for leg, name in enumerate(LEGS):
        q[:, leg] = rng.uniform(LOWER[name[0]], UPPER[name[0]], size=(n, 3))
    return q


def _quat_rotate(q, v):
    x, y, z, w = q
    u = np.array([x, y, z])
    return v + 2.0 * w * np.cross(u, v) + 2.0 * np.cross(u, np.cross(u, v))


def _feet(scalar, device, q):
    k = leg_kernels(scalar)
    V3 = wp.vec3 if scalar is wp.float32 else wp.vec3d
    joint_q = wp.array(q, dtype=V3, device=device)
    foot = wp.zeros(q.shape[:2], dtype=V3, device=device)
    wp.launch(k.evaluate_foot_positions, dim=q.shape[:2], inputs=[joint_q], outputs=[foot], device=device)
    return foot.numpy()


def test_foot_positions_match_newton_fk(monkeypatch):
    newton = pytest.importorskip("newton")
    # Newton's own kernels update arrays in place; verification is for this project's kernels
    monkeypatch.setattr(wp.config, "verify_autograd_array_access", False)
    builder = newton.ModelBuilder()
    builder.add_mjcf(str(GO2_XML))
    model = builder.finalize(device="cpu")
    state = model.state()
    labels = list(model.body_label)
    trunk = next(i for i, label in enumerate(labels) if label.endswith("trunk"))
    foot_bodies = [next(i for i, label in enumerate(labels) if label.endswith(f"{leg}_foot")) for leg in LEGS]
    rng = np.random.default_rng(0)
    q = _random_joints(rng, 16)
    expected = np.empty_like(q)
    joint_q = model.joint_q.numpy()
    for r in range(len(q)):
        joint_q[7:19] = q[r].reshape(-1)
        model.joint_q.assign(joint_q)
        newton.eval_fk(model, model.joint_q, model.joint_qd, state)
        body_q = state.body_q.numpy().astype(np.float64)
        base_pos, base_rot = body_q[trunk, :3], body_q[trunk, 3:]
        inverse = base_rot * np.array([-1.0, -1.0, -1.0, 1.0])
        for leg, b in enumerate(foot_bodies):
            sphere = body_q[b, :3] + _quat_rotate(body_q[b, 3:], np.asarray(FOOT_SPHERE_OFFSET))
            expected[r, leg] = _quat_rotate(inverse, sphere - base_pos)
    np.testing.assert_allclose(_feet(wp.float64, "cpu", q), expected, atol=1e-5, rtol=0)


def test_stance_pose_feet_under_the_hips():
    feet = _feet(wp.float64, "cpu", np.asarray(STANCE_POSE)[None])
    assert np.all(feet[0, :, 2] < -0.25)  # about 0.27 m below the trunk
    np.testing.assert_allclose(feet[0, 0], feet[0, 1] * np.array([1, -1, 1]), atol=1e-12)  # left/right mirror


def test_jacobian_matches_finite_differences():
    k = leg_kernels(wp.float64)
    rng = np.random.default_rng(1)
    q = _random_joints(rng, 8)
    joint_q = wp.array(q, dtype=wp.vec3d, device="cpu")
    jac = wp.zeros((8, 4), dtype=wp.mat33d, device="cpu")
    wp.launch(k.evaluate_leg_jacobians, dim=(8, 4), inputs=[joint_q], outputs=[jac], device="cpu")
    eps = 1e-6
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = eps
        fd = (_feet(wp.float64, "cpu", q + dq) - _feet(wp.float64, "cpu", q - dq)) / (2 * eps)
        np.testing.assert_allclose(jac.numpy()[..., :, j], fd, atol=1e-9)


def test_foot_position_autodiff_gradcheck():
    k = leg_kernels(wp.float64)
    q = _random_joints(np.random.default_rng(2), 2)
    inputs = [wp.array(q, dtype=wp.vec3d, device="cpu", requires_grad=True)]
    outputs = [wp.zeros((2, 4), dtype=wp.vec3d, device="cpu", requires_grad=True)]
    assert warp.autograd.gradcheck(
        k.evaluate_foot_positions, dim=(2, 4), inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-8, rtol=1e-6,
        raise_exception=False, show_summary=False, device="cpu",
    )  # fmt: skip


def test_leg_jacobian_autodiff_gradcheck():
    k = leg_kernels(wp.float64)
    q = _random_joints(np.random.default_rng(4), 1)
    inputs = [wp.array(q, dtype=wp.vec3d, device="cpu", requires_grad=True)]
    outputs = [wp.zeros((1, 4), dtype=wp.mat33d, device="cpu", requires_grad=True)]
    assert warp.autograd.gradcheck(
        k.evaluate_leg_jacobians, dim=(1, 4), inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-8, rtol=1e-6,
        raise_exception=False, show_summary=False, device="cpu",
    )  # fmt: skip


def test_float32_matches_float64(device):
    q = _random_joints(np.random.default_rng(3), 32)
    np.testing.assert_allclose(_feet(wp.float32, device, q), _feet(wp.float64, "cpu", q), atol=2e-6)
