# SPDX-License-Identifier: Apache-2.0
"""The cornered passage of the behaviour comparison (scenes/cornered_passage.usda, benchmarks/behaviour.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scriptload import load_script

from warpswarm.scenes import SPAWN_CLEARANCE, SPAWN_SPACING, Box, find_scene, load_scene, scenes_dir

DT = 1.0 / 60.0
CORNER = (6.0, 0.0)  # where the centre lines of the two legs meet [m]
EXIT = (6.0, 5.0)  # centre of leg B's open end [m]


@pytest.fixture(scope="module")
def behaviour():
    return load_script("benchmarks/behaviour.py")


@pytest.fixture(scope="module")
def scene():
    return load_scene(find_scene("cornered_passage"))


def _segment(a, b, step: float = 0.05) -> np.ndarray:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    k = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    return a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)


# ---------------------------------------------------------------------------------------------------- the scene
def test_scene_figures(scene):
    assert scene.default_robots == scene.max_robots == 3
    assert scene.horizon == 30.0 and scene.target_speed == 1.0
    walls = [o for o in scene.obstacles if isinstance(o, Box)]
    assert len(walls) == len(scene.obstacles) == 5
    for wall in walls:  # every wall runs along x or along y: a 90 deg turn
        x, y, z, w = wall.quat
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        assert min(abs(math.sin(yaw)), abs(math.cos(yaw))) < 1e-6
    # clear width 1.8 m on both legs: 0.9 m from either centre line to the walls
    for probe in ((0.0, 0.0), (3.0, 0.0), (6.0, 3.0)):
        assert scene.clearance(np.array([probe]))[0] == pytest.approx(0.9, abs=0.02)


def test_three_robots_spawn_in_the_first_leg(scene):
    episode = scene.sample_episode(3, np.random.default_rng(0))
    xy = episode.spawn_xy
    assert episode.n_robots == 3
    inside_leg_a = (xy[:, 0] > -2.0) & (xy[:, 0] < 5.1) & (np.abs(xy[:, 1]) < 0.9)
    assert inside_leg_a.all()
    assert scene.clearance(xy).min() >= SPAWN_CLEARANCE
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + 10.0 * np.eye(3)
    assert d.min() >= SPAWN_SPACING
    assert np.allclose(episode.spawn_yaw, 0.0)  # facing down leg A
    assert scene.in_goal(episode.goal_xy, episode.group).all()
    assert not scene.in_goal(xy, episode.group).any()
    assert len({tuple(g) for g in episode.goal_xy}) == 3  # one goal point each: none waits on another


def test_goals_reachable_round_the_corner_not_in_a_straight_line(scene):
    episode = scene.sample_episode(3, np.random.default_rng(0))
    longest = 0.0
    for start, goal in zip(episode.spawn_xy, episode.goal_xy, strict=True):
        assert goal[1] > EXIT[1]  # past the exit of the second leg
        route = [start, CORNER, EXIT, goal]
        points = np.concatenate([_segment(a, b) for a, b in zip(route[:-1], route[1:])])
        assert scene.clearance(points).min() >= SPAWN_CLEARANCE  # a robot fits along the whole route
        longest = max(longest, sum(np.linalg.norm(np.subtract(b, a)) for a, b in zip(route[:-1], route[1:])))
        # the bee line crosses the inner corner's walls: the corner cannot be cut
        assert scene.clearance(_segment(start, goal)).min() == 0.0
    assert scene.horizon >= 1.5 * longest / scene.target_speed


def test_committed_file_matches_its_generator(scene):
    generators = load_script(scenes_dir() / "generate.py", "scene_generators")
    assert "cornered_passage" in generators.SCENES
    assert generators.SCENES["cornered_passage"]().allclose(scene)


def test_experiment_entry_and_table_ignore_behaviour_json(tmp_path):
    experiments = load_script("benchmarks/experiments.py")
    assert experiments.EXPERIMENTS["corner"] == [("3", "cornered_passage", 3, None)]
    agg = {"robots_mean": 3.0, "outcomes": {"success": 2, "timeout": 1, "turnover": 0}}
    (tmp_path / "3_ours.json").write_text(json.dumps({"aggregate": agg}))
    (tmp_path / "behaviour.json").write_text(json.dumps({"config": {}, "methods": {}}))
    lines = experiments.write_table(tmp_path).read_text().splitlines()
    assert len(lines) == 3 and lines[2].startswith("| 3 | ours | 3 | 2 / 1 / 0 |")


# ---------------------------------------------------------------------------------------------------- smoothness
def _walk(headings_per_window: np.ndarray, speed: float = 1.0, window: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """60 Hz positions of one robot walking at ``speed`` with heading ``headings_per_window[j]`` during window j."""
    per = int(round(window / DT))
    heading = np.repeat(headings_per_window, per)
    step = speed * DT * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    pos = np.concatenate([np.zeros((1, 2)), np.cumsum(step, axis=0)])
    return np.arange(len(pos)) * DT, pos[:, None, :]


def test_smoothness_straight_walk_is_zero(behaviour):
    t, pos = _walk(np.full(20, 0.7))
    assert behaviour.heading_change_rate(t, pos)[0] == pytest.approx(0.0, abs=1e-9)


def test_smoothness_zigzag_known_rate(behaviour):
    # +-45 deg legs of one window each: a 90 deg turn every 0.5 s = pi rad/s
    t, pos = _walk(np.tile([math.pi / 4, -math.pi / 4], 10))
    assert behaviour.heading_change_rate(t, pos, window=0.5)[0] == pytest.approx(math.pi, rel=1e-9)
    # the same path sampled twice as often still turns 90 deg per 0.5 s, half the intervals straight
    assert behaviour.heading_change_rate(t, pos, window=0.25)[0] == pytest.approx(math.pi, rel=0.05)


def test_smoothness_circle_gives_its_yaw_rate(behaviour):
    omega, radius = 0.4, 2.0
    t = np.arange(0, 15.0, DT)
    pos = radius * np.stack([np.sin(omega * t), 1.0 - np.cos(omega * t)], axis=-1)[:, None, :]
    assert behaviour.heading_change_rate(t, pos)[0] == pytest.approx(omega, rel=1e-6)


def test_smoothness_ignores_standing_and_inactive_frames(behaviour):
    t, walking = _walk(np.full(20, 0.0))
    rng = np.random.default_rng(3)
    standing = 0.005 * rng.standard_normal(walking.shape)  # trot sway in place: no heading
    rates = behaviour.heading_change_rate(t, np.concatenate([walking, standing], axis=1))
    assert rates[0] == pytest.approx(0.0, abs=1e-9) and np.isnan(rates[1])
    # a zig-zag after the robot became inactive (e.g. succeeded) does not count
    _, zigzag = _walk(np.concatenate([np.zeros(10), np.tile([1.0, -1.0], 5)]))
    active = np.ones(zigzag.shape[:2], dtype=bool)
    active[int(round(5.0 / DT)) + 1:] = False
    assert behaviour.heading_change_rate(t, zigzag, active)[0] == pytest.approx(0.0, abs=1e-9)
    assert behaviour.heading_change_rate(t, zigzag)[0] > 1.0


def test_behaviour_summary_and_figure_on_a_scripted_episode(behaviour, scene, tmp_path):
    from warpswarm.metrics import EpisodeRecord
    from warpswarm.nav_train import scene_obstacles_xy

    episode = scene.sample_episode(3, np.random.default_rng(0))
    t = np.arange(1, 301) * DT  # 5 s down the centre line of leg A at 0.5 m/s, in file
    pos = episode.spawn_xy[None] + 0.5 * t[:, None, None] * np.array([1.0, 0.0])
    cylinders, boxes = scene_obstacles_xy(scene)
    record = EpisodeRecord(t=t, pos=pos, rpy=np.zeros((300, 3, 3)), vel=np.tile([0.5, 0.0], (300, 3, 1)),
                           in_goal=np.zeros((300, 3), dtype=bool), robot_env=np.zeros(3, dtype=int),
                           cylinders=[cylinders], boxes=[boxes], horizon=30.0)
    summary = behaviour.behaviour_summary(record)
    assert summary["outcomes"] == {"success": 0, "timeout": 3, "turnover": 0}
    assert summary["min_robot_distance_m"] == pytest.approx(1.2, abs=1e-6)
    assert summary["min_obstacle_distance_m"] == pytest.approx(0.6, abs=0.01)  # last robot to the back wall
    assert summary["time_below_robot_safety_s"] == 0.0 and summary["time_below_obstacle_safety_s"] == 0.0
    assert summary["heading_change_rate_radps_mean"] == pytest.approx(0.0, abs=1e-9)
    assert summary["path_length_m"] == pytest.approx([0.5 * (t[-1] - t[0])] * 3, abs=1e-3)
    json.dumps(summary)
    png = behaviour.plot_behaviour({"a": record, "b": record}, tmp_path / "traj.png",
                                   goal_points=episode.goal_xy)
    assert png.stat().st_size > 10_000
