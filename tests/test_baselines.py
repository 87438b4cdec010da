# SPDX-License-Identifier: Apache-2.0
"""Baseline controllers on a short CPU episode, the flocking terms on scripted states, and the eval CLI."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch
import pytest

from warpswarm.baselines import (
    CONTROLLERS,
    ControllerDriver,
    ControllerInput,
    DepthBinController,
    FlockingConfig,
    FlockingController,
    make_controller,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def world():
    from warpswarm.scenes import find_scene, load_scene
    from warpswarm.world import SwarmWorld

    return SwarmWorld(load_scene(find_scene("position_exchange")), robots_per_env=4, device="cpu")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_episode_on_cpu(world, name):
    from warpswarm.evaluate import record_episode

    driver = ControllerDriver(world, make_controller(name, world), loco=None)
    record = record_episode(world, driver, 60, progress=False)  # 1 s of sim, robots stand (no loco policy)
    assert record.pos.shape == (60, 4, 2) and np.isfinite(record.pos).all()
    assert driver.last_velocity.shape == (4, 2) and np.isfinite(driver.last_velocity).all()
    for cmd in (driver.cmd_vel_yaw, driver.cmd_heading, driver.cmd_yaw_rate):
        assert cmd.shape[0] == 4 and bool(cmd.isfinite().all())
    speed = np.linalg.norm(driver.last_velocity, axis=1)
    assert np.all(speed <= driver.max_speed.numpy() + 1e-6)
    assert np.all(speed > 0.0)  # every robot is far from its goal and commanded to move


def _input(pos, vel=None, target=None, depth=None):
    pos = np.asarray(pos, dtype=float)
    n = pos.shape[0]
    return ControllerInput(pos=np.c_[pos, np.full(n, 0.3)], vel=np.zeros((n, 2)) if vel is None else vel,
                           yaw=np.zeros(n), target_vel=np.zeros((n, 2)) if target is None else target,
                           max_speed=np.ones(n), robot_env=np.zeros(n, dtype=int), active=np.ones(n, dtype=bool),
                           depth=depth)


def test_flocking_separation_pushes_close_robots_apart():
    ctrl = FlockingController([np.zeros((0, 3))], [np.zeros((0, 5))], FlockingConfig(cohesion=0.0, alignment=0.0))
    v, _ = ctrl(_input([[0.0, 0.0], [0.8, 0.0]]))
    assert v[0, 0] < -0.1 and v[1, 0] > 0.1 and np.allclose(v[:, 1], 0.0)
    far, _ = ctrl(_input([[0.0, 0.0], [5.0, 0.0]]))
    np.testing.assert_allclose(far, 0.0)
    # cohesion alone pulls neighbours together; robots of other environments are ignored
    coh = FlockingController([np.zeros((0, 3))] * 2, [np.zeros((0, 5))] * 2,
                             FlockingConfig(separation=0.0, alignment=0.0, cohesion=0.5))
    inp = _input([[0.0, 0.0], [2.0, 0.0]])
    v, _ = coh(inp)
    assert v[0, 0] > 0 and v[1, 0] < 0
    inp.robot_env = np.array([0, 1])
    np.testing.assert_allclose(coh(inp)[0], 0.0)


def test_flocking_obstacle_repulsion():
    ctrl = FlockingController([np.array([[1.0, 0.0, 0.3]])], [np.zeros((0, 5))])
    v, _ = ctrl(_input([[0.0, 0.0]], target=np.array([[0.0, 0.0]])))
    assert v[0, 0] < -0.05 and abs(v[0, 1]) < 1e-9


def test_depth_bins_repulsion_direction():
    ctrl = DepthBinController()
    depth = np.full((1, 12, 16), 10.0)
    depth[0, :6, :4] = 0.8  # something close on the left (columns 0..3 look left), above the ground
    v, heading = ctrl(_input([[0.0, 0.0]], target=np.array([[1.0, 0.0]]), depth=depth))
    assert v[0, 1] < -0.05  # pushed to the right
    assert heading[0] == pytest.approx(0.0)
    # ground hits (lower rows at their ground distance) do not repel
    rng, _ = ctrl.bin_ranges(np.full((1, 12, 16), 10.0), np.array([0.3]))
    assert np.isinf(rng).all()
    ground = np.full((1, 12, 16), 10.0)
    ground[0, 11, :] = 0.34 / ((2 * 11.5 / 12 - 1.0) * np.tan(np.radians(29.0)))  # where row 11 meets the ground
    rng, _ = ctrl.bin_ranges(ground, np.array([0.3]))
    assert np.isinf(rng).all()


def test_eval_cli_writes_json_and_png(tmp_path):
    out_json, out_png = tmp_path / "eval.json", tmp_path / "eval.png"
    cmd = [sys.executable, str(ROOT / "train" / "eval.py"), "--scene", "position_exchange", "--n", "4",
           "--controller", "flocking", "--seconds", "1", "--json", str(out_json), "--plot", str(out_png),
           "--device", "cpu", "--no-progress", "--substeps", "2", "--max-speed", "1.25"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(out_json.read_text())
    assert report["config"]["scene"] == "position_exchange" and report["config"]["robots"] == 4
    assert report["config"]["substeps"] == 2  # named in the result when not the default 4
    assert report["config"]["max_speed"] == 1.25
    seed0 = report["per_seed"][0]
    assert seed0["frames"] == 60 and sum(seed0["outcomes"].values()) == 4
    assert out_png.stat().st_size > 1000 and out_png.read_bytes()[:4] == b"\x89PNG"
    assert not list(tmp_path.glob("*.tmp*"))


@pytest.mark.parametrize("args, message", [
    (["--scene", "no_such_scene", "--n", "4"], "unknown scene"),
    (["--scene", "position_exchange", "--n", "4", "--controller", "nope"], "unknown controller"),
    (["--scene", "position_exchange", "--n", "999"], "at most"),
    (["--scene", "position_exchange", "--n", "4", "--policy", "/nonexistent/nav.pt"], "no checkpoint"),
    (["--scene", "position_exchange", "--n", "4", "--substeps", "0"], "substeps must be >= 1"),
    (["--scene", "position_exchange", "--n", "4", "--max-speed", "0"], "max speed must be positive"),
])
def test_eval_fails_cleanly(tmp_path, args, message, capsys):
    from warpswarm.evaluate import main

    out_json, out_png = tmp_path / "eval.json", tmp_path / "eval.png"
    rc = main([*args, "--json", str(out_json), "--plot", str(out_png), "--device", "cpu", "--no-progress"])
    assert rc == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_geodesic_controller_walks_round_a_wall_met_head_on():
    """The privileged reference: a robot whose straight line to its goal meets the circular fence between the exits
    is sent along the wall (its command turns away from the straight target by more than 30 degrees), while one whose
    line runs through an exit keeps the straight target; flocking gets the guided target too."""
    import dataclasses

    from warpswarm.baselines import GeodesicController, StraightController
    from warpswarm.scenes import find_scene, load_scene
    from warpswarm.world import SwarmWorld

    w = SwarmWorld(load_scene(find_scene("circular_fence")), robots_per_env=2, device="cpu")
    ctrl = make_controller("geodesic", w)
    assert isinstance(ctrl, GeodesicController) and isinstance(ctrl.inner, StraightController)
    assert isinstance(make_controller("geodesic_flocking", w).inner, FlockingController)
    w.group[:] = 0
    pos = np.array([[3.0, 0.0, 0.3], [3.0, -2.9, 0.3]])  # line blocked between the exits / through the -30 deg exit
    target = np.array([[1.0, 0.0], [1.0, 0.0]])
    inp = ControllerInput(pos=pos, vel=np.zeros((2, 2)), yaw=np.zeros(2), target_vel=target,
                          max_speed=np.ones(2), robot_env=np.zeros(2, dtype=int), active=np.ones(2, dtype=bool),
                          goal_xy=np.array([[8.0, 0.0], [8.0, -2.9]]))
    v, heading = ctrl(inp)
    turn = np.degrees(np.abs(np.arctan2(v[:, 1], v[:, 0])))
    assert turn[0] > 30.0 and turn[1] < 1.0, turn
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="goal"):
        ctrl(dataclasses.replace(inp, goal_xy=None))


def test_guided_policy_driver_feeds_the_policy_the_way_round():
    """The privileged policy reference: the navigation policy's target velocity (its observation's goal part) turns
    along the wall for a robot aimed between the exits and stays straight for one aimed through an exit, at the
    same speed; without a navigation policy it refuses."""
    from warpswarm.baselines import GuidedPolicyDriver
    from warpswarm.checkpoints import load_nav_policy
    from warpswarm.rollout import PolicyDriver
    from warpswarm.scenes import find_scene, load_scene
    from warpswarm.world import SwarmWorld

    w = SwarmWorld(load_scene(find_scene("circular_fence")), robots_per_env=2, device="cpu", seed=0)
    w.reset_robots(np.array([0, 1]), xy=np.array([[3.0, 0.0], [3.0, -2.9]]), yaw=np.zeros(2))
    w.goal_xy[:] = [[8.5, 0.0], [8.5, -2.9]]  # straight ahead: between the exits / through the -30 deg exit
    w._sync_targets()
    nav = load_nav_policy("default")
    straight = PolicyDriver(w, nav=nav).target_velocity()
    guided_driver = GuidedPolicyDriver(w, nav=nav)
    guided = guided_driver.target_velocity()
    g = guided.numpy()
    turn = np.degrees(np.abs(np.arctan2(g[:, 1], g[:, 0])))
    assert turn[0] > 30.0 and turn[1] < 1.0, turn
    np.testing.assert_allclose(guided.norm(dim=1).numpy(), straight.norm(dim=1).numpy(), atol=1e-5)
    depth, obs = guided_driver.nav_inputs()
    _, obs_straight = PolicyDriver(w, nav=nav).nav_inputs()
    assert not torch.allclose(obs[0], obs_straight[0]) and torch.allclose(obs[1], obs_straight[1])
    # a wider guide keeps its paths further from the fence: more cells blocked, and the robot aimed between the exits
    # still guided the same way round
    wide = GuidedPolicyDriver(w, nav=nav, inflate=0.5)
    assert guided_driver.guide.inflate == 0.2 and wide.guide.inflate == 0.5
    assert int(wide.guide.blocked.sum()) > int(guided_driver.guide.blocked.sum())
    assert np.sign(wide.target_velocity().numpy()[0, 1]) == np.sign(g[0, 1])
    with pytest.raises(ValueError, match="navigation policy"):
        GuidedPolicyDriver(w, nav=None)


def test_queue_controller_stops_behind_the_robot_ahead():
    """Queueing: a robot with another 0.5 m straight ahead stops, one with it 1.1 m ahead walks at (1.1 - 0.75) / 0.75
    of full speed (the linear ramp from 1.5 m to 0.75 m), the leader and a robot with its neighbour beside it
    (outside the cone) walk at full speed; a finished robot is neither commanded nor waited for."""
    from warpswarm.baselines import QueueController

    pos = np.array([[0.0, 0.0, 0.3], [0.5, 0.0, 0.3], [1.6, 0.0, 0.3], [0.5, 3.0, 0.3], [0.5, 3.8, 0.3],
                    [5.0, 5.0, 0.3], [5.6, 5.0, 0.3]])
    n = len(pos)
    active = np.ones(n, dtype=bool)
    active[6] = False
    inp = ControllerInput(pos=pos, vel=np.zeros((n, 2)), yaw=np.zeros(n), target_vel=np.tile([1.0, 0.0], (n, 1)),
                          max_speed=np.ones(n), robot_env=np.zeros(n, dtype=int), active=active)
    v, heading = QueueController()(inp)
    np.testing.assert_allclose(v[:, 0], [0.0, (1.1 - 0.75) / 0.75, 1.0, 1.0, 1.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(v[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(heading, 0.0, atol=1e-12)
