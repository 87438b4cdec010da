# SPDX-License-Identifier: Apache-2.0
"""The swarm world on the CPU path (MuJoCo's C engine through Newton's SolverMuJoCo)."""

import math

import numpy as np
import pytest

from warpswarm.world import JOINT_NAMES, STANCE_HEIGHT, STANCE_Q, SwarmWorld, WorldError


@pytest.fixture(scope="module")
def swarm96():
    return SwarmWorld(None, robots_per_env=96, device="cpu", backend="mujoco_cpu")


def test_joint_order_and_model_layout(swarm96):
    assert JOINT_NAMES[:3] == ("FL_hip", "FL_thigh", "FL_calf") and JOINT_NAMES[-1] == "RR_calf"
    lay = swarm96.layout
    assert lay.n_robots == 96 and lay.bodies_per_robot == 17
    assert lay.coords_per_robot == 19 and lay.dofs_per_robot == 18
    labels = swarm96.model.joint_label
    # leg joints of robot 5 appear in warpswarm's joint order
    per_robot = len(labels) // 96
    names = [lbl.rsplit("/", 1)[-1] for lbl in labels[5 * per_robot:6 * per_robot]]
    leg = [n.removesuffix("_joint") for n in names if n.endswith("_joint") and not n.endswith("_foot_joint")]
    assert tuple(leg) == JOINT_NAMES


def test_96_robots_stand_for_10_s(swarm96):
    heights = []
    for f in range(600):
        swarm96.step()
        if f >= 60 and f % 20 == 0:
            heights.append(swarm96.robot_state.pos.numpy()[:, 2])
    heights = np.array(heights)
    assert np.isfinite(heights).all()
    assert np.abs(heights - STANCE_HEIGHT).max() < 0.02
    assert not swarm96.turned_over().any()
    np.testing.assert_allclose(swarm96.robot_state.leg_q.numpy(), np.tile(STANCE_Q, (96, 1)), atol=0.15)


def test_two_robots_driven_into_each_other_separate():
    world = SwarmWorld(None, robots_per_env=2, device="cpu", grid_spacing=1.2)
    world.reset_robots(np.array([0, 1]), xy=np.array([[0.0, 0.0], [1.2, 0.0]]), yaw=np.array([0.0, math.pi]))
    qd = world.state.joint_qd.numpy().reshape(2, 18)
    qd[0, 0], qd[1, 0] = 1.5, -1.5  # 3 m/s closing speed, head on
    world.state.joint_qd.assign(qd.reshape(-1))
    min_dist, gap = np.inf, []
    touched = False
    for _ in range(90):
        world.step()
        a, b, dist = world.robot_contacts()
        if dist.size:
            touched = True
            min_dist = min(min_dist, dist.min())
        p = world.robot_state.pos.numpy()
        gap.append(p[1, 0] - p[0, 0])
    gap = np.array(gap)
    assert touched, "the robots never touched"
    assert min_dist > -0.01, f"interpenetration {-min_dist:.4f} m beyond 1 cm"
    assert gap.min() > 0.5  # they never pass through each other (trunk+head length ~0.52 m)
    assert gap[-1] > gap.min() + 0.1  # pushed apart after the impact
    assert not world.turned_over().any()


def test_reset_single_robot_without_rebuild():
    world = SwarmWorld(None, robots_per_env=4, device="cpu")
    model = world.model
    for _ in range(30):
        world.step()
    before = world.robot_state.pos.numpy().copy()
    qd = world.state.joint_qd.numpy().reshape(4, 18)
    qd[2, :3] = [0.5, 0.2, 0.0]
    world.state.joint_qd.assign(qd.reshape(-1))
    world.reset_robots(np.array([2]))
    after = world.robot_state.pos.numpy()
    assert world.model is model
    np.testing.assert_allclose(after[[0, 1, 3]], before[[0, 1, 3]], atol=1e-6)
    np.testing.assert_allclose(after[2, :2], world.spawn_xy[2], atol=1e-5)
    assert world.state.joint_qd.numpy().reshape(4, 18)[2].max() == 0.0
    np.testing.assert_allclose(world.robot_state.leg_q.numpy()[2], STANCE_Q, atol=1e-6)
    for _ in range(60):
        world.step()
    assert abs(world.robot_state.pos.numpy()[2, 2] - STANCE_HEIGHT) < 0.02


def test_envs_are_laid_apart_and_do_not_interact():
    world = SwarmWorld(None, n_envs=2, robots_per_env=2, device="cpu")
    origin = world.layout.env_origin
    assert origin[1, 0] - origin[0, 0] > 20.0
    # environment-frame positions of env 1 match env 0 (same grid)
    pos = world.robot_state.pos.numpy()
    np.testing.assert_allclose(pos[2:, :2], pos[:2, :2], atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("gap_world", [0, 1])
def test_separate_worlds_with_different_scenes_collide_only_with_their_own(gap_world):
    """MuJoCo-Warp worlds (here on Warp's CPU) may hold different scenes: the static shapes are padded to one list
    per world, and a robot meets only its own world's obstacles. The same pose in both worlds: in front of the
    gap scene's cube (its trunk 0.2 m inside it) and in the open in the cylinder field; the gap scene first (the
    template world) and second."""
    from warpswarm.scenes import find_scene, load_scene

    names = ["cylinder_crossing", "cylinder_crossing"]
    names[gap_world] = "gap_0.5"
    scenes = [load_scene(find_scene(name)) for name in names]
    world = SwarmWorld(scenes, n_envs=2, robots_per_env=1, device="cpu", seed=0, backend="mujoco_warp",
                       layout="worlds")
    per_world = np.bincount(world.model.shape_world.numpy() + 1)[1:]
    assert per_world[0] == per_world[1]  # 2 boxes + 21 cylinders each, real or parked
    xy = np.array([[-1.2, 1.25], [-1.2, 1.25]])  # the cube spans x in [-1, 1], y in [0.25, 2.25]
    world.reset_robots(np.arange(2), xy=xy, yaw=np.zeros(2))
    for _ in range(30):
        world.step()
    pos = world.read_state().pos.numpy()
    open_world = 1 - gap_world
    assert pos[gap_world, 0] < -1.25  # pushed back out of the cube
    np.testing.assert_allclose(pos[open_world, :2], xy[open_world], atol=0.05)  # nothing there in its own world
    assert np.all(pos[:, 2] > 0.2)


def test_bad_requests_fail_clearly():
    with pytest.raises(WorldError, match="one world only"):
        SwarmWorld(None, n_envs=2, robots_per_env=2, device="cpu", backend="mujoco_cpu", layout="worlds")
    with pytest.raises(WorldError, match="unknown backend"):
        SwarmWorld(None, robots_per_env=2, device="cpu", backend="physx")
    with pytest.raises(WorldError, match="at least one"):
        SwarmWorld(None, robots_per_env=0, device="cpu")


def test_world_that_would_not_fit_in_memory_fails_before_the_build(monkeypatch):
    """A shared MuJoCo world whose pair tables exceed the available memory is refused up front, not OOM-killed."""
    import warpswarm.world as world_mod

    # estimate: base + bytes per pair x shapes^2, and it grows with the square of the shapes
    assert world_mod.setup_memory_estimate(0) == world_mod.SETUP_BASE_BYTES
    small, large = world_mod.setup_memory_estimate(3645), world_mod.setup_memory_estimate(14397)
    assert 1.0e9 < small < 3.0e9 and 15e9 < large < 25e9  # measured: 1.8 GB (128 maze robots), 20.2 GB (512)
    monkeypatch.setattr(world_mod, "available_memory", lambda: 0.4e9)
    with pytest.raises(WorldError, match=r"2 robots in one MuJoCo world need about 0\.5 GB.*0\.4 GB available"):
        SwarmWorld(None, robots_per_env=2, device="cpu")
    monkeypatch.setattr(world_mod, "available_memory", lambda: None)  # unknown: no refusal
    world = SwarmWorld(None, robots_per_env=2, device="cpu")
    assert world.n_robots == 2
