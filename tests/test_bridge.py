# SPDX-License-Identifier: Apache-2.0
"""Torch bridge: torch.autograd.gradcheck, repeated and stale backward, residual pinning, graphs vs plain launches."""

import numpy as np
import pytest
import torch
import warp as wp

wp.config.verify_autograd_array_access = True

from warpswarm_kernels.legs import STANCE_POSE  # noqa: E402

from warpswarm.bridge import (  # noqa: E402
    LocomotionSurrogate,
    NavigationSurrogate,
    go2_rigid_body,
    sample_point_mass_response,
)
from warpswarm.losses import LocoLossConfig, NavLossConfig, navigation_loss_registry  # noqa: E402

pytestmark = pytest.mark.filterwarnings("error:Array .*corrupt gradient")


@pytest.fixture(params=["cpu", pytest.param("cuda:0", marks=pytest.mark.gpu)])
def device(request):
    """Overrides the shared fixture: the bridge also needs a CUDA build of torch."""
    if request.param.startswith("cuda") and not (torch.cuda.is_available() and wp.is_cuda_available()):
        pytest.skip("no CUDA device")
    return request.param


def _nav(device="cpu", dtype=torch.float64, seed=0, walls_only=False, **kwargs):
    """A small window: 2 environments x 2 robots among cylinders and boxes, or (walls_only) 4 single-robot
    environments with walls, where obstacle normals do not turn with the position (see test_navigation_gradcheck)."""
    gen = torch.Generator().manual_seed(seed)
    args = dict(num_robots=4, robots_per_env=1 if walls_only else 2, num_control_steps=3, decimation=2, dt=0.05)
    args.update(kwargs)
    nav = NavigationSurrogate(dtype=dtype, device=device, **args)
    n, t, tc = nav.num_robots, nav.num_steps, nav.num_control_steps
    start = torch.tensor([[0.0, 0.0], [0.9, 0.3], [0.0, 0.0], [0.2, -1.0]])
    p = start[None] + torch.cumsum(0.03 * torch.randn(t + 1, n, 2, generator=gen), 0)
    p = torch.cat([p, torch.full((t + 1, n, 1), 0.3)], -1)
    delay, alpha = sample_point_mass_response(n, nav.dt, generator=gen)
    nav.set_episode(positions=p, initial_velocity=0.5 * torch.randn(n, 2, generator=gen),
                    command_history=torch.randn(2, n, 2, generator=gen), delay=delay, alpha=alpha,
                    target_velocity=torch.randn(tc, n, 2, generator=gen))  # fmt: skip
    if walls_only:
        wall = [[0.0, 0.7, 0.1, 2.0, 0.05], [-0.8, 0.0, 0.1, 0.05, 2.0]]
        nav.set_obstacles(boxes=[[[x + s[0], y + s[1], *rest] for x, y, *rest in wall] for s in start.tolist()])
    else:
        nav.set_obstacles(cylinders=[[[0.6, -0.5, 0.2], [-0.5, 0.4, 0.3]], []],
                          boxes=[[], [[0.5, -0.5, 0.4, 0.1, 0.6]]])  # fmt: skip
    cmd = torch.randn(tc, n, 2, generator=gen, dtype=dtype).to(device).requires_grad_()
    heading = torch.randn(tc, n, 2, generator=gen, dtype=dtype).to(device).requires_grad_()
    return nav, p, cmd, heading


def _loco(device="cpu", dtype=torch.float64, seed=0, num_steps=3, num_robots=2, **kwargs):
    gen = torch.Generator().manual_seed(seed)
    t, n = num_steps, num_robots
    loco = LocomotionSurrogate(num_robots=n, num_steps=t, dtype=dtype, device=device, **kwargs)
    stance = torch.tensor(STANCE_POSE).reshape(12)
    quat = torch.tensor([0.0, 0.0, 0.0, 1.0]) + 0.05 * torch.randn(t + 1, n, 4, generator=gen)
    quat = torch.nn.functional.normalize(quat, dim=-1)
    episode = dict(
        base_pos=torch.cumsum(0.01 * torch.randn(t + 1, n, 3, generator=gen), 0) + torch.tensor([0.0, 0.0, 0.3]),
        base_quat=quat,
        base_vel=0.2 * torch.randn(t + 1, n, 3, generator=gen),
        base_ang_vel=0.3 * torch.randn(t + 1, n, 3, generator=gen),
        joint_q=stance + 0.05 * torch.randn(t + 1, n, 12, generator=gen),
        joint_qd=0.5 * torch.randn(t + 1, n, 12, generator=gen),
        stance=torch.tensor([1.0, 0.0, 0.0, 1.0]).repeat(t, n, 1),
        foot_ref=0.2 * torch.randn(t, n, 4, 3, generator=gen),
        v_ref=torch.randn(t, n, 2, generator=gen),
        yaw_ref=torch.randn(t, n, generator=gen),
        yaw_rate_ref=torch.randn(t, n, generator=gen),
    )
    loco.set_episode(**episode)
    target = (stance + 0.1 * torch.randn(t, n, 12, generator=gen)).to(dtype).to(device).requires_grad_()
    return loco, episode, target


@pytest.mark.parametrize("use_graph", [False, True])
@pytest.mark.parametrize("velocity_form", ["squared", "moving_average_smooth_l1"])
def test_navigation_gradcheck(use_graph, velocity_form):
    """Free rollout, decay off. By design the gradient is not the derivative of the forward function where the
    paper detaches: the nearest point (so obstacles are flat walls, whose normals do not turn with the position)
    and the approach speed in the collision term (weight 0 here; tests/kernels/test_losses.py checks it)."""
    loss = NavLossConfig(velocity_form=velocity_form, velocity_window=3, collision=0.0)
    nav, _, cmd, heading = _nav(pin=False, grad_decay=None, use_graph=use_graph, walls_only=True, loss=loss)
    out = nav(cmd, heading)
    assert out.terms[1] > 0 and (out.clearance < 1.0).any()  # the walls are close enough to matter
    assert torch.autograd.gradcheck(lambda c, h: tuple(nav(c, h)), (cmd, heading), eps=1e-6, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("use_graph", [False, True])
def test_locomotion_gradcheck(use_graph):
    """Free rollout; the body-height term detaches the stance feet by design (weight 0 here; test_losses.py checks
    it)."""
    loco, _, target = _loco(pin=False, use_graph=use_graph, loss=LocoLossConfig(height=0.0))
    assert torch.autograd.gradcheck(lambda q: tuple(loco(q)), (target,), eps=1e-6, atol=1e-6, rtol=1e-5)


def test_backward_twice_gives_the_same_gradients():
    for surrogate, inputs in ((lambda: _nav(), lambda r: r[2:]), (lambda: _loco(), lambda r: r[2:])):
        made = surrogate()
        model, args = made[0], inputs(made)
        outputs = model(*args)
        grad_outputs = [torch.randn_like(o) for o in outputs]
        first = torch.autograd.grad(outputs, args, grad_outputs, retain_graph=True)
        second = torch.autograd.grad(outputs, args, grad_outputs, retain_graph=True)
        assert any(g.abs().max() > 0 for g in first)
        for a, b in zip(first, second, strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_stale_forward_is_recomputed_before_backward():
    nav, _, cmd, heading = _nav()
    first = nav(cmd, heading)
    other = nav(torch.randn_like(cmd), torch.randn_like(heading))
    grads = torch.autograd.grad(first.terms.sum(), (cmd, heading))
    fresh = torch.autograd.grad(nav(cmd, heading).terms.sum(), (cmd, heading))
    for a, b in zip(grads, fresh, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(first.terms, other.terms)


def test_set_episode_between_forward_and_backward_is_an_error():
    nav, p, cmd, heading = _nav()
    out = nav(cmd, heading)
    nav.set_obstacles()
    with pytest.raises(RuntimeError, match="set_episode"):
        out.terms.sum().backward()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_pinned_outputs_equal_the_simulation(device, dtype):
    eps = torch.finfo(dtype).eps
    nav, p, cmd, heading = _nav(device=device, dtype=dtype, num_control_steps=13, decimation=4)
    out = nav(cmd, heading)
    torch.testing.assert_close(out.positions.cpu(), p.to(dtype), rtol=0, atol=16 * eps)
    assert nav.residuals().abs().max() > 1e-3
    loco, ep, target = _loco(device=device, dtype=dtype, num_steps=50)
    out = loco(target)
    for key, value in (("base_pos", out.positions), ("base_vel", out.velocities), ("base_quat", out.orientations),
                       ("base_ang_vel", out.angular_velocities)):  # fmt: skip
        torch.testing.assert_close(value.cpu(), ep[key].to(dtype), rtol=0, atol=16 * eps, msg=key)


def test_graph_and_plain_launches_agree(device):
    results = []
    for use_graph in (False, True):
        nav, _, cmd, heading = _nav(device=device, dtype=torch.float32, use_graph=use_graph)
        registry = navigation_loss_registry(nav.loss)
        loss = registry(nav(cmd, heading))
        loss.total.backward()
        results.append((loss.total.detach(), cmd.grad, heading.grad))
    for a, b in zip(*results, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)


def test_zero_weight_terms_are_not_computed():
    nav, _, cmd, heading = _nav(loss=NavLossConfig(speed=0.0, collision=0.0))
    terms = nav(cmd, heading).terms
    assert terms[3] == 0 and terms[2] == 0 and (terms[[0, 1, 4, 5, 6]] != 0).all()


def _near_robots(loss):
    """_nav's window with the static geometry moved so that some robots are nearest another robot, others a wall."""
    nav, p, cmd, heading = _nav(loss=loss)
    nav.set_obstacles(cylinders=[[[3.0, 3.0, 0.2]], []], boxes=[[], [[0.0, 0.75, 0.0, 2.0, 0.05]]])
    return nav, p, cmd, heading


def test_robot_obstacle_scale_weighs_only_the_steps_nearest_another_robot():
    """The obstacle term is a static part plus a robot part, the latter times loss.obstacle_robot_scale: at 1/2 it
    is the mean of the terms (and gradients) at 1 (the paper's kernel) and 0; the other terms do not change."""
    def run(scale):
        nav, _, cmd, heading = _near_robots(NavLossConfig(obstacle_robot_scale=scale))
        terms = nav(cmd, heading).terms
        return terms.detach(), torch.autograd.grad(terms[1], cmd)[0]

    (t1, g1), (t0, g0), (th, gh) = run(1.0), run(0.0), run(0.5)
    assert t0[1] > 0 and t1[1] > t0[1]  # both kinds of obstacle are inside the margin somewhere
    torch.testing.assert_close(th[1], 0.5 * (t1[1] + t0[1]))
    torch.testing.assert_close(gh, 0.5 * (g1 + g0))
    others = [i for i in range(8) if i != 1]
    torch.testing.assert_close(th[others], t1[others])
    torch.testing.assert_close(t0[others], t1[others])


def test_robot_obstacle_margin_applies_where_another_robot_is_nearest():
    """A robot margin far below every robot-robot clearance removes the robot part, as a zero robot scale does."""
    nav, _, cmd, heading = _near_robots(NavLossConfig(obstacle_robot_margin=1e-6))
    tiny = nav(cmd, heading)
    assert (tiny.clearance > 1e-6).all()
    nav0, _, cmd0, heading0 = _near_robots(NavLossConfig(obstacle_robot_scale=0.0))
    torch.testing.assert_close(tiny.terms, nav0(cmd0, heading0).terms)
    with pytest.raises(ValueError, match="obstacle_robot_margin"):
        NavLossConfig(obstacle_robot_margin=0.0)


def test_planar_commands_equal_3d_commands_with_zero_z():
    nav, _, cmd, heading = _nav()
    out2 = nav(cmd, heading)
    g2 = torch.autograd.grad(out2.terms.sum(), cmd)[0]
    pad = torch.zeros(*cmd.shape[:-1], 1, dtype=cmd.dtype)
    cmd3 = torch.cat([cmd.detach(), pad], -1).requires_grad_()
    out3 = nav(cmd3, torch.cat([heading.detach(), pad], -1))
    g3 = torch.autograd.grad(out3.terms.sum(), cmd3)[0]
    torch.testing.assert_close(out2.terms, out3.terms)
    assert g2.shape == cmd.shape
    torch.testing.assert_close(g2, g3[..., :2])


def test_go2_rigid_body_matches_mujoco_composite_inertia():
    mujoco = pytest.importorskip("mujoco")
    body = go2_rigid_body()
    model = mujoco.MjModel.from_xml_path(str(__import__("warpswarm.bridge").bridge.GO2_XML))
    data = mujoco.MjData(model)
    data.qpos[3] = 1.0
    data.qpos[7:19] = np.asarray(STANCE_POSE).reshape(-1)
    mujoco.mj_forward(model, data)
    mass_matrix = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass_matrix)
    assert body.mass == pytest.approx(mass_matrix[0, 0]) and body.mass == pytest.approx(15.017)
    com = np.asarray(body.com)
    # the free joint's rotational block is the inertia about the trunk origin, trunk frame
    about_com = mass_matrix[3:6, 3:6] - body.mass * (com @ com * np.eye(3) - np.outer(com, com))
    np.testing.assert_allclose(np.asarray(body.inertia), about_com, atol=1e-9)
    np.testing.assert_allclose(data.subtree_com[1] - data.xpos[1], com, atol=1e-12)


def test_loco_default_height_reference_is_the_stance_height():
    loco, ep, target = _loco(loss=LocoLossConfig(velocity=0, orientation=0, angular_velocity=0, gravity=0, action=0,
                                                 torque=0, swing=0))  # fmt: skip
    assert loco(target).terms[3] > 0 and (loco(target).terms[[0, 1, 2, 4, 5, 6, 7]] == 0).all()


@pytest.mark.parametrize("make", [_nav, _loco], ids=["navigation", "locomotion"])
def test_tape_registry_does_not_grow_over_windows(make):
    """The surrogates reuse one tape; the per-step views they record must not pile up in its gradient registry (which
    wp.Tape.reset zeroes in full each window: a growing one made CPU training slow down step after step)."""
    made = make(use_graph=False)
    model, args = made[0], made[2:]
    sizes = []
    for _ in range(4):
        outputs = model(*args)
        outputs = outputs.terms if hasattr(outputs, "terms") else torch.cat([o.reshape(-1) for o in outputs])
        torch.autograd.grad(outputs.sum(), args)
        sizes.append(len(model.tape.gradients))
    assert sizes[0] > 0
    assert sizes == [sizes[0]] * 4
