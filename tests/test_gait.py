# SPDX-License-Identifier: Apache-2.0
"""Trot scheduler: phases and masks at known times, events, sampling, and the swing reference curve."""

import math

import pytest
import torch

from warpswarm import gait as G

DT = 1.0 / 60.0


@pytest.fixture(params=["cpu", "cuda:0"])
def device(request):
    """Torch device (shadows the Warp-based conftest fixture: these tests need torch's CUDA, not Warp's)."""
    if request.param.startswith("cuda") and not torch.cuda.is_available():
        pytest.skip("torch sees no CUDA device")
    return torch.device(request.param)


def _fixed_gait(n, freq, device="cpu"):
    return G.TrotGait(n, freq_range=(freq, freq), device=device)


def test_phases_and_masks_at_known_times(device):
    gait = _fixed_gait(2, 2.0, device)
    # t = 0: FL/RR at phase 0 (stance begins), FR/RL at 0.5 (swing begins)
    assert gait.stance.tolist() == [[True, False, False, True]] * 2
    for _ in range(6):  # t = 0.1 s -> phase 0.2
        gait.advance(DT)
    torch.testing.assert_close(gait.phase, torch.full((2,), 0.2, device=device))
    torch.testing.assert_close(gait.foot_phase[0], torch.tensor([0.2, 0.7, 0.7, 0.2], device=device))
    assert gait.stance[0].tolist() == [True, False, False, True]
    torch.testing.assert_close(gait.progress[0], torch.tensor([0.0, 0.4, 0.4, 0.0], device=device))
    # T_swing = 0.25 s at 2 Hz; 60 % of it is left
    torch.testing.assert_close(gait.swing_time_left[0], torch.tensor([0.0, 0.15, 0.15, 0.0], device=device))
    torch.testing.assert_close(gait.stance_duration, torch.full((2,), 0.25, device=device))
    for _ in range(12):  # t = 0.3 s -> phase 0.6: the pairs have swapped
        gait.advance(DT)
    torch.testing.assert_close(gait.phase, torch.full((2,), 0.6, device=device))
    assert gait.stance[0].tolist() == [False, True, True, False]
    torch.testing.assert_close(gait.progress[0], torch.tensor([0.2, 0.0, 0.0, 0.2], device=device))
    torch.testing.assert_close(gait.phase_features()[0], torch.tensor([math.sin(1.2 * math.pi),
                                                                       math.cos(1.2 * math.pi)], device=device))


def test_diagonal_pairs_in_anti_phase_for_all_frequencies():
    gait = G.TrotGait(64, generator=torch.Generator().manual_seed(0))
    gait.reset(random_phase=True)
    for _ in range(100):
        gait.advance(DT)
        st = gait.stance
        assert torch.equal(st[:, 0], st[:, 3]) and torch.equal(st[:, 1], st[:, 2])
        assert torch.equal(st[:, 0], ~st[:, 1])


def test_lift_and_touchdown_events():
    # 2.2 Hz: phase k * 2.2 / 60 crosses 0.5, 1.0, 1.5 mid-frame (k = 13.6, 27.3, 40.9), away from rounding
    gait = _fixed_gait(1, 2.2)
    lifted_at, touched_at = [], []
    for k in range(1, 50):
        ev = gait.advance(DT)
        if ev.lifted[0, 0]:
            lifted_at.append(k)
        if ev.touched_down[0, 0]:
            touched_at.append(k)
        assert not (ev.lifted & ev.touched_down).any()
    # FL: stance while its phase < 0.5, swing after
    assert lifted_at == [14, 41]
    assert touched_at == [28]


def test_frequencies_sampled_in_range_and_reproducible():
    a = G.TrotGait(500, generator=torch.Generator().manual_seed(5))
    b = G.TrotGait(500, generator=torch.Generator().manual_seed(5))
    assert torch.equal(a.freq, b.freq)
    assert a.freq.min() >= 1.7 and a.freq.max() <= 2.5
    assert a.freq.max() - a.freq.min() > 0.7  # spread over the range
    before = a.freq.clone()
    ids = torch.tensor([0, 3])
    a.reset(ids)
    changed = a.freq != before
    assert changed[ids].all() and not changed[1:3].any() and not changed[4:].any()


def test_quadratic_swing_passes_through_three_points(device):
    torch.manual_seed(0)
    p0 = torch.randn(5, 4, 3, device=device, dtype=torch.float64)
    p1 = torch.randn(5, 4, 3, device=device, dtype=torch.float64)
    apex_h = 0.08
    s = torch.full((5, 4), 0.0, device=device, dtype=torch.float64)
    torch.testing.assert_close(G.quadratic_swing(p0, p1, s, apex_h), p0, rtol=0, atol=1e-15)
    torch.testing.assert_close(G.quadratic_swing(p0, p1, s + 1.0, apex_h), p1, rtol=0, atol=1e-15)
    mid = G.quadratic_swing(p0, p1, s + 0.5, apex_h)
    expected = 0.5 * (p0 + p1)
    expected[..., 2] += apex_h
    torch.testing.assert_close(mid, expected, rtol=0, atol=1e-15)
    # xy moves on the straight line between the end points
    q = G.quadratic_swing(p0, p1, s + 0.3, apex_h)
    torch.testing.assert_close(q[..., :2], p0[..., :2] + 0.3 * (p1[..., :2] - p0[..., :2]), rtol=0, atol=1e-12)


def test_swing_apex_is_highest_point_on_level_ground():
    p0 = torch.tensor([[0.0, 0.0, 0.022]])
    p1 = torch.tensor([[0.2, 0.05, 0.022]])
    s = torch.linspace(0, 1, 101)
    z = G.quadratic_swing(p0.expand(101, 3), p1.expand(101, 3), s, 0.08)[:, 2]
    assert int(z.argmax()) == 50
    assert z.max() == pytest.approx(0.102, abs=1e-6)
    assert (z >= 0.022 - 1e-7).all()


def test_raibert_landing_formula():
    hip = torch.tensor([[[0.2, 0.14, 0.3], [0.2, -0.14, 0.3], [-0.2, 0.14, 0.3], [-0.2, -0.14, 0.3]]])
    v = torch.tensor([[1.0, 0.0, 0.1]])
    v_cmd = torch.tensor([[0.8, 0.2]])
    t_stance = torch.tensor([0.25])
    t_left = torch.tensor([[0.0, 0.1, 0.1, 0.0]])
    k = G.raibert_gain(0.295)
    assert k == pytest.approx(math.sqrt(0.295 / 9.81))
    land = G.raibert_landing(hip, v, v_cmd, t_stance, t_left, gain=k, ground_height=0.022)
    vx, vy = 1.0, 0.0
    for leg in range(4):
        ex = hip[0, leg, 0] + vx * t_left[0, leg] + vx * 0.125 + k * (vx - 0.8)
        ey = hip[0, leg, 1] + vy * t_left[0, leg] + vy * 0.125 + k * (vy - 0.2)
        torch.testing.assert_close(land[0, leg], torch.tensor([ex, ey, 0.022]))


def test_swing_reference_starts_at_liftoff_and_ends_at_landing():
    gait = _fixed_gait(1, 2.1)  # 0.035 cycles per frame: frame 14 at phase 0.49, frame 15 at 0.525
    base_pos = torch.tensor([[0.0, 0.0, 0.295]])
    quat = torch.tensor([[0.0, 0.0, 0.0, 1.0]])
    hips = G.hip_positions(base_pos, quat)
    torch.testing.assert_close(hips[0, :, :2], torch.tensor(G.HIP_OFFSETS_BODY)[:, :2])
    feet = hips.clone()
    feet[..., 2] = G.FOOT_RADIUS
    gait.reset(foot_pos=feet)
    v = torch.zeros(1, 3)
    v_cmd = torch.zeros(1, 2)
    ref = gait.swing_reference(hips, v, v_cmd)
    # FR/RL start their swing at t = 0: the reference is the latched lift-off point
    torch.testing.assert_close(ref[0, 1], feet[0, 1])
    # run FR's swing to its last frame: the reference approaches the landing point under the hip (v = 0)
    for _ in range(14):
        gait.advance(DT)
    assert gait.swing[0, 1]
    s = float(gait.progress[0, 1])
    ref = gait.swing_reference(hips, v, v_cmd)
    landing = gait.landing_points(hips, v, v_cmd)
    torch.testing.assert_close(landing[0, 1], torch.tensor([0.1934, -0.142, G.FOOT_RADIUS]))
    torch.testing.assert_close(ref[0, 1], G.quadratic_swing(feet[0, 1], landing[0, 1], torch.tensor(s), 0.08))
    # next frame FR touches down and FL lifts off: latching stores FL's current position
    ev = gait.advance(DT)
    assert ev.touched_down[0, 1] and ev.lifted[0, 0]
    moved = feet + torch.tensor([0.05, 0.0, 0.0])
    gait.latch_liftoff(moved, ev.lifted)
    torch.testing.assert_close(gait.liftoff_pos[0, 0], moved[0, 0])
    torch.testing.assert_close(gait.liftoff_pos[0, 1], feet[0, 1])


def test_state_dict_round_trip():
    a = G.TrotGait(8, generator=torch.Generator().manual_seed(1))
    for _ in range(7):
        a.advance(DT)
    b = G.TrotGait(8, generator=torch.Generator().manual_seed(2))
    b.load_state_dict(a.state_dict())
    for _ in range(5):
        a.advance(DT)
        b.advance(DT)
    assert torch.equal(a.phase, b.phase) and torch.equal(a.freq, b.freq)
    with pytest.raises(ValueError, match="shape"):
        G.TrotGait(4).load_state_dict(a.state_dict())


def test_rejects_time_steps_that_skip_phases():
    with pytest.raises(ValueError, match="skips"):
        G.TrotGait(2).advance(0.25)  # 0.25 s x 2.5 Hz = 0.625 cycles > the 0.5 swing
    with pytest.raises(ValueError, match="swing_ratio"):
        G.TrotGait(2, swing_ratio=1.0)
