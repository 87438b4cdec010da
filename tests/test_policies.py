# SPDX-License-Identifier: Apache-2.0
"""Policies: observation layouts, network shapes and init, command mapping, one optimisation step."""

import math
from pathlib import Path

import pytest
import torch
from scriptload import load_script

from warpswarm import policies as P

MAKE_GO2 = Path(__file__).resolve().parents[1] / "warpswarm" / "assets" / "make_go2.py"


@pytest.fixture(params=["cpu", "cuda:0"])
def device(request):
    """Torch device (shadows the Warp-based conftest fixture: these tests need torch's CUDA, not Warp's)."""
    if request.param.startswith("cuda") and not torch.cuda.is_available():
        pytest.skip("torch sees no CUDA device")
    return torch.device(request.param)


def _load_make_go2():
    return load_script(MAKE_GO2)


def test_stance_matches_asset_generator():
    assert P.STANCE_JOINT_POS == pytest.approx(tuple(_load_make_go2().stance_pose()), abs=0)


def test_loco_layout_follows_supplementary_table_2():
    expected = [("gait_phase", 2), ("target_velocity", 3), ("target_yaw", 1), ("base_ang_vel", 3),
                ("roll_pitch", 2), ("joint_pos", 12), ("joint_vel", 12)]
    assert [(f.name, f.size) for f in P.LOCO_OBS_FIELDS] == expected
    assert P.LOCO_OBS_DIM == 35
    starts = [P.LOCO_OBS_SLICES[name].start for name, _ in expected]
    assert starts == [0, 2, 5, 6, 9, 11, 23]
    assert P.LOCO_OBS_SLICES["joint_vel"].stop == 35


def test_loco_observation_places_every_field(device):
    n = 3
    phase = torch.tensor([0.0, 0.25, 0.6], device=device)
    cmd_vel = torch.randn(n, 2, device=device)
    cmd_yaw_rate = torch.randn(n, device=device)
    yaw_error = torch.randn(n, device=device)
    ang_vel = torch.randn(n, 3, device=device)
    roll_pitch = torch.randn(n, 2, device=device)
    stance = torch.tensor(P.STANCE_JOINT_POS, device=device)
    joint_pos = stance + 0.1 * torch.randn(n, 12, device=device)
    joint_vel = torch.randn(n, 12, device=device)
    obs = P.loco_observation(phase, cmd_vel, cmd_yaw_rate, yaw_error, ang_vel, roll_pitch, joint_pos, joint_vel)
    assert obs.shape == (n, 35)
    s = P.LOCO_OBS_SLICES
    angle = 2 * math.pi * phase
    torch.testing.assert_close(obs[:, s["gait_phase"]], torch.stack([angle.sin(), angle.cos()], -1))
    torch.testing.assert_close(obs[:, s["target_velocity"]], torch.cat([cmd_vel, cmd_yaw_rate[:, None]], -1))
    torch.testing.assert_close(obs[:, s["target_yaw"]], yaw_error[:, None])
    torch.testing.assert_close(obs[:, s["base_ang_vel"]], 0.25 * ang_vel)
    torch.testing.assert_close(obs[:, s["roll_pitch"]], roll_pitch)
    torch.testing.assert_close(obs[:, s["joint_pos"]], joint_pos - stance)
    torch.testing.assert_close(obs[:, s["joint_vel"]], 0.05 * joint_vel)
    # phase 0.25: sin = 1, cos = 0
    torch.testing.assert_close(obs[1, s["gait_phase"]], torch.tensor([1.0, 0.0], device=device), atol=1e-6, rtol=0)


def test_loco_observation_rejects_wrong_width():
    n = 2
    with pytest.raises(ValueError, match="joint_vel"):
        P.loco_observation(torch.zeros(n), torch.zeros(n, 2), torch.zeros(n), torch.zeros(n), torch.zeros(n, 3),
                           torch.zeros(n, 2), torch.zeros(n, 12), torch.zeros(n, 11))


def test_loco_policy_shapes_scale_and_stance_init(device):
    torch.manual_seed(0)
    policy = P.LocoPolicy().to(device)
    widths = [m.out_features for m in policy.net if isinstance(m, torch.nn.Linear)]
    assert widths == [256, 256, 12] and policy.net[0].in_features == 35
    obs = torch.randn(5, 35, device=device)
    q = policy(obs)
    assert q.shape == (5, 12)
    torch.testing.assert_close(q, 0.25 * policy.net(obs))
    # output layer initialised small: an untrained policy stays near the stance pose
    assert q.abs().max() < 0.05
    targets = policy.joint_targets(q)
    torch.testing.assert_close(targets - q, torch.tensor(P.STANCE_JOINT_POS, device=device).expand(5, 12))


def test_nav_cnn_flattens_16x12_to_1024_features():
    policy = P.NavPolicy()
    depth = torch.randn(2, *P.NAV_DEPTH_SHAPE)
    x = depth
    shapes = []
    for layer in policy.stem:
        x = layer(x)
        shapes.append(tuple(x.shape[1:]))
    assert shapes[:7] == [(32, 6, 8), (32, 6, 8), (64, 4, 6), (64, 4, 6), (128, 2, 4), (128, 2, 4), (1024,)]
    assert policy.stem[-1].in_features == 1024 and shapes[-1] == (192,)
    assert policy.obs_proj.in_features == 9 and policy.gru.hidden_size == 192
    assert policy.head.out_features == 4


def test_nav_obs_projection_is_scaled_by_half_at_init():
    torch.manual_seed(7)
    scaled = P.NavPolicy()
    torch.manual_seed(7)
    plain = P.NavPolicy(obs_init_scale=1.0)
    torch.testing.assert_close(scaled.obs_proj.weight, 0.5 * plain.obs_proj.weight)
    torch.testing.assert_close(scaled.obs_proj.bias, plain.obs_proj.bias)
    torch.testing.assert_close(scaled.stem[0].weight, plain.stem[0].weight)


def test_nav_forward_is_recurrent_with_explicit_state(device):
    torch.manual_seed(1)
    policy = P.NavPolicy().to(device)
    n = 4
    depth = torch.randn(n, 1, 12, 16, device=device)
    obs = torch.randn(n, 9, device=device)
    h0 = policy.init_hidden(n, device)
    out, h1 = policy(depth, obs, h0)
    assert out.shape == (n, 4) and h1.shape == (n, 192)
    out2, h2 = policy(depth, obs, h1)
    assert not torch.allclose(h1, h2)  # state carries information across steps
    # each robot is independent: robot 0 alone gives the same result
    out0, h0_1 = policy(depth[:1], obs[:1], h0[:1])
    torch.testing.assert_close(out0, out[:1])
    torch.testing.assert_close(h0_1, h1[:1])


def test_adamw_step_decreases_loss_and_reaches_cnn():
    torch.manual_seed(3)
    policy = P.NavPolicy()
    n, steps = 16, 3
    depth = torch.randn(steps, n, 1, 12, 16)
    obs = torch.randn(steps, n, 9)
    target = torch.randn(steps, n, 4)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3, betas=(0.5, 0.95))

    def loss_fn():
        h = policy.init_hidden(n)
        total = 0.0
        for t in range(steps):
            out, h = policy(depth[t], obs[t], h)
            total = total + ((out - target[t]) ** 2).mean()
        return total / steps

    loss0 = loss_fn()
    opt.zero_grad()
    loss0.backward()
    first_conv = policy.stem[0].weight.grad
    assert first_conv is not None and first_conv.abs().sum() > 0
    assert policy.obs_proj.weight.grad.abs().sum() > 0
    assert policy.gru.weight_hh.grad.abs().sum() > 0
    opt.step()
    with torch.no_grad():
        loss1 = loss_fn()
    assert loss1 < loss0


def test_nav_observation_layout_and_frames(device):
    yaw = torch.tensor([0.0, math.pi / 2], device=device)
    target_vel = torch.tensor([[1.0, 0.0], [1.0, 0.0]], device=device)
    base_vel = torch.tensor([[0.0, 0.5, 0.3], [0.0, 0.5, 0.3]], device=device)
    max_speed = torch.tensor([0.8, 1.2], device=device)
    yaw_rate = torch.tensor([0.1, -0.2], device=device)
    up = torch.tensor([[0.0, 0.0, 1.0], [0.1, 0.0, 0.995]], device=device)
    obs = P.nav_observation(target_vel, max_speed, base_vel, yaw, yaw_rate, up)
    s = P.NAV_OBS_SLICES
    assert obs.shape == (2, 9) and P.NAV_OBS_DIM == 9
    assert [f.name for f in P.NAV_OBS_FIELDS] == ["target_velocity", "max_speed", "base_velocity", "yaw_rate",
                                                  "up_body"]
    # facing +y, a +x world target lies to the robot's right (negative left component)
    torch.testing.assert_close(obs[1, s["target_velocity"]], torch.tensor([0.0, -1.0], device=device),
                               atol=1e-6, rtol=0)
    torch.testing.assert_close(obs[1, s["base_velocity"]], torch.tensor([0.5, 0.0], device=device),
                               atol=1e-6, rtol=0)
    torch.testing.assert_close(obs[0, s["base_velocity"]], torch.tensor([0.0, 0.5], device=device))
    torch.testing.assert_close(obs[:, s["max_speed"]].squeeze(-1), max_speed)
    torch.testing.assert_close(obs[:, s["yaw_rate"]].squeeze(-1), yaw_rate)
    torch.testing.assert_close(obs[:, s["up_body"]], up)


def test_target_velocity_caps_speed_and_vanishes_at_goal(device):
    goal = torch.tensor([[10.0, 0.0], [0.3, 0.4], [1.0, 1.0]], device=device)
    pos = torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]], device=device)
    v = P.target_velocity(goal, pos, torch.tensor([1.5, 1.5, 1.5], device=device))
    torch.testing.assert_close(v[0], torch.tensor([1.5, 0.0], device=device))
    torch.testing.assert_close(v[1], torch.tensor([0.3, 0.4], device=device))  # within max_speed of the goal
    torch.testing.assert_close(v[2], torch.zeros(2, device=device))


def test_nav_command_bounds_direction_and_frames(device):
    out = torch.tensor([[100.0, 0.0, 50.0, -50.0], [0.0, 0.0, 0.0, 0.0], [0.3, -0.4, 0.2, 0.1]], device=device)
    yaw = torch.tensor([0.0, 1.0, math.pi / 2], device=device)
    max_speed = torch.tensor([1.2, 1.2, 0.9], device=device)
    cmd = P.nav_command(out, yaw, max_speed, max_yaw_rate=1.0, max_heading_offset=math.pi / 2)
    speed = cmd.vel_yaw_frame.norm(dim=-1)
    assert speed[0] == pytest.approx(1.2, rel=1e-5)
    assert speed[1] == 0.0
    assert speed[2] == pytest.approx(0.9 * math.tanh(0.5), rel=1e-5)
    # direction kept
    torch.testing.assert_close(cmd.vel_yaw_frame[2] / speed[2], torch.tensor([0.6, -0.8], device=device))
    # yaw frame (forward = 0.6, left = -0.8) at yaw = 90 deg is world (+0.8, +0.6)
    torch.testing.assert_close(cmd.vel_world[2] / speed[2], torch.tensor([0.8, 0.6], device=device))
    assert cmd.yaw_rate[0] == pytest.approx(1.0, rel=1e-6)
    assert cmd.heading_offset[0] == pytest.approx(-math.pi / 2, rel=1e-6)
    torch.testing.assert_close(cmd.heading, P.wrap_angle(yaw + cmd.heading_offset))
    back = P.world_to_yaw_frame(cmd.vel_world, yaw)
    torch.testing.assert_close(back, cmd.vel_yaw_frame)


def test_nav_command_gradient_finite_at_zero():
    out = torch.zeros(2, 4, requires_grad=True)
    cmd = P.nav_command(out, torch.zeros(2), torch.tensor(1.0))
    (cmd.vel_world.sum() + cmd.yaw_rate.sum() + cmd.heading.sum()).backward()
    assert torch.isfinite(out.grad).all()
    # at u = 0 the map is max_speed * u to first order
    torch.testing.assert_close(out.grad[:, :2], torch.ones(2, 2))


def test_quaternion_helpers_against_rotation_matrices():
    torch.manual_seed(0)
    roll, pitch, yaw = 0.3, -0.2, 2.5
    # q = q_z(yaw) q_y(pitch) q_x(roll), xyzw
    def axis(ax, a):
        q = torch.zeros(4)
        q[ax] = math.sin(a / 2)
        q[3] = math.cos(a / 2)
        return q

    def mul(a, b):
        ax, ay, az, aw = a
        bx, by, bz, bw = b
        return torch.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])

    q = mul(mul(axis(2, yaw), axis(1, pitch)), axis(0, roll))
    rpy = P.quat_to_rpy(q[None])[0]
    torch.testing.assert_close(rpy, torch.tensor([roll, pitch, yaw]))
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    rz = torch.tensor([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = torch.tensor([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = torch.tensor([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    R = rz @ ry @ rx
    v = torch.randn(3)
    torch.testing.assert_close(P.quat_rotate(q[None], v[None])[0], R @ v)
    torch.testing.assert_close(P.quat_rotate_inverse(q[None], v[None])[0], R.T @ v)
    torch.testing.assert_close(P.wrap_angle(torch.tensor([3 * math.pi / 2, -math.pi])),
                               torch.tensor([-math.pi / 2, -math.pi]))


def test_device_constant_is_made_once_and_holds_the_values():
    import torch

    from warpswarm.policies import device_constant

    a = device_constant(((0.1, 0.2), (0.3, 0.4)), torch.float32, "cpu")
    b = device_constant([[0.1, 0.2], [0.3, 0.4]], torch.float32, torch.device("cpu"))
    assert a is b
    assert torch.equal(a, torch.tensor([[0.1, 0.2], [0.3, 0.4]]))
    assert device_constant((1, 2), torch.int64, "cpu").dtype == torch.int64
    assert device_constant((0.1, 0.2), torch.float64, "cpu") is not device_constant((0.1, 0.2), torch.float32, "cpu")


def test_device_constant_first_made_under_inference_mode_still_works_in_autograd():
    import torch

    from warpswarm.policies import device_constant

    with torch.inference_mode():
        device_constant((0.123, 0.456), torch.float32, "cpu")
    x = torch.ones(2, requires_grad=True)
    (x * device_constant((0.123, 0.456), torch.float32, "cpu")).sum().backward()
    assert torch.allclose(x.grad, torch.tensor([0.123, 0.456]))
