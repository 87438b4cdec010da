# SPDX-License-Identifier: Apache-2.0
"""`--finished walk-on`: robots that finished walk on past the finish line instead of standing on it."""

import numpy as np
import pytest
import torch

from warpswarm.baselines import ControllerDriver
from warpswarm.evaluate import EvalError, evaluate, run_episode
from warpswarm.world import WALK_ON_DISTANCE, SwarmWorld


def _world():
    from warpswarm.scenes import find_scene, load_scene

    return SwarmWorld(load_scene(find_scene("position_exchange")), robots_per_env=4, device="cpu")


@pytest.fixture(scope="module")
def world():
    return _world()


def _standing_still(inp):
    """A controller that commands every robot to stand (so any motion command comes from the walk-on rule)."""
    return np.zeros((inp.pos.shape[0], 2)), inp.yaw


def test_walk_on_moves_the_goal_far_along_the_course(world):
    before = world.goal_xy.copy()
    course = world.episodes[0].target_dir
    xy = world.robot_state.pos.numpy()[:, :2].astype(np.float64)
    try:
        world.walk_on(np.array([True, False, True, False]))
        np.testing.assert_allclose(world.goal_xy[[0, 2]], xy[[0, 2]] + WALK_ON_DISTANCE * course[[0, 2]])
        np.testing.assert_array_equal(world.goal_xy[[1, 3]], before[[1, 3]])
        # the device copy the drivers read is refreshed too
        np.testing.assert_allclose(world.goal_xy_wp.numpy(), world.goal_xy.astype(np.float32))
        # the course is where the robot was heading: toward its original goal
        ahead = before[0] - world.spawn_xy[0]
        assert np.dot(ahead / np.linalg.norm(ahead), course[0]) > 0.999
    finally:
        world.goal_xy[:] = before
        world._sync_targets()


def test_finished_robots_are_commanded_straight_on_whatever_the_navigator_says(world):
    driver = ControllerDriver(world, _standing_still, loco=None)
    driver.finished = torch.tensor([True, False, False, False])
    driver.act()  # frame 0: a navigation step
    speed = driver.cmd_vel_yaw.norm(dim=-1)
    assert speed[0] == pytest.approx(float(driver.max_speed[0]), rel=1e-5)  # far from its goal: full speed
    assert torch.all(speed[1:] == 0.0)
    tv = driver.target_velocity()[0]
    assert float(driver.cmd_heading[0]) == pytest.approx(float(torch.atan2(tv[1], tv[0])), abs=1e-6)
    # the driver's snapshot state keeps which robots walk on
    state = driver.state_dict()
    other = ControllerDriver(world, _standing_still, loco=None)
    other.load_state_dict(state)
    assert torch.equal(other.finished, driver.finished)


@pytest.mark.parametrize("walk_on", [True, False])
def test_a_robot_that_reaches_its_goal_walks_on_only_when_asked(monkeypatch, walk_on):
    world = _world()
    calls = {"n": 0}

    def reached_goal(self):  # robot 1 is in its goal region from the 5th frame on
        calls["n"] += 1
        return np.array([False, calls["n"] >= 5, False, False])

    monkeypatch.setattr(SwarmWorld, "reached_goal", reached_goal)
    before = world.goal_xy.copy()
    driver = ControllerDriver(world, _standing_still, loco=None)
    metrics = run_episode(world, driver, 12, progress=False, walk_on=walk_on)
    assert metrics[0].summary(metrics[0].proximity())["outcomes"]["success"] == 1
    if walk_on:
        assert driver.finished.tolist() == [False, True, False, False]
        assert np.linalg.norm(world.goal_xy[1] - before[1]) > 0.9 * WALK_ON_DISTANCE
        assert float(driver.cmd_vel_yaw[1].norm()) > 0.5  # walking on, where the controller says stand
    else:
        assert driver.finished is None
        np.testing.assert_array_equal(world.goal_xy, before)
        assert float(driver.cmd_vel_yaw[1].norm()) == 0.0
    np.testing.assert_array_equal(world.goal_xy[[0, 2, 3]], before[[0, 2, 3]])


def test_unknown_finished_mode_is_refused():
    with pytest.raises(EvalError, match="finished mode"):
        evaluate("position_exchange", 4, controller="straight", finished="hover", device="cpu")
