# SPDX-License-Identifier: Apache-2.0
"""Point-mass surrogate: gradient checks, gradient decay, residual pinning, and a negative control."""

import numpy as np
import pytest
import warp as wp

wp.config.verify_autograd_array_access = True

import warp.autograd  # noqa: E402
from warpswarm_kernels.pointmass import gradient_functions, point_mass_kernels, types_for  # noqa: E402

pytestmark = pytest.mark.filterwarnings("error:Array .*corrupt gradient")


def _vec3(scalar):
    return types_for(scalar).V3


def _rollout(scalar, device, cmd, p_ref, *, v0, history, delay, alpha, decimation, dt, decay, pin, tape=None):
    """Roll the point mass over len(p_ref) - 1 steps; returns (p, v, residual, cmd) Warp arrays."""
    k_pm = point_mass_kernels(scalar)
    V3 = _vec3(scalar)
    steps, n = p_ref.shape[0] - 1, p_ref.shape[1]
    p_init = np.zeros_like(p_ref)
    p_init[0] = p_ref[0]
    p = wp.array(p_init, dtype=V3, device=device, requires_grad=True)
    v = wp.zeros((steps, n), dtype=V3, device=device, requires_grad=True)
    r = wp.zeros((steps, n), dtype=V3, device=device)
    cmd_wp = wp.array(cmd, dtype=V3, device=device, requires_grad=True)
    hist = wp.array(history, dtype=V3, device=device)
    delay_wp = wp.array(delay, dtype=wp.int32, device=device)
    alpha_wp = wp.array(alpha, dtype=scalar, device=device)
    v0_wp = wp.array(v0, dtype=V3, device=device)
    ref = wp.array(p_ref, dtype=V3, device=device)
    scope = tape if tape is not None else wp.ScopedDevice(device)
    with scope:
        for k in range(steps):
            wp.launch(
                k_pm.step_point_mass,
                dim=n,
                inputs=[p[k], v0_wp if k == 0 else v[k - 1], cmd_wp, hist, delay_wp, alpha_wp, ref[k + 1], k,
                        decimation, scalar(dt), scalar(decay), pin],
                outputs=[v[k], p[k + 1], r[k]],
                device=device,
            )  # fmt: skip
    return p, v, r, cmd_wp


def _problem(rng, steps=60, n=3, decimation=3, history=2):
    control_steps = steps // decimation
    return dict(
        cmd=rng.normal(size=(control_steps, n, 3)),
        p_ref=np.cumsum(rng.normal(scale=0.02, size=(steps + 1, n, 3)), axis=0),
        v0=rng.normal(size=(n, 3)),
        history=rng.normal(size=(history, n, 3)),
        delay=np.arange(n) % 3,
        alpha=rng.uniform(0.6, 0.9, size=n),
        decimation=decimation,
        dt=1.0 / 60.0,
    )


def test_step_point_mass_gradcheck():
    """Autodiff of one free step (every delay branch, decay off) against float64 finite differences."""
    S = wp.float64
    V3 = _vec3(S)
    k_pm = point_mass_kernels(S)
    rng = np.random.default_rng(1)
    n = 4
    inputs = [
        wp.array(rng.normal(size=(n, 3)), dtype=V3, device="cpu", requires_grad=True),
        wp.array(rng.normal(size=(n, 3)), dtype=V3, device="cpu", requires_grad=True),
        wp.array(rng.normal(size=(3, n, 3)), dtype=V3, device="cpu", requires_grad=True),
        wp.array(rng.normal(size=(2, n, 3)), dtype=V3, device="cpu", requires_grad=True),
        wp.array([0, 1, 2, 3], dtype=wp.int32, device="cpu"),
        wp.array(rng.uniform(0.2, 0.9, size=n), dtype=S, device="cpu", requires_grad=True),
        wp.array(rng.normal(size=(n, 3)), dtype=V3, device="cpu"),
        3,  # step: control index 3 // 2 - delay = 1, 0, -1, -2 (the last two read the history)
        2,
        S(0.05),
        S(1.0),
        0,
    ]
    outputs = [
        wp.zeros(n, dtype=V3, device="cpu", requires_grad=True),
        wp.zeros(n, dtype=V3, device="cpu", requires_grad=True),
        wp.zeros(n, dtype=V3, device="cpu"),
    ]
    assert warp.autograd.gradcheck(
        k_pm.step_point_mass, dim=n, inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-8, rtol=1e-6,
        raise_exception=False, show_summary=False, device="cpu",
    )  # fmt: skip


def test_rollout_gradient_matches_finite_differences():
    """60-step free rollout (delay, lag): directional derivatives of a random linear loss, float64."""
    rng = np.random.default_rng(2)
    prob = _problem(rng)
    w_p = rng.normal(size=prob["p_ref"].shape)
    w_p[0] = 0.0
    w_v = rng.normal(size=(prob["p_ref"].shape[0] - 1,) + prob["p_ref"].shape[1:])

    def loss(cmd):
        p, v, _, _ = _rollout(wp.float64, "cpu", cmd, prob["p_ref"], v0=prob["v0"], history=prob["history"],
                              delay=prob["delay"], alpha=prob["alpha"], decimation=prob["decimation"],
                              dt=prob["dt"], decay=1.0, pin=0)  # fmt: skip
        return float((w_p * p.numpy()).sum() + (w_v * v.numpy()).sum())

    tape = wp.Tape()
    p, v, _, cmd = _rollout(wp.float64, "cpu", prob["cmd"], prob["p_ref"], v0=prob["v0"], history=prob["history"],
                            delay=prob["delay"], alpha=prob["alpha"], decimation=prob["decimation"], dt=prob["dt"],
                            decay=1.0, pin=0, tape=tape)  # fmt: skip
    tape.backward(grads={p: wp.array(w_p, dtype=wp.vec3d), v: wp.array(w_v, dtype=wp.vec3d)})
    grad = cmd.grad.numpy()
    assert np.abs(grad).max() > 1e-3
    eps = 1e-6
    for _ in range(4):
        direction = rng.normal(size=prob["cmd"].shape)
        fd = (loss(prob["cmd"] + eps * direction) - loss(prob["cmd"] - eps * direction)) / (2 * eps)
        assert fd == pytest.approx((grad * direction).sum(), rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("scalar", [wp.float32, wp.float64])
@pytest.mark.parametrize("pin", [0, 1])
def test_gradient_decay_closed_form(device, scalar, pin):
    """scale_gradient's custom adjoint: dp[T]/du[k] = dt (1-a) sum_m (a s)^(m-k) s^(T-1-m), dp[T]/dp[0] = s^T."""
    rng = np.random.default_rng(3)
    steps, n, dt, a, s = 50, 2, 0.05, 0.7, 0.4**0.05
    p_ref = np.cumsum(rng.normal(scale=0.02, size=(steps + 1, n, 3)), axis=0)
    tape = wp.Tape()
    p, v, _, cmd = _rollout(scalar, device, rng.normal(size=(steps, n, 3)), p_ref, v0=np.zeros((n, 3)),
                            history=np.zeros((1, n, 3)), delay=np.zeros(n, dtype=np.int32), alpha=np.full(n, a),
                            decimation=1, dt=dt, decay=s, pin=pin, tape=tape)  # fmt: skip
    seed = np.zeros((steps + 1, n, 3))
    seed[steps, :, 0] = 1.0
    tape.backward(grads={p: wp.array(seed, dtype=_vec3(scalar), device=device)})
    expected = np.array(
        [dt * (1 - a) * sum((a * s) ** (m - k) * s ** (steps - 1 - m) for m in range(k, steps)) for k in range(steps)]
    )
    rtol = 1e-4 if scalar is wp.float32 else 1e-10
    np.testing.assert_allclose(cmd.grad.numpy()[:, 0, 0], expected, rtol=rtol)
    np.testing.assert_allclose(cmd.grad.numpy()[:, :, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(p.grad.numpy()[0, :, 0], s**steps, rtol=rtol)


@pytest.mark.parametrize("scalar", [wp.float32, wp.float64])
def test_residual_pins_to_simulation(device, scalar):
    """With pin=1 the surrogate equals the simulated positions at every step; r[k] = p_sim[k+1] - (p[k] + v[k] dt)."""
    rng = np.random.default_rng(4)
    prob = _problem(rng, steps=64, n=5, decimation=4)
    p, v, r, _ = _rollout(scalar, device, prob["cmd"], prob["p_ref"], v0=prob["v0"], history=prob["history"],
                          delay=prob["delay"], alpha=prob["alpha"], decimation=prob["decimation"], dt=prob["dt"],
                          decay=0.4 ** prob["dt"], pin=1)  # fmt: skip
    p_np, v_np, r_np = p.numpy(), v.numpy(), r.numpy()
    ref = prob["p_ref"].astype(p_np.dtype)
    eps = np.finfo(p_np.dtype).eps
    np.testing.assert_allclose(p_np, ref, rtol=0, atol=8 * eps * (1 + np.abs(ref).max()))
    np.testing.assert_allclose(r_np, ref[1:] - (p_np[:-1] + v_np * prob["dt"]), rtol=0, atol=1e3 * eps)
    assert np.abs(r_np).max() > 1e-2  # the reference is not the point mass's own motion


def test_pinned_gradient_equals_free_gradient_on_own_trajectory():
    """add_detached_residual's custom adjoint: pinned to its own free trajectory, the gradients are the free ones."""
    rng = np.random.default_rng(5)
    prob = _problem(rng, steps=30, n=2)
    common = dict(v0=prob["v0"], history=prob["history"], delay=prob["delay"], alpha=prob["alpha"],
                  decimation=prob["decimation"], dt=prob["dt"], decay=0.9)  # fmt: skip
    seed = rng.normal(size=prob["p_ref"].shape)
    grads, positions = [], []
    ref = prob["p_ref"]
    for pin in (0, 1):
        tape = wp.Tape()
        p, _, _, cmd = _rollout(wp.float64, "cpu", prob["cmd"], ref, pin=pin, tape=tape, **common)
        tape.backward(grads={p: wp.array(seed, dtype=wp.vec3d)})
        grads.append(cmd.grad.numpy())
        positions.append(p.numpy())
        ref = positions[0]  # the pinned run follows the free run's own trajectory
    np.testing.assert_allclose(positions[1], positions[0], atol=1e-14)
    np.testing.assert_allclose(grads[1], grads[0], rtol=1e-12, atol=1e-14)


# negative control: the same checker must reject a deliberately wrong adjoint


@wp.func
def _double(x: wp.float64):
    return x * wp.float64(2.0)


@wp.func_grad(_double)
def _adj_double_flipped(x: wp.float64, adj_ret: wp.float64):
    wp.adjoint[x] += wp.float64(-2.0) * adj_ret


@wp.func
def _double_ok(x: wp.float64):
    return x * wp.float64(2.0)


@wp.func_grad(_double_ok)
def _adj_double_ok(x: wp.float64, adj_ret: wp.float64):
    wp.adjoint[x] += wp.float64(2.0) * adj_ret


@wp.kernel
def _double_flipped_kernel(x: wp.array(dtype=wp.float64), y: wp.array(dtype=wp.float64)):
    i = wp.tid()
    y[i] = _double(x[i])


@wp.kernel
def _double_ok_kernel(x: wp.array(dtype=wp.float64), y: wp.array(dtype=wp.float64)):
    i = wp.tid()
    y[i] = _double_ok(x[i])


def test_negative_control_flipped_adjoint_fails():
    x = np.linspace(-1.0, 1.0, 5)
    results = {}
    for name, kernel in (("flipped", _double_flipped_kernel), ("ok", _double_ok_kernel)):
        inputs = [wp.array(x, dtype=wp.float64, device="cpu", requires_grad=True)]
        outputs = [wp.zeros(5, dtype=wp.float64, device="cpu", requires_grad=True)]
        results[name] = warp.autograd.gradcheck(
            kernel, dim=5, inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-8, rtol=1e-6,
            raise_exception=False, show_summary=False, device="cpu",
        )  # fmt: skip
    assert results == {"flipped": False, "ok": True}


def test_stop_gradient_has_zero_adjoint():
    g = gradient_functions(wp.float64)

    @wp.kernel
    def square_detached(x: wp.array(dtype=wp.float64), y: wp.array(dtype=wp.float64)):
        i = wp.tid()
        y[i] = x[i] * g.stop_gradient(x[i])

    x = wp.array([0.5, -2.0], dtype=wp.float64, device="cpu", requires_grad=True)
    y = wp.zeros(2, dtype=wp.float64, device="cpu", requires_grad=True)
    tape = wp.Tape()
    with tape:
        wp.launch(square_detached, dim=2, inputs=[x], outputs=[y], device="cpu")
    tape.backward(grads={y: wp.array([1.0, 1.0], dtype=wp.float64, device="cpu")})
    np.testing.assert_allclose(y.numpy(), [0.25, 4.0])
    np.testing.assert_allclose(x.grad.numpy(), [0.5, -2.0])  # d(x * c)/dx = c, not 2x
