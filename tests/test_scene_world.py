# SPDX-License-Identifier: Apache-2.0
"""Every committed scene builds into a swarm world, spawns its robot count and steps 1 s without NaN."""

from pathlib import Path

import numpy as np
import pytest

from warpswarm.world import SwarmWorld, WorldError

SCENES = sorted((Path(__file__).resolve().parents[1] / "scenes").glob("*.usda"))


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_scene_builds_spawns_and_steps(path):
    from warpswarm.scenes.usd import load_scene

    scene = load_scene(path)
    # The maze's default is its 512-robot experiment; on the 2-core CI machine the physics smoke test uses the
    # paper's smallest maze swarm (128). Spawning all 512 is covered by tests/test_scenes.py.
    n = min(scene.default_robots, 128)
    world = SwarmWorld(scene, robots_per_env=n, device="cpu", seed=1)
    assert world.n_robots == n
    pos = world.robot_state.pos.numpy()
    assert np.isfinite(pos).all()
    # spawns are at least the minimum spacing apart
    d = np.linalg.norm(pos[:, None, :2] - pos[None, :, :2], axis=-1) + np.eye(n) * 1e3
    assert d.min() >= 0.7 - 1e-4
    for _ in range(60):
        world.step()
    state = world.robot_state
    for arr in (state.pos, state.quat, state.lin_vel, state.leg_q, state.leg_qd):
        assert np.isfinite(arr.numpy()).all()
    assert not world.turned_over().any()


def test_too_many_robots_for_a_scene_fails_clearly():
    if not SCENES:
        pytest.skip("no committed scenes")
    from warpswarm.scenes.usd import load_scene

    scene = load_scene(SCENES[0])
    with pytest.raises(WorldError, match="at most"):
        SwarmWorld(scene, robots_per_env=scene.max_robots + 1, device="cpu")
