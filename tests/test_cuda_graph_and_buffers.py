# SPDX-License-Identifier: Apache-2.0
"""The locomotion step as a CUDA graph (GPU only; the CPU runs it eagerly) and MuJoCo-Warp's constraint-buffer load
(on every device; None on MuJoCo's C engine). GPU cases skip where Warp sees no CUDA device."""

import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

needs_cuda = pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")


@pytest.mark.gpu
@needs_cuda
def test_locomotion_graph_gives_the_eager_targets(tmp_path):
    import json

    import check_loco_graph

    out = tmp_path / "graph.json"
    assert check_loco_graph.main(["--envs", "2", "--n", "6", "--frames", "24", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["max_abs_target_difference_rad"] <= 1e-5


@pytest.mark.slow
def test_constraint_load_sees_a_buffer_too_small(device):
    """MuJoCo-Warp (on Warp's CPU too): two standing robots need 12 constraint rows each; a buffer of 4 per robot
    overflows (and the robots sink, needing ever more rows)."""
    from warpswarm.world import SwarmWorld

    kw = {"n_envs": 1, "robots_per_env": 2, "device": device, "seed": 0, "backend": "mujoco_warp"}
    roomy, tight = SwarmWorld([None], **kw), SwarmWorld([None], njmax_per_robot=4, **kw)
    for w in (roomy, tight):
        for _ in range(10):  # the robots spawn above the ground and touch it at the 4th step
            w.step()
    ok, full = roomy.constraint_load(), tight.constraint_load()
    assert ok["njmax"] == 432 and 0 < ok["nefc_peak"][0] <= 48 and not ok["overflow"].any()
    assert full["njmax"] == 8 and full["nefc_peak"][0] > 8 and full["overflow"].all()
    again = tight.constraint_load()  # the first read reset the period
    assert again["nefc_peak"][0] == 0 and not again["overflow"].any()


def test_constraint_load_is_none_on_the_c_engine():
    from warpswarm.world import SwarmWorld

    w = SwarmWorld([None], n_envs=1, robots_per_env=1, device="cpu", seed=0)
    assert w.backend == "mujoco_cpu" and w.constraint_load() is None and w.njmax is None


@pytest.mark.parametrize("engine", ["auto", "mujoco_cpu", "mujoco_warp"])
def test_sim_solver_setting_picks_the_engine(engine):
    """--sim.solver reaches the world (it was once dropped by SimConfig.world_kwargs, so every CPU run used the C
    engine whatever it asked for); auto is the C engine on the CPU."""
    from warpswarm.config import NavTrainConfig, parse_config
    from warpswarm.world import SwarmWorld

    cfg = parse_config(NavTrainConfig, ["--sim.solver", engine])
    w = SwarmWorld([None], n_envs=1, robots_per_env=1, device="cpu", seed=0, **cfg.sim.world_kwargs())
    assert w.backend == ("mujoco_cpu" if engine == "auto" else engine)
    assert (w.constraint_load() is None) == (w.backend == "mujoco_cpu")


def test_driver_runs_the_loco_step_eagerly_on_the_cpu():
    """use_cuda_graph is on by default and has no effect on the CPU: the targets come from the eager policy."""
    import torch

    from warpswarm.rollout import PolicyDriver
    from warpswarm.world import SwarmWorld

    w = SwarmWorld([None], n_envs=1, robots_per_env=2, device="cpu", seed=0)
    driver = PolicyDriver.from_checkpoints(w)
    assert driver.use_cuda_graph
    with torch.no_grad():
        expected = driver.loco.joint_targets(driver.loco(driver.loco_inputs()))
    driver.locomotion_step()
    assert driver._loco_graph is None
    np.testing.assert_allclose(w.leg_targets.numpy(), expected.numpy(), atol=1e-6)


@pytest.mark.parametrize("scene", ["fence_exit_radial", "position_exchange", None])
def test_target_velocity_follows_the_episode_rule_across_resets(scene):
    """PolicyDriver.target_velocity (on the device, from the world's goal arrays) against the scenes' own numpy
    rule, Episode.target_direction, times min(distance to the goal, maximum speed); flat ground heads for the goal."""
    from warpswarm.nav_train import build_scenes
    from warpswarm.rollout import PolicyDriver
    from warpswarm.world import SwarmWorld

    w = SwarmWorld(build_scenes(scene, 1) if scene else [None], n_envs=1, robots_per_env=6, device="cpu", seed=0)
    driver = PolicyDriver(w)
    for _ in range(3):
        # knock the robots sideways first, so a fixed direction and the one toward the goal differ
        w.push(np.tile([0.0, 1.0, 0.0], (w.n_robots, 1)))
        for _ in range(20):
            w.step()
        xy = w.robot_state.pos.numpy()[:, :2].astype(np.float64)
        delta = w.goal_xy - xy
        dist = np.linalg.norm(delta, axis=1)
        ep = w.episodes[0]
        direction = ep.target_direction(xy) if ep is not None else delta / dist[:, None]
        expected = direction * np.minimum(dist, driver.max_speed.numpy())[:, None]
        np.testing.assert_allclose(driver.target_velocity().numpy(), expected, atol=1e-5)
        w.reset_robots(np.array([0, 3]))
