# SPDX-License-Identifier: Apache-2.0
"""Navigation and locomotion loss kernels against numpy references and finite differences; the loss registry."""

import numpy as np
import pytest
import torch
import warp as wp

wp.config.verify_autograd_array_access = True

import warp.autograd  # noqa: E402
from warpswarm_kernels.legs import STANCE_POSE  # noqa: E402
from warpswarm_kernels.losses_loco import LOCO_LOSS_TERMS, loco_loss_kernels  # noqa: E402
from warpswarm_kernels.losses_nav import NAV_LOSS_TERMS, nav_loss_kernels  # noqa: E402
from warpswarm_kernels.pointmass import types_for  # noqa: E402

from warpswarm.losses import (  # noqa: E402
    LocoLossConfig,
    LossRegistry,
    NavLossConfig,
    locomotion_loss_registry,
    navigation_loss_registry,
)

pytestmark = pytest.mark.filterwarnings("error:Array .*corrupt gradient")
S = wp.float64
T64 = types_for(S)


def _gradcheck(kernel, dim, inputs, outputs, **kwargs):
    return warp.autograd.gradcheck(kernel, dim=dim, inputs=inputs, outputs=outputs, eps=1e-6, atol=1e-8, rtol=1e-6,
                                   raise_exception=False, show_summary=False, device="cpu", **kwargs)  # fmt: skip


def _arr(x, dtype, grad=False):
    return wp.array(x, dtype=dtype, device="cpu", requires_grad=grad)


def _mask(names, order):
    return _arr(np.array([int(name in names) for name in order], dtype=np.int32), wp.int32)


def _soft_cos(a, b, eps):
    return (a * b).sum(-1) / (np.sqrt((a * a).sum(-1) + eps**2) * np.sqrt((b * b).sum(-1) + eps**2))


# -- navigation ------------------------------------------------------------------------------------------------


def _command_case(rng, tc=4, n=3):
    return dict(cmd=rng.normal(size=(tc, n, 3)), hist=rng.normal(size=(2, n, 3)), heading=rng.normal(size=(tc, n, 3)),
                tgt=rng.normal(size=(tc, n, 3)), dtc=0.25, time_eps=0.01, cos_eps=1e-3)  # fmt: skip


def _command_inputs(c, enabled):
    tc, n = c["cmd"].shape[:2]
    return [_arr(c["cmd"], T64.V3, True), _arr(c["hist"], T64.V3), _arr(c["heading"], T64.V3, True),
            _arr(c["tgt"], T64.V3), S(c["dtc"]), S(c["time_eps"]), S(c["cos_eps"]), _mask(enabled, NAV_LOSS_TERMS),
            S(1.0 / (tc * n))]  # fmt: skip


def test_command_losses_match_reference():
    c = _command_case(np.random.default_rng(0))
    terms = _arr(np.zeros(8), S, True)
    k = nav_loss_kernels(S)
    wp.launch(k.accumulate_command_losses, dim=c["cmd"].shape[:2], inputs=_command_inputs(c, NAV_LOSS_TERMS),
              outputs=[terms], device="cpu")  # fmt: skip
    vp, f, tgt = c["cmd"], c["heading"], c["tgt"]
    prev = np.concatenate([c["hist"][-1:], vp[:-1]])
    expected = dict(
        velocity=((tgt - vp) ** 2).sum(-1).mean(),
        speed=(vp**2).sum(-1).mean(),
        acceleration=(((vp - prev) / c["dtc"]) ** 2).sum(-1).mean(),
        direction=(1 - _soft_cos(f, vp, c["cos_eps"])).mean(),
        target_direction=(1 - _soft_cos(f, tgt, c["cos_eps"])).mean(),
        time=(-np.log(np.linalg.norm(vp, axis=-1) + c["time_eps"])).mean(),
        obstacle=0.0,
        collision=0.0,
    )
    np.testing.assert_allclose(terms.numpy(), [expected[name] for name in NAV_LOSS_TERMS], rtol=1e-12, atol=1e-14)


def test_command_losses_gradcheck():
    c = _command_case(np.random.default_rng(1), tc=3, n=2)
    k = nav_loss_kernels(S)
    assert _gradcheck(k.accumulate_command_losses, c["cmd"].shape[:2], _command_inputs(c, NAV_LOSS_TERMS),
                      [_arr(np.zeros(8), S, True)])  # fmt: skip


def _proximity_case(rng, steps=5, n=3):
    return dict(d=rng.uniform(-0.2, 1.5, size=(steps, n)), v_obs=rng.uniform(0.0, 1.0, size=(steps, n)))


def test_proximity_losses_match_reference():
    c = _proximity_case(np.random.default_rng(2))
    k = nav_loss_kernels(S)
    terms = _arr(np.zeros(8), S, True)
    wp.launch(k.accumulate_proximity_losses, dim=c["d"].shape,
              inputs=[_arr(c["d"], S), _arr(c["v_obs"], S), S(1.0), S(32.0), _mask(NAV_LOSS_TERMS, NAV_LOSS_TERMS),
                      S(1.0 / c["d"].size)],
              outputs=[terms], device="cpu")  # fmt: skip
    obstacle = (c["v_obs"] * np.maximum(1.0 - c["d"], 0.0) ** 2).mean()
    collision = (c["v_obs"] * np.log1p(np.exp(-32.0 * c["d"]))).mean()
    out = dict(zip(NAV_LOSS_TERMS, terms.numpy(), strict=True))
    assert out["obstacle"] == pytest.approx(obstacle, rel=1e-12)
    assert out["collision"] == pytest.approx(collision, rel=1e-12)


def test_obstacle_loss_gradcheck():
    c = _proximity_case(np.random.default_rng(3))
    c["d"] = np.where(np.abs(1.0 - c["d"]) < 0.05, 0.5, c["d"])  # away from the relu kink
    k = nav_loss_kernels(S)
    inputs = [_arr(c["d"], S, True), _arr(c["v_obs"], S, True), S(1.0), S(32.0), _mask({"obstacle"}, NAV_LOSS_TERMS),
              S(1.0 / c["d"].size)]  # fmt: skip
    assert _gradcheck(k.accumulate_proximity_losses, c["d"].shape, inputs, [_arr(np.zeros(8), S, True)])


def _by_kind_inputs(c, kind, enabled, margin=1.0, robot_margin=0.5, robot_scale=0.25, grad=False):
    return [_arr(c["d"], S, grad), _arr(c["v_obs"], S, grad), _arr(kind, wp.int32), S(margin), S(robot_margin),
            S(robot_scale), S(32.0), _mask(enabled, NAV_LOSS_TERMS), S(1.0 / c["d"].size)]  # fmt: skip


def test_proximity_losses_by_kind_match_reference():
    """Steps whose nearest obstacle is a robot use the robot margin and scale in the obstacle term only; with the
    robot margin equal to the margin and scale 1 the kernel equals accumulate_proximity_losses."""
    rng = np.random.default_rng(6)
    c = _proximity_case(rng, steps=6, n=4)
    kind = rng.integers(0, 2, size=c["d"].shape).astype(np.int32)
    assert 0 < kind.sum() < kind.size
    k = nav_loss_kernels(S)
    terms = _arr(np.zeros(8), S)
    wp.launch(k.accumulate_proximity_losses_by_kind, dim=c["d"].shape, inputs=_by_kind_inputs(c, kind, NAV_LOSS_TERMS),
              outputs=[terms], device="cpu")  # fmt: skip
    margin = np.where(kind == 1, 0.5, 1.0)
    weight = np.where(kind == 1, 0.25, 1.0)
    obstacle = (weight * c["v_obs"] * np.maximum(margin - c["d"], 0.0) ** 2).mean()
    collision = (c["v_obs"] * np.log1p(np.exp(-32.0 * c["d"]))).mean()
    out = dict(zip(NAV_LOSS_TERMS, terms.numpy(), strict=True))
    assert out["obstacle"] == pytest.approx(obstacle, rel=1e-12)
    assert out["collision"] == pytest.approx(collision, rel=1e-12)

    same = _arr(np.zeros(8), S)
    wp.launch(k.accumulate_proximity_losses_by_kind, dim=c["d"].shape,
              inputs=_by_kind_inputs(c, kind, NAV_LOSS_TERMS, robot_margin=1.0, robot_scale=1.0),
              outputs=[same], device="cpu")  # fmt: skip
    plain = _arr(np.zeros(8), S)
    wp.launch(k.accumulate_proximity_losses, dim=c["d"].shape,
              inputs=[_arr(c["d"], S), _arr(c["v_obs"], S), S(1.0), S(32.0), _mask(NAV_LOSS_TERMS, NAV_LOSS_TERMS),
                      S(1.0 / c["d"].size)],
              outputs=[plain], device="cpu")  # fmt: skip
    np.testing.assert_allclose(same.numpy(), plain.numpy(), rtol=1e-14, atol=0.0)


def test_obstacle_loss_by_kind_gradcheck():
    rng = np.random.default_rng(7)
    c = _proximity_case(rng)
    kind = rng.integers(0, 2, size=c["d"].shape).astype(np.int32)
    margin = np.where(kind == 1, 0.5, 1.0)
    c["d"] = np.where(np.abs(margin - c["d"]) < 0.05, 0.2, c["d"])  # away from both relu kinks
    k = nav_loss_kernels(S)
    inputs = _by_kind_inputs(c, kind, {"obstacle"}, grad=True)
    assert _gradcheck(k.accumulate_proximity_losses_by_kind, c["d"].shape, inputs, [_arr(np.zeros(8), S, True)])


def test_collision_loss_detaches_the_approach_speed():
    c = _proximity_case(np.random.default_rng(4))
    k = nav_loss_kernels(S)
    inputs = [_arr(c["d"], S, True), _arr(c["v_obs"], S, True), S(1.0), S(32.0), _mask({"collision"}, NAV_LOSS_TERMS),
              S(1.0 / c["d"].size)]  # fmt: skip
    terms = _arr(np.zeros(8), S, True)
    assert _gradcheck(k.accumulate_proximity_losses, c["d"].shape, inputs, [terms], input_output_mask=[("d", "terms")])
    tape = wp.Tape()
    with tape:
        wp.launch(k.accumulate_proximity_losses, dim=c["d"].shape, inputs=inputs, outputs=[terms], device="cpu")
    tape.backward(grads={terms: _arr(np.ones(8), S)})
    assert np.abs(inputs[0].grad.numpy()).max() > 1e-3
    np.testing.assert_array_equal(inputs[1].grad.numpy(), 0.0)


def test_moving_average_velocity_loss():
    rng = np.random.default_rng(5)
    steps, n, dec, window, dt = 12, 2, 3, 5, 0.1
    p = np.cumsum(rng.normal(scale=0.1, size=(steps + 1, n, 3)), axis=0)
    tgt = rng.normal(scale=0.5, size=(steps // dec, n, 3))
    k = nav_loss_kernels(S)
    inputs = [_arr(p, T64.V3, True), _arr(tgt, T64.V3), dec, window, S(dt), _mask({"velocity"}, NAV_LOSS_TERMS),
              S(1.0 / (steps * n))]  # fmt: skip
    terms = _arr(np.zeros(8), S, True)
    wp.launch(k.accumulate_moving_average_velocity_loss, dim=(steps, n), inputs=inputs, outputs=[terms], device="cpu")
    expected = 0.0
    for s in range(steps):
        first = max(s + 1 - window, 0)
        e = (p[s + 1] - p[first]) / ((s + 1 - first) * dt) - tgt[s // dec]
        expected += np.where(np.abs(e) < 1, 0.5 * e**2, np.abs(e) - 0.5).sum()
    assert terms.numpy()[0] == pytest.approx(expected / (steps * n), rel=1e-12)
    assert _gradcheck(k.accumulate_moving_average_velocity_loss, (steps, n), inputs, [_arr(np.zeros(8), S, True)])


# -- locomotion ------------------------------------------------------------------------------------------------


def _quat_rotate(q, v):
    x, w = q[..., :3], q[..., 3:]
    return v + 2 * w * np.cross(x, v) + 2 * np.cross(x, np.cross(x, v))


def _quat_mul(a, b):
    ax, aw, bx, bw = a[..., :3], a[..., 3:], b[..., :3], b[..., 3:]
    return np.concatenate([aw * bx + bw * ax + np.cross(ax, bx), aw * bw - (ax * bx).sum(-1, keepdims=True)], -1)


def _rotvec(q):
    q = np.where(q[..., 3:] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    return q[..., :3] * 2 * np.arctan2(s, q[..., 3:]) / s


def _loco_case(rng, steps=3, n=2):
    def quats(shape):
        q = np.zeros(shape + (4,))
        q[..., 3] = 1
        q += 0.1 * rng.normal(size=q.shape)
        return q / np.linalg.norm(q, axis=-1, keepdims=True)

    return dict(
        pos=rng.normal(scale=0.1, size=(steps + 1, n, 3)) + [0, 0, 0.3], vel=rng.normal(size=(steps + 1, n, 3)),
        quat=quats((steps + 1, n)), ang_vel=rng.normal(size=(steps + 1, n, 3)), sim_quat=quats((steps + 1, n)),
        target=np.asarray(STANCE_POSE) + 0.1 * rng.normal(size=(steps, n, 4, 3)),
        torque=rng.normal(scale=3, size=(steps, n, 4, 3)),
        foot=rng.normal(scale=0.2, size=(steps, n, 4, 3)) + [0, 0, 0.02],
        stance=(rng.uniform(size=(steps, n, 4)) > 0.5).astype(float), swing=rng.uniform(size=(steps, n, 4)),
        foot_ref=rng.normal(scale=0.2, size=(steps, n, 4, 3)), v_ref=rng.normal(size=(steps, n, 3)),
        yaw_ref=rng.uniform(-3, 3, size=(steps, n)), yaw_rate_ref=rng.normal(size=(steps, n)), h_ref=0.273,
    )  # fmt: skip


def _loco_inputs(c, enabled):
    steps, n = c["v_ref"].shape[:2]
    return [_arr(c["pos"], T64.V3, True), _arr(c["vel"], T64.V3, True), _arr(c["quat"], T64.Q, True),
            _arr(c["ang_vel"], T64.V3, True), _arr(c["sim_quat"], T64.Q), _arr(c["target"], T64.V3, True),
            _arr(np.asarray(STANCE_POSE), T64.V3), _arr(c["torque"], T64.V3, True), _arr(c["foot"], T64.V3, True),
            _arr(c["stance"], S), _arr(c["swing"], S), _arr(c["foot_ref"], T64.V3), _arr(c["v_ref"], T64.V3),
            _arr(c["yaw_ref"], S), _arr(c["yaw_rate_ref"], S), S(c["h_ref"]), _mask(enabled, LOCO_LOSS_TERMS),
            S(1.0 / (steps * n))]  # fmt: skip


def test_locomotion_losses_match_reference():
    c = _loco_case(np.random.default_rng(6))
    steps, n = c["yaw_ref"].shape
    k = loco_loss_kernels(S)
    terms = _arr(np.zeros(8), S, True)
    wp.launch(k.accumulate_locomotion_losses, dim=(steps, n), inputs=_loco_inputs(c, LOCO_LOSS_TERMS),
              outputs=[terms], device="cpu")  # fmt: skip
    q, p = c["quat"][1:], c["pos"][1:]
    half = c["yaw_ref"] / 2
    q_ref = np.stack([np.zeros_like(half), np.zeros_like(half), np.sin(half), np.cos(half)], -1)
    inv_sim = c["sim_quat"][1:] * [-1, -1, -1, 1]
    w_ref = _rotvec(_quat_mul(inv_sim, q_ref))
    w_ref[..., 2] = c["yaw_rate_ref"]
    up = _quat_rotate(q, np.array([0.0, 0, 1]))
    h_num = (c["stance"] * ((p[:, :, None] - c["foot"]) * up[:, :, None]).sum(-1)).sum(-1)
    h_den = c["stance"].sum(-1)
    h_term = np.where(h_den > 0, (h_num / np.maximum(h_den, 1e-12) - c["h_ref"]) ** 2, 0.0)
    g = _quat_rotate(q * [-1, -1, -1, 1], np.array([0.0, 0, -1]))
    expected = dict(
        velocity=((c["vel"][1:] - c["v_ref"]) ** 2).sum(-1).mean(),
        orientation=(2 * (1 - (q * q_ref).sum(-1) ** 2)).mean(),
        angular_velocity=((c["ang_vel"][1:] - w_ref) ** 2).sum(-1).mean(),
        height=h_term.mean(),
        gravity=(g[..., 0] ** 2 + g[..., 1] ** 2).mean(),
        action=((c["target"] - np.asarray(STANCE_POSE)) ** 2).sum((-1, -2)).mean(),
        torque=(c["torque"] ** 2).sum((-1, -2)).mean(),
        swing=(c["swing"] * ((c["foot"] - c["foot_ref"]) ** 2).sum(-1)).sum(-1).mean(),
    )
    np.testing.assert_allclose(terms.numpy(), [expected[name] for name in LOCO_LOSS_TERMS], rtol=1e-10)


def test_locomotion_losses_gradcheck():
    c = _loco_case(np.random.default_rng(7))
    k = loco_loss_kernels(S)
    enabled = set(LOCO_LOSS_TERMS) - {"height"}
    assert _gradcheck(k.accumulate_locomotion_losses, c["yaw_ref"].shape, _loco_inputs(c, enabled),
                      [_arr(np.zeros(8), S, True)])  # fmt: skip


def test_height_loss_detaches_the_stance_feet():
    c = _loco_case(np.random.default_rng(8))
    c["stance"][..., 0] = 1.0  # every robot has a stance foot
    k = loco_loss_kernels(S)
    inputs = _loco_inputs(c, {"height"})
    terms = _arr(np.zeros(8), S, True)
    mask = [("pos", "terms"), ("quat", "terms")]
    assert _gradcheck(k.accumulate_locomotion_losses, c["yaw_ref"].shape, inputs, [terms], input_output_mask=mask)
    tape = wp.Tape()
    with tape:
        wp.launch(k.accumulate_locomotion_losses, dim=c["yaw_ref"].shape, inputs=inputs, outputs=[terms], device="cpu")
    tape.backward(grads={terms: _arr(np.ones(8), S)})
    assert np.abs(inputs[0].grad.numpy()).max() > 1e-3
    np.testing.assert_array_equal(inputs[8].grad.numpy(), 0.0)


# -- registry --------------------------------------------------------------------------------------------------


def test_registry_weighted_sum_skips_zero_weights():
    calls = []

    def term(name, value):
        def fn(x):
            calls.append(name)
            return value * x

        return fn

    def never(x):
        raise AssertionError("a zero-weight term was evaluated")

    registry = LossRegistry({"a": term("a", 2.0), "b": never, "c": term("c", -1.0)}, {"a": 0.5, "b": 0.0, "c": 3.0})
    x = torch.tensor(1.5, requires_grad=True)
    result = registry(x)
    assert registry.names == ("a", "c") and calls == ["a", "c"]
    assert result.total.item() == pytest.approx(0.5 * 3.0 + 3.0 * -1.5)
    assert set(result.terms) == {"a", "c"} and result.terms["a"].item() == pytest.approx(3.0)
    assert not result.terms["a"].requires_grad
    result.total.backward()
    assert x.grad.item() == pytest.approx(0.5 * 2.0 + 3.0 * -1.0)
    assert registry.enabled(["c", "b", "a", "z"]) == [1, 0, 1, 0]


def test_registry_rejects_mismatched_weights_and_scalar_violations():
    with pytest.raises(ValueError, match="unknown"):
        LossRegistry({"a": lambda: torch.zeros(())}, {"a": 1.0, "typo": 1.0})
    with pytest.raises(ValueError, match="missing"):
        LossRegistry({"a": lambda: torch.zeros(()), "b": lambda: torch.zeros(())}, {"a": 1.0})
    with pytest.raises(ValueError, match="scalar"):
        LossRegistry({"a": lambda: torch.zeros(3)}, {"a": 1.0})()
    with pytest.raises(ValueError, match="zero"):
        LossRegistry({"a": lambda: torch.zeros(())}, {"a": 0.0})()


def test_paper_coefficients_and_vector_registries():
    nav = NavLossConfig().weights()
    assert nav == dict(velocity=1.0, obstacle=2.0, collision=2.0, speed=0.01, acceleration=0.01, direction=1.0,
                       target_direction=0.5, time=0.2)  # fmt: skip
    loco = LocoLossConfig().weights()
    assert loco == dict(velocity=5.0, orientation=2.0, angular_velocity=1.0, height=100.0, gravity=1.0, action=4.0,
                        torque=1e-3, swing=100.0)  # fmt: skip
    for registry, weights in ((navigation_loss_registry(NavLossConfig(speed=0.0)), dict(nav, speed=0.0)),
                              (locomotion_loss_registry(LocoLossConfig()), loco)):  # fmt: skip
        values = torch.arange(1.0, 9.0, requires_grad=True)
        result = registry(type("Outputs", (), {"terms": values})())
        w = torch.tensor(list(weights.values()))
        assert result.total.detach().item() == pytest.approx(float((w * values.detach()).sum()))
        result.total.backward()
        torch.testing.assert_close(values.grad, w)
    assert "speed" not in navigation_loss_registry(NavLossConfig(speed=0.0)).names


def test_with_terms_adds_torch_terms():
    base = LossRegistry({"a": lambda x: x}, {"a": 1.0})
    extended = base.with_terms({"b": lambda x: x * x}, {"b": 2.0})
    assert extended(torch.tensor(3.0)).total.item() == pytest.approx(3.0 + 18.0)
    with pytest.raises(ValueError, match="already"):
        base.with_terms({"a": lambda x: x}, {"a": 1.0})
