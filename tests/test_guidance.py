# SPDX-License-Identifier: Apache-2.0
"""Geodesic target guidance (warpswarm.guidance): shortest paths round walls, blocked-line test, trainer wiring."""

import math

import numpy as np
import pytest
import torch

from warpswarm.guidance import GeodesicGuide, shortest_path_field


def test_shortest_paths_go_round_a_wall_and_stop_at_unreachable_cells():
    free = np.ones((40, 40), dtype=bool)
    free[20, 5:] = False  # a wall with a way round at small j
    free[30:, 30] = False
    free[30:35, 30:] = False  # a pocket closed off
    free[35:, 31:] = True
    free[34, 31:] = False
    source = np.zeros_like(free)
    source[0, :] = True
    dist, parent = shortest_path_field(free, source)
    assert dist[0, 10] == 0 and parent[0, 10] == -1
    assert math.isclose(dist[10, 10], 10.0)  # straight up, nothing in the way
    # below the wall: round its end at j < 5 (about hypot(26, 4) + 20 cells), well above the straight 25
    assert 44 < dist[25, 30] < 50
    assert np.isinf(dist[38, 38]) and parent[38, 38] == -1
    # following the parents from below the wall reaches a source without crossing a blocked cell
    k, steps = 25 * 40 + 30, 0
    while parent.reshape(-1)[k] >= 0:
        k = parent.reshape(-1)[k]
        assert free.reshape(-1)[k]
        steps += 1
    assert k // 40 == 0 and steps < 200


def _fence_guide(**kwargs):
    from warpswarm.scenes import find_scene
    from warpswarm.scenes.usd import load_scene

    scene = load_scene(find_scene("circular_fence"))
    guide = GeodesicGuide([scene], 4, "cpu", **kwargs)
    guide.set_groups(np.zeros(4, dtype=np.int64))
    return guide


def test_blocked_robots_are_led_to_the_nearer_exit_and_clear_ones_keep_their_target():
    guide = _fence_guide()
    # between the exits (at y = +-2.95, x = 5.1) just below and above the centre line; in line with the upper exit;
    # in the middle with the fence ahead
    xy = torch.tensor([[4.3, -0.6], [4.3, 0.6], [3.5, 2.95], [0.0, -0.3]])
    straight = torch.tensor([[0.8, 0.0]] * 4)
    goal = torch.stack([torch.full((4,), 9.0), xy[:, 1]], dim=-1)
    tv = guide.target_velocity(xy, straight, goal)
    torch.testing.assert_close(tv.norm(dim=-1), straight.norm(dim=-1))  # the speed stays
    assert tv[0, 1] < -0.4 and tv[1, 1] > 0.4  # sideways, toward the nearer exit
    torch.testing.assert_close(tv[2], straight[2])  # its straight line runs through the exit
    assert tv[3, 1] < 0 and tv[3, 0] > 0  # from the middle: forward and to the lower exit
    # with the goal before the fence nothing blocks the line
    near = xy.clone()
    near[:, 0] += 0.5
    torch.testing.assert_close(guide.target_velocity(xy, straight, near)[3], straight[3])


def test_committed_robots_keep_the_side_they_walk_round():
    guide = _fence_guide()
    # facing the fence between the exits, below the centre line (the shortest path turns ~70 degrees off the
    # straight line; twice); beside the lower exit (it turns ~20 degrees); in line with the upper exit (clear line)
    xy = torch.tensor([[4.6, -0.6], [4.6, -0.6], [3.5, -4.0], [3.5, 2.95]])
    straight = torch.tensor([[0.8, 0.0]] * 4)
    goal = torch.stack([torch.full((4,), 9.0), xy[:, 1]], dim=-1)
    nearer = guide.target_velocity(xy, straight, goal)
    # walking down (the nearer exit's side); the others walking up faster than commit_speed
    vel = torch.tensor([[0.0, -0.5], [0.0, 0.5], [0.0, -0.5], [0.0, -0.5]])
    tv = guide.target_velocity(xy, straight, goal, vel)
    torch.testing.assert_close(tv[0], nearer[0])
    torch.testing.assert_close(tv[1], nearer[1] * torch.tensor([1.0, -1.0]))  # mirrored about the straight line
    assert tv[1, 1] > 0.4
    torch.testing.assert_close(tv[2], nearer[2])  # beside an exit the other way round is not offered
    assert nearer[2, 1] > 0.1
    torch.testing.assert_close(tv[3], straight[3])  # unguided robots keep the straight target whatever they do
    slow = guide.target_velocity(xy, straight, goal, torch.tensor([[0.0, 0.05]] * 4))
    torch.testing.assert_close(slow, nearer)  # below commit_speed the nearer side stands
    everywhere = _fence_guide(commit_angle=0.0)  # wherever guided: beside the exit too
    assert everywhere.target_velocity(xy, straight, goal, vel)[2, 1] < -0.1


def test_right_hand_robots_that_walk_neither_way_go_round_on_their_right():
    guide = _fence_guide()
    # facing the fence between the exits above and below the centre line (the shortest paths turn ~70 degrees left
    # and right); beside the lower exit (it turns ~20 degrees left)
    xy = torch.tensor([[4.6, 0.6], [4.6, -0.6], [3.5, -4.0], [4.6, 0.6]])
    straight = torch.tensor([[0.8, 0.0]] * 4)
    goal = torch.stack([torch.full((4,), 9.0), xy[:, 1]], dim=-1)
    nearer = guide.target_velocity(xy, straight, goal)
    assert nearer[0, 1] > 0.4 and nearer[1, 1] < -0.4 and nearer[2, 1] > 0.1
    # standing (the first three), or already walking left faster than commit_speed (the last)
    vel = torch.tensor([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.5]])
    tv = guide.target_velocity(xy, straight, goal, vel, keep_right=True)
    torch.testing.assert_close(tv[0], nearer[0] * torch.tensor([1.0, -1.0]))  # the right (-y) side instead
    torch.testing.assert_close(tv[1], nearer[1])  # the shortest path already goes right
    torch.testing.assert_close(tv[2], nearer[2])  # beside an exit: not head-on, the nearer side stands
    torch.testing.assert_close(tv[3], nearer[3])  # committed to the left
    torch.testing.assert_close(guide.target_velocity(xy, straight, goal, vel), nearer)  # committed: no tie-break


def test_robots_outside_the_grid_or_without_a_scene_keep_the_straight_target():
    guide = _fence_guide()
    xy = torch.tensor([[60.0, 0.0], [0.0, 0.0]])
    straight = torch.tensor([[1.0, 0.0], [1.0, 0.0]])
    guide.field = torch.tensor([0, -1])
    tv = guide.target_velocity(xy, straight, xy + torch.tensor([10.0, 0.0]))
    torch.testing.assert_close(tv, straight)


@pytest.mark.parametrize("guidance, inflate", [("geodesic", 0.2), ("committed", 0.5), ("right_hand", 0.2)])
def test_trainer_guides_the_loss_target_only(guidance, inflate):
    from warpswarm.config import NavTrainConfig
    from warpswarm.nav_train import NavTrainer, build_scenes

    cfg = NavTrainConfig(envs=1, robots_per_env=4, opt_steps=2, sim_steps_per_opt_step=8, scene="fence_exit_radial",
                         target_guidance=guidance, target_guidance_inflate=inflate)
    trainer = NavTrainer(cfg, build_scenes(cfg.scene, cfg.envs), "cpu")
    assert trainer.guide.inflate == inflate  # --target-guidance-inflate reaches the guide
    _, obs = trainer.driver.nav_inputs()
    straight = trainer.driver.target_velocity()
    guided = trainer.guide.target_velocity(trainer.driver.robot.pos[:, :2], straight, trainer.driver.goal_xy)
    assert (guided - straight).abs().amax() > 0.1  # the radial fence is in the way of some robots at the start
    # the observation's target-velocity entries are the straight target's (policy frame), not the guided one's
    from warpswarm.policies import nav_observation, quat_rotate_inverse

    r = trainer.driver.robot
    up = quat_rotate_inverse(r.quat, torch.tensor([0.0, 0.0, 1.0]).expand(r.quat.shape[0], 3))
    again = nav_observation(straight, trainer.driver.max_speed, r.lin_vel, r.yaw, r.ang_vel_body[:, 2], up)
    torch.testing.assert_close(obs, again)
    m = trainer.train_step()
    assert 0.0 < m["rate/guided_target"] <= 1.0 and np.isfinite(m["loss/total"])


def test_config_rejects_a_negative_guide_inflate():
    from warpswarm.config import NavTrainConfig

    with pytest.raises(ValueError, match="target_guidance_inflate"):
        NavTrainConfig(target_guidance="committed", target_guidance_inflate=-0.1)


def test_cli_draws_the_guided_targets_and_rejects_an_unknown_scene(tmp_path, capsys):
    from warpswarm.guidance import main

    out = tmp_path / "guide.png"
    assert main(["--scene", "circular_fence", "--n", "24", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    printed = capsys.readouterr().out
    guided = int(printed.split(" of ")[0])
    assert 0 < guided < 24
    bad = tmp_path / "bad.png"
    assert main(["--scene", "no_such_scene", "--out", str(bad)]) == 2
    assert not bad.exists() and "unknown scene" in capsys.readouterr().err
