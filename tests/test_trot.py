# SPDX-License-Identifier: Apache-2.0
"""Model-based trot controller, speed-linked gait frequency and the distillation that initialises the locomotion
policy."""

import math

import numpy as np
import pytest
import torch
import warp as wp

from warpswarm.trot import TrotController, leg_fk, leg_ik


def test_leg_ik_inverts_leg_fk():
    from warpswarm_kernels.legs import STANCE_POSE

    gen = torch.Generator().manual_seed(0)
    q = torch.tensor(STANCE_POSE).reshape(12) + 0.25 * (torch.rand(64, 12, generator=gen) * 2 - 1)
    q = q.double()
    np.testing.assert_allclose(leg_ik(leg_fk(q)).numpy(), q.numpy(), atol=1e-9)


def test_leg_fk_matches_the_commanded_feet_of_the_loss():
    from warpswarm.loco_train import commanded_feet

    q = torch.randn(8, 12) * 0.3
    ident = torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(8, 4)
    np.testing.assert_allclose(leg_fk(q).numpy(), commanded_feet(q, torch.zeros(8, 3), ident).numpy(), atol=1e-6)


def test_unreachable_feet_give_finite_angles():
    far = torch.tensor([[[2.0, 0.5, -3.0]] * 4, [[0.0, 0.0, 0.0]] * 4])
    assert torch.isfinite(leg_ik(far)).all()


def test_frequency_follows_the_commanded_speed():
    from warpswarm.gait import TrotGait, frequency_for_speed

    f = frequency_for_speed(torch.tensor([-1.0, 0.0, 0.75, 1.5, 3.0]))
    np.testing.assert_allclose(f.numpy(), [1.7, 1.7, 2.1, 2.5, 2.5], atol=1e-6)
    gait = TrotGait(3, generator=torch.Generator().manual_seed(0))
    drawn = gait.freq.clone()
    gait.advance(1 / 60)  # without commands the sampled frequencies stay
    assert torch.equal(gait.freq, drawn)
    gait.advance(1 / 60, torch.tensor([0.0, 0.75, 1.5]))
    np.testing.assert_allclose(gait.freq.numpy(), [1.7, 2.1, 2.5], atol=1e-6)
    fixed = TrotGait(2, speed_link=None)
    before = fixed.freq.clone()
    fixed.advance(1 / 60, torch.tensor([1.5, 1.5]))
    assert torch.equal(fixed.freq, before)


def test_standing_command_in_stance_targets_the_nominal_feet():
    from warpswarm.gait import TrotGait

    ctl = TrotController(stance_push=0.0, attitude_gain=0.0)
    gait = TrotGait(2, freq_range=(2.0, 2.0))
    zero = torch.zeros(2, 2)
    q = ctl.targets(gait, zero, torch.zeros(2), zero)
    feet = leg_fk(q)
    stance = gait.stance
    np.testing.assert_allclose(feet[stance].numpy(), ctl.nominal.expand(2, 4, 3)[stance].numpy(), atol=1e-5)
    # the swing feet are on their way up
    assert (feet[~stance][:, 2] >= ctl.nominal.expand(2, 4, 3)[~stance][:, 2] - 1e-6).all()


def _drive(controller_or_policy, *, seconds: float, speed: float, robots: int = 4):
    from warpswarm.gait import TrotGait
    from warpswarm.policies import world_to_yaw_frame
    from warpswarm.rollout import robot_tensors
    from warpswarm.world import CONTROL_DT, SwarmWorld

    world = SwarmWorld(None, robots_per_env=robots, device="cpu", grid_spacing=3.0, seed=1)
    r = robot_tensors(world)
    gait = TrotGait(robots, generator=torch.Generator().manual_seed(1))
    start, yaw0 = r.pos[:, :2].clone(), r.yaw.clone()
    heading = r.yaw.clone()
    cmd = torch.tensor([speed, 0.0]).expand(robots, 2)
    fell = np.zeros(robots, dtype=bool)
    for _ in range(int(seconds / CONTROL_DT)):
        q = controller_or_policy.act(gait, r, cmd, torch.zeros(robots), heading)
        world.set_leg_targets(wp.from_torch(q.contiguous()))
        world.step()
        gait.advance(CONTROL_DT, cmd.norm(dim=-1))
        fell |= world.turned_over()
    disp = world_to_yaw_frame(r.pos[:, :2] - start, yaw0)
    return disp.numpy(), fell


@pytest.mark.slow
def test_slow_settings_hold_below_slow_until_and_blend_into_the_fast_ones():
    from warpswarm.gait import TrotGait
    from warpswarm.loco_distill import default_controller
    from warpswarm.trot import STANCE_POSE

    gen = torch.Generator().manual_seed(3)
    n = 3
    gait = TrotGait(n, freq_range=(2.0, 2.0))
    gait.phase[:] = torch.tensor([0.1, 0.3, 0.7])
    q = torch.tensor(STANCE_POSE, dtype=torch.float32).reshape(12).expand(n, 12) + 0.05 * torch.randn(n, 12,
                                                                                                     generator=gen)
    vel = torch.tensor([[0.8, 0.05], [0.7, -0.1], [0.9, 0.0]])
    yaw_rate, rp = torch.tensor([0.4, -0.3, 0.2]), torch.zeros(n, 2)

    def targets(ctl, speed):
        cmd = torch.tensor([[speed, 0.0]]).expand(n, 2)
        return ctl.targets(gait, cmd, torch.zeros(n), vel, yaw_rate, q, rp)

    def fixed(yaw_gain, stance_lead):
        ctl = default_controller("cpu")
        ctl.yaw_gain, ctl.stance_lead = yaw_gain, stance_lead
        return ctl

    sched = default_controller("cpu", slow_yaw_gain=6.0, slow_stance_lead=0.065)
    fast = (sched.yaw_gain, sched.stance_lead)
    # at and below slow_until the slow values act, from fast_from on the usual ones, in between neither
    for speed in (0.5, 1.0):
        torch.testing.assert_close(targets(sched, speed), targets(fixed(6.0, 0.065), speed))
    for speed in (1.5, 1.8):
        torch.testing.assert_close(targets(sched, speed), targets(fixed(*fast), speed))
    mid = targets(sched, 1.25)
    blend = targets(fixed(0.5 * (6.0 + fast[0]), 0.5 * (0.065 + fast[1])), 1.25)
    torch.testing.assert_close(mid, blend)
    assert not torch.allclose(mid, targets(fixed(*fast), 1.25))
    # unset slow values leave the controller as it was
    torch.testing.assert_close(targets(default_controller("cpu"), 0.5), targets(fixed(*fast), 0.5))
    with pytest.raises(ValueError, match="slow_until"):
        TrotController(slow_until=1.5, fast_from=1.0)



def test_forward_only_slow_settings_act_on_forward_commands_only():
    from warpswarm.gait import TrotGait
    from warpswarm.loco_distill import default_controller
    from warpswarm.trot import STANCE_POSE

    gen = torch.Generator().manual_seed(4)
    n = 2
    gait = TrotGait(n, freq_range=(2.0, 2.0))
    gait.phase[:] = torch.tensor([0.2, 0.6])
    q = torch.tensor(STANCE_POSE, dtype=torch.float32).reshape(12).expand(n, 12) + 0.05 * torch.randn(n, 12,
                                                                                                     generator=gen)
    vel, yaw_rate, rp = torch.tensor([[0.3, 0.6], [0.5, 0.1]]), torch.tensor([0.5, -0.4]), torch.zeros(n, 2)

    def targets(ctl, cmd):
        return ctl.targets(gait, torch.tensor(cmd).expand(n, 2), torch.zeros(n), vel, yaw_rate, q, rp)

    def fixed(yaw_gain, stance_lead):
        ctl = default_controller("cpu")
        ctl.yaw_gain, ctl.stance_lead = yaw_gain, stance_lead
        return ctl

    fwd = default_controller("cpu", slow_yaw_gain=6.0, slow_stance_lead=0.065, slow_forward_only=True)
    fast = (fwd.yaw_gain, fwd.stance_lead)
    # straight ahead (and standing) the slow values, sideways and backwards the usual ones
    torch.testing.assert_close(targets(fwd, [0.8, 0.0]), targets(fixed(6.0, 0.065), [0.8, 0.0]))
    torch.testing.assert_close(targets(fwd, [0.0, 0.0]), targets(fixed(6.0, 0.065), [0.0, 0.0]))
    for cmd in ([0.0, 0.8], [0.0, -0.8], [-0.8, 0.0]):
        torch.testing.assert_close(targets(fwd, cmd), targets(fixed(*fast), cmd))
    # at 60 degrees the forward share is cos^2 = 1/4 of the slow values
    c, s = 0.8 * math.cos(math.pi / 3), 0.8 * math.sin(math.pi / 3)
    share = 0.25
    blend = fixed(fast[0] + share * (6.0 - fast[0]), fast[1] + share * (0.065 - fast[1]))
    torch.testing.assert_close(targets(fwd, [c, s]), targets(blend, [c, s]))
    # without the flag the same sideways command gets the slow values
    every = default_controller("cpu", slow_yaw_gain=6.0, slow_stance_lead=0.065)
    torch.testing.assert_close(targets(every, [0.0, 0.8]), targets(fixed(6.0, 0.065), [0.0, 0.8]))

def test_teacher_settings_of_the_training_config_are_checked():
    from warpswarm.config import LocoTrainConfig

    with pytest.raises(ValueError, match="teacher_slow_yaw_gain"):
        LocoTrainConfig(teacher_slow_yaw_gain=-1.0)
    assert LocoTrainConfig(teacher_slow_stance_lead=0.065).teacher_slow_stance_lead == 0.065
    with pytest.raises(ValueError, match="distill_updates_per_iter"):
        LocoTrainConfig(distill_updates_per_iter=0)


def test_trot_controller_walks_forward():
    from warpswarm.loco_distill import default_controller

    disp, fell = _drive(default_controller("cpu"), seconds=4.0, speed=0.5)
    assert not fell.any()
    # 0.5 m/s for 4 s, of which the first ~0.5 s accelerating: well over half the distance, little sideways drift
    assert (disp[:, 0] > 1.2).all(), disp
    assert (np.abs(disp[:, 1]) < 0.5).all(), disp


@pytest.mark.slow
def test_distillation_fits_the_controller():
    from warpswarm.config import LocoTrainConfig
    from warpswarm.loco_distill import controller_targets, default_controller, distill
    from warpswarm.loco_train import LocoTrainer

    torch.manual_seed(0)
    tr = LocoTrainer(LocoTrainConfig(robots_per_env=4, opt_steps=5), "cpu")
    ctl = default_controller("cpu")
    obs, label = tr.observation(), controller_targets(tr, ctl)
    with torch.no_grad():
        before = float(((tr.policy.joint_targets(tr.policy(obs)) - label) ** 2).mean())
    history = distill(tr, 6, controller=ctl, updates_per_iter=20)
    with torch.no_grad():
        after = float(((tr.policy.joint_targets(tr.policy(obs)) - label) ** 2).mean())
    assert after < 0.5 * before
    assert history[-1]["distill/mse"] < history[0]["distill/mse"]
    assert [round(h["distill/beta"], 6) for h in history[:3]] == [1.0, round(1 - 1 / 3, 6), round(1 - 2 / 3, 6)]


def test_anchor_term_is_zero_at_the_anchor_and_grows_away_from_it():
    from warpswarm.config import LocoTrainConfig
    from warpswarm.loco_train import LocoTrainer

    tr = LocoTrainer(LocoTrainConfig(robots_per_env=2, opt_steps=5), "cpu")
    assert tr.anchor is not None
    tr.set_anchor()
    obs = tr.observation()
    q = tr.policy.joint_targets(tr.policy(obs))
    assert float(tr.anchor_loss(q, obs).detach()) == pytest.approx(0.0, abs=1e-12)
    assert float(tr.anchor_loss(q + 0.1, obs).detach()) == pytest.approx(12 * 0.01, rel=1e-4)
    none = LocoTrainer(LocoTrainConfig(robots_per_env=2, opt_steps=5, init="none"), "cpu")
    assert none.anchor is None and float(none.anchor_loss(q, obs)) == 0.0


def test_robots_spawn_at_the_spawn_height():
    from warpswarm.rollout import robot_tensors
    from warpswarm.world import SPAWN_HEIGHT, SwarmWorld

    world = SwarmWorld(None, robots_per_env=2, device="cpu")
    world.read_state()
    z = robot_tensors(world).pos[:, 2].numpy()
    np.testing.assert_allclose(z, SPAWN_HEIGHT, atol=1e-4)
    assert math.isfinite(float(z.sum()))
