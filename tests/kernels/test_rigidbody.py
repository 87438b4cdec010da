# SPDX-License-Identifier: Apache-2.0
"""Single-rigid-body surrogate: gradient checks, residual pinning, and the ground-reaction-force model vs MuJoCo."""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

wp.config.verify_autograd_array_access = True

import warp.autograd  # noqa: E402
from warpswarm_kernels.legs import STANCE_POSE, leg_kernels  # noqa: E402
from warpswarm_kernels.pointmass import types_for  # noqa: E402
from warpswarm_kernels.rigidbody import rigid_body_kernels  # noqa: E402

pytestmark = pytest.mark.filterwarnings("error:Array .*corrupt gradient")

GO2_XML = Path(__file__).resolve().parents[2] / "warpswarm" / "assets" / "go2.xml"
# lumped Go2 figures, rounded (warpswarm.bridge.go2_rigid_body computes the exact ones)
MASS = 15.017
COM = (-0.0033, 0.0, -0.0174)
INERTIA = np.array([[0.173, 0.0, -0.0158], [0.0, 0.487, 0.0], [-0.0158, 0.0, 0.544]])


def _unit_quats(rng, shape, spread):
    q = np.zeros(shape + (4,))
    q[..., 3] = 1.0
    q += spread * rng.normal(size=q.shape)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _episode(rng, steps, n):
    stance = np.asarray(STANCE_POSE)
    return dict(
        pos=np.cumsum(rng.normal(scale=0.01, size=(steps + 1, n, 3)), axis=0) + [0.0, 0.0, 0.3],
        vel=rng.normal(scale=0.2, size=(steps + 1, n, 3)),
        quat=_unit_quats(rng, (steps + 1, n), 0.05),
        ang_vel=rng.normal(scale=0.3, size=(steps + 1, n, 3)),
        joint_target=stance + rng.normal(scale=0.1, size=(steps, n, 4, 3)),
        joint_q=stance + rng.normal(scale=0.05, size=(steps + 1, n, 4, 3)),
        joint_qd=rng.normal(scale=0.5, size=(steps + 1, n, 4, 3)),
        stance=(rng.uniform(size=(steps, n, 4)) > 0.4).astype(np.float64),
    )


class _Rollout:
    """Rigid-body rollout of len(pos) - 1 steps from the episode's state 0 (arrays kept for inspection)."""

    def __init__(self, scalar, device, ep, *, pin, decay=1.0, tape=None, joint_target=None):
        t = types_for(scalar)
        k = rigid_body_kernels(scalar)
        steps, n = ep["pos"].shape[0] - 1, ep["pos"].shape[1]

        def state(key, dtype):
            init = np.zeros_like(ep[key])
            init[0] = ep[key][0]
            return wp.array(init, dtype=dtype, device=device, requires_grad=True)

        self.pos, self.vel = state("pos", t.V3), state("vel", t.V3)
        self.quat, self.ang_vel = state("quat", t.Q), state("ang_vel", t.V3)
        target = ep["joint_target"] if joint_target is None else joint_target
        self.joint_target = wp.array(target, dtype=t.V3, device=device, requires_grad=True)
        ref = {key: wp.array(ep[key], dtype=t.Q if key == "quat" else t.V3, device=device)
               for key in ("pos", "vel", "quat", "ang_vel")}  # fmt: skip
        joint_q = wp.array(ep["joint_q"], dtype=t.V3, device=device)
        joint_qd = wp.array(ep["joint_qd"], dtype=t.V3, device=device)
        stance = wp.array(ep["stance"], dtype=scalar, device=device)
        self.torque = wp.zeros((steps, n, 4), dtype=t.V3, device=device, requires_grad=True)
        self.force = wp.zeros((steps, n, 4), dtype=t.V3, device=device)
        self.residual = [wp.zeros((steps, n), dtype=t.V3, device=device) for _ in range(4)]
        self.foot = wp.zeros((steps, n, 4), dtype=t.V3, device=device, requires_grad=True)
        scope = tape if tape is not None else wp.ScopedDevice(device)
        with scope:
            for s in range(steps):
                wp.launch(
                    k.step_rigid_body,
                    dim=n,
                    inputs=[self.pos[s], self.vel[s], self.quat[s], self.ang_vel[s], self.joint_target[s],
                            joint_q[s], joint_qd[s], stance[s], ref["pos"][s + 1], ref["vel"][s + 1],
                            ref["quat"][s + 1], ref["ang_vel"][s + 1], scalar(MASS), t.M33(INERTIA.ravel().tolist()),
                            t.M33(np.linalg.inv(INERTIA).ravel().tolist()), t.V3(*COM), t.V3(0.0, 0.0, -9.81),
                            scalar(40.0), scalar(1.0), scalar(1.0 / 60.0), scalar(decay), pin],
                    outputs=[self.pos[s + 1], self.vel[s + 1], self.quat[s + 1], self.ang_vel[s + 1], self.torque[s],
                             self.force[s], *[r[s] for r in self.residual]],
                    device=device,
                )  # fmt: skip
            wp.launch(k.compute_foot_positions, dim=(steps, n, 4),
                      inputs=[self.pos, self.quat, self.joint_target, joint_q, pin], outputs=[self.foot],
                      device=device)  # fmt: skip

    def outputs(self):
        return (self.pos, self.vel, self.quat, self.ang_vel, self.torque, self.foot)


def test_step_rigid_body_gradcheck():
    """One free step (decay off) against float64 finite differences, every differentiable input and output."""
    S = wp.float64
    t = types_for(S)
    k = rigid_body_kernels(S)
    rng = np.random.default_rng(0)
    n = 2
    ep = _episode(rng, 1, n)

    def arr(x, dtype, grad=False):
        return wp.array(x, dtype=dtype, device="cpu", requires_grad=grad)

    inputs = [
        arr(ep["pos"][0], t.V3, True), arr(ep["vel"][0], t.V3, True), arr(ep["quat"][0], t.Q, True),
        arr(ep["ang_vel"][0], t.V3, True), arr(ep["joint_target"][0], t.V3, True), arr(ep["joint_q"][0], t.V3),
        arr(ep["joint_qd"][0], t.V3), arr(ep["stance"][0], S), arr(ep["pos"][1], t.V3), arr(ep["vel"][1], t.V3),
        arr(ep["quat"][1], t.Q), arr(ep["ang_vel"][1], t.V3), S(MASS), t.M33(INERTIA.ravel().tolist()),
        t.M33(np.linalg.inv(INERTIA).ravel().tolist()), t.V3(*COM), t.V3(0.0, 0.0, -9.81), S(40.0), S(1.0),
        S(1.0 / 60.0), S(1.0), 0,
    ]  # fmt: skip
    outputs = [arr(np.zeros((n, 3)), t.V3, True), arr(np.zeros((n, 3)), t.V3, True), arr(np.zeros((n, 4)), t.Q, True),
               arr(np.zeros((n, 3)), t.V3, True), arr(np.zeros((n, 4, 3)), t.V3, True),
               arr(np.zeros((n, 4, 3)), t.V3, True)] + [arr(np.zeros((n, 3)), t.V3) for _ in range(4)]  # fmt: skip
    assert warp.autograd.gradcheck(
        k.step_rigid_body, dim=n, inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-7, rtol=1e-6,
        raise_exception=False, show_summary=False, device="cpu",
    )  # fmt: skip


def test_foot_positions_gradcheck():
    S = wp.float64
    t = types_for(S)
    k = rigid_body_kernels(S)
    ep = _episode(np.random.default_rng(1), 2, 2)
    inputs = [
        wp.array(ep["pos"], dtype=t.V3, device="cpu", requires_grad=True),
        wp.array(ep["quat"], dtype=t.Q, device="cpu", requires_grad=True),
        wp.array(ep["joint_target"], dtype=t.V3, device="cpu", requires_grad=True),
        wp.array(ep["joint_q"], dtype=t.V3, device="cpu"),
        0,
    ]
    outputs = [wp.zeros((2, 2, 4), dtype=t.V3, device="cpu", requires_grad=True)]
    assert warp.autograd.gradcheck(
        k.compute_foot_positions, dim=(2, 2, 4), inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-8, rtol=1e-6,
        raise_exception=False, show_summary=False, device="cpu",
    )  # fmt: skip


def test_rollout_gradient_matches_finite_differences():
    """60-step free rollout: directional derivatives of a random linear functional of states, torques and feet."""
    rng = np.random.default_rng(2)
    ep = _episode(rng, 60, 2)
    base = _Rollout(wp.float64, "cpu", ep, pin=0)
    weights = [rng.normal(size=a.numpy().shape) for a in base.outputs()]
    for w in weights[:4]:
        w[0] = 0.0  # state 0 is the (constant) initial state

    def functional(target):
        rollout = _Rollout(wp.float64, "cpu", ep, pin=0, joint_target=target)
        return float(sum((w * a.numpy()).sum() for w, a in zip(weights, rollout.outputs(), strict=True)))

    tape = wp.Tape()
    rollout = _Rollout(wp.float64, "cpu", ep, pin=0, tape=tape)
    tape.backward(grads={a: wp.array(w, dtype=a.dtype) for a, w in zip(rollout.outputs(), weights, strict=True)})
    grad = rollout.joint_target.grad.numpy()
    assert np.isfinite(rollout.pos.numpy()).all() and np.abs(grad).max() > 1e-3
    eps = 1e-6
    for _ in range(3):
        direction = rng.normal(size=grad.shape)
        target = ep["joint_target"]
        fd = (functional(target + eps * direction) - functional(target - eps * direction)) / (2 * eps)
        assert fd == pytest.approx((grad * direction).sum(), rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("scalar", [wp.float32, wp.float64])
def test_residual_pins_every_state(device, scalar):
    rng = np.random.default_rng(3)
    ep = _episode(rng, 50, 3)
    rollout = _Rollout(scalar, device, ep, pin=1, decay=0.4 ** (1 / 60))
    eps = np.finfo(np.float32 if scalar is wp.float32 else np.float64).eps
    for key, arr in (("pos", rollout.pos), ("vel", rollout.vel), ("quat", rollout.quat), ("ang_vel", rollout.ang_vel)):
        np.testing.assert_allclose(arr.numpy(), ep[key], rtol=0, atol=16 * eps, err_msg=key)
    assert all(np.abs(r.numpy()).max() > 1e-3 for r in rollout.residual)
    legs = leg_kernels(wp.float64)
    joint_q = wp.array(ep["joint_q"][1:].reshape(-1, 4, 3), dtype=wp.vec3d, device="cpu")
    local = wp.zeros(joint_q.shape, dtype=wp.vec3d, device="cpu")
    wp.launch(legs.evaluate_foot_positions, dim=joint_q.shape, inputs=[joint_q], outputs=[local], device="cpu")
    local = local.numpy().reshape(50, 3, 4, 3)
    x, w = ep["quat"][1:, :, None, :3], ep["quat"][1:, :, None, 3:]
    world = ep["pos"][1:, :, None] + local + 2 * w * np.cross(x, local) + 2 * np.cross(x, np.cross(x, local))
    np.testing.assert_allclose(rollout.foot.numpy(), world, rtol=0, atol=64 * eps)


def test_pinned_gradient_equals_free_gradient_on_own_trajectory():
    """The residual's custom adjoints (vec3 and quaternion): pinned to its own free run, gradients are the free ones."""
    rng = np.random.default_rng(4)
    ep = _episode(rng, 20, 2)
    ep["joint_q"][1:] = ep["joint_target"]  # the free run's kinematic feet are then the simulated ones
    seeds = None
    grads = []
    for pin in (0, 1):
        tape = wp.Tape()
        rollout = _Rollout(wp.float64, "cpu", ep, pin=pin, decay=0.95, tape=tape)
        if seeds is None:
            seeds = [rng.normal(size=a.numpy().shape) for a in rollout.outputs()]
        tape.backward(grads={a: wp.array(s, dtype=a.dtype) for a, s in zip(rollout.outputs(), seeds, strict=True)})
        grads.append(rollout.joint_target.grad.numpy())
        ep = dict(ep, pos=rollout.pos.numpy(), vel=rollout.vel.numpy(), quat=rollout.quat.numpy(),
                  ang_vel=rollout.ang_vel.numpy())  # fmt: skip
    np.testing.assert_allclose(grads[1], grads[0], rtol=1e-9, atol=1e-12)


def test_ground_reaction_forces_carry_the_robot_in_mujoco_stance():
    """At the settled MuJoCo stance, -J^-T tau of the four legs carries the weight (legs massless: within 15%)."""
    mujoco = pytest.importorskip("mujoco")
    spec = mujoco.MjSpec.from_file(str(GO2_XML))
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5.0, 5.0, 0.1])
    model = spec.compile()
    data = mujoco.MjData(model)
    stance = np.asarray(STANCE_POSE).reshape(-1)
    data.qpos[7:19] = stance
    data.ctrl[:] = stance
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    ep = dict(
        pos=np.tile(data.qpos[:3], (2, 1, 1)),
        vel=np.zeros((2, 1, 3)),
        quat=np.tile(np.r_[data.qpos[4:7], data.qpos[3]], (2, 1, 1)),
        ang_vel=np.zeros((2, 1, 3)),
        joint_target=np.tile(stance.reshape(4, 3), (1, 1, 1, 1)),
        joint_q=np.tile(data.qpos[7:19].reshape(4, 3), (2, 1, 1, 1)),
        joint_qd=np.tile(data.qvel[6:18].reshape(4, 3), (2, 1, 1, 1)),
        stance=np.ones((1, 1, 4)),
    )
    force = _Rollout(wp.float64, "cpu", ep, pin=1).force.numpy()[0, 0].sum(axis=0)
    weight = model.body_mass.sum() * 9.81
    assert force[2] == pytest.approx(weight, rel=0.15)
    assert abs(force[0]) < 0.1 * weight and abs(force[1]) < 1e-6 * weight
