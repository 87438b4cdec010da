# SPDX-License-Identifier: Apache-2.0
"""Metrics on scripted trajectories with known answers."""

import json
import math

import numpy as np
import pytest

from warpswarm.metrics import (
    EpisodeMetrics,
    EpisodeRecord,
    event_frames,
    mean_speed,
    obstacle_distance,
    outcomes,
    progress_curve,
    proximity,
    summarize,
    time_to_fraction,
)

DT = 0.1


def _record(pos, *, vel=None, rpy=None, in_goal=None, robot_env=None, cylinders=(), boxes=()):
    pos = np.asarray(pos, dtype=float)
    T, n = pos.shape[:2]
    if vel is None:
        vel = np.gradient(pos, DT, axis=0) if T > 1 else np.zeros_like(pos)
    rpy = np.zeros((T, n, 3)) if rpy is None else rpy
    in_goal = np.zeros((T, n), dtype=bool) if in_goal is None else in_goal
    robot_env = np.zeros(n, dtype=int) if robot_env is None else robot_env
    n_envs = int(np.max(robot_env)) + 1
    cyl = [np.asarray(cylinders, dtype=float).reshape(-1, 3)] * n_envs
    box = [np.asarray(boxes, dtype=float).reshape(-1, 5)] * n_envs
    return EpisodeRecord(t=(np.arange(T) + 1) * DT, pos=pos, rpy=rpy, vel=vel, in_goal=in_goal, robot_env=robot_env,
                         cylinders=cyl, boxes=box, horizon=T * DT)


def _three_robots():
    """Robot 0 flips at frame 20, robot 1 stops short of the goal, robot 2 reaches the goal at frame 30."""
    T = 50
    pos = np.zeros((T, 3, 2))
    pos[:, 0] = [0.0, 0.0]
    pos[:, 1, 0] = np.minimum(np.arange(T) * DT, 2.0)
    pos[:, 1, 1] = 10.0
    pos[:, 2, 0] = np.arange(T) * DT * 1.0
    pos[:, 2, 1] = 20.0
    rpy = np.zeros((T, 3, 3))
    rpy[20:, 0, 0] = 1.2  # rolled over
    in_goal = np.zeros((T, 3), dtype=bool)
    in_goal[30:, 2] = True
    in_goal[40:, 0] = True  # a flipped robot sliding into the goal is still a turnover
    return _record(pos, rpy=rpy, in_goal=in_goal)


def test_outcomes_and_times():
    rec = _three_robots()
    assert list(outcomes(rec)) == ["turnover", "timeout", "success"]
    success, turnover = event_frames(rec)
    assert list(success) == [50, 50, 30] and list(turnover) == [20, 50, 50]
    assert time_to_fraction(rec, 1.0) is None
    assert time_to_fraction(rec, 1 / 3) == pytest.approx(31 * DT)
    t, share = progress_curve(rec)
    assert share[29] == 0.0 and share[30] == pytest.approx(1 / 3) and share[-1] == pytest.approx(1 / 3)

    solo = rec.env_subset(0)
    only_success = EpisodeRecord(t=solo.t, pos=solo.pos[:, 2:], rpy=solo.rpy[:, 2:], vel=solo.vel[:, 2:],
                                 in_goal=solo.in_goal[:, 2:], robot_env=np.zeros(1, int))
    assert time_to_fraction(only_success, 1.0) == pytest.approx(31 * DT)
    assert time_to_fraction(only_success, 0.5) == pytest.approx(31 * DT)


def test_mean_speed_counts_unfinished_robots_only():
    T = 20
    pos = np.zeros((T, 2, 2))
    vel = np.zeros((T, 2, 2))
    vel[:, 0, 0] = 1.0  # robot 0 at 1 m/s all along
    vel[:, 1, 0] = 3.0  # robot 1 at 3 m/s, in goal from frame 10 on
    in_goal = np.zeros((T, 2), dtype=bool)
    in_goal[10:, 1] = True
    rec = _record(pos, vel=vel, in_goal=in_goal)
    assert mean_speed(rec) == pytest.approx((20 * 1.0 + 10 * 3.0) / 30)


def _pass(y_offset: float):
    """Robot 0 moves +x along y=0, robot 1 moves -x along y=y_offset; they cross x=0 at frame 50."""
    T = 101
    x = (np.arange(T) - 50) * DT  # -5 .. 5 m at 1 m/s
    pos = np.zeros((T, 2, 2))
    pos[:, 0, 0] = x
    pos[:, 1, 0] = -x
    pos[:, 1, 1] = y_offset
    return _record(pos)


def test_head_on_pass_right_and_left():
    # robot 1 heads -x at y=+1: robot 0 sees it on its left (+y); robot 1 sees robot 0 (at -y) on its left too
    right = proximity(_pass(1.0))
    assert (right.passes, right.right_passes, right.left_passes) == (1, 1, 0)
    assert right.right_pass_share == 1.0
    left = proximity(_pass(-1.0))
    assert (left.passes, left.right_passes, left.left_passes) == (1, 0, 1)
    assert left.right_pass_share == 0.0
    # same-direction neighbours are not a head-on pass
    T = 60
    pos = np.zeros((T, 2, 2))
    pos[:, 0, 0] = np.arange(T) * DT
    pos[:, 1, 0] = np.arange(T) * DT * 1.2 - 1.0
    pos[:, 1, 1] = 0.8
    assert proximity(_record(pos)).passes == 0


def test_min_distance_and_robot_collision_events():
    # two robots approach, touch (gap < 0) twice with a separation between, and part
    T = 9
    sep = np.array([3.0, 1.0, 0.5, 0.55, 0.9, 0.4, 0.4, 1.5, 3.0])
    pos = np.zeros((T, 2, 2))
    pos[:, 1, 0] = sep
    stats = proximity(_record(pos, vel=np.zeros((T, 2, 2))))
    np.testing.assert_allclose(stats.min_robot_distance, sep)
    assert stats.robot_collisions == 2  # frames 2-3 and 5-6: two contact episodes (2 r = 0.6 m)
    # robots of different environments never interact
    other_env = proximity(_record(pos, vel=np.zeros((T, 2, 2)), robot_env=np.array([0, 1])))
    assert other_env.robot_collisions == 0 and np.all(np.isnan(other_env.min_robot_distance))


def test_obstacle_distance_and_collisions():
    d, g = obstacle_distance(np.array([[3.0, 0.0], [0.0, 0.0], [0.1, 2.5]]), np.array([[0.0, 0.0, 1.0]]),
                             np.array([[0.0, 3.0, math.pi / 2, 1.0, 0.2]]))
    np.testing.assert_allclose(d[:, 0], [2.0, -1.0, math.hypot(0.1, 2.5) - 1.0])
    # box rotated 90 deg: half_x runs along world y (2 .. 4), half_y along world x (-0.2 .. 0.2)
    np.testing.assert_allclose(d[:, 1], [math.hypot(2.8, 2.0), 2.0, -0.1], atol=1e-12)
    np.testing.assert_allclose(g[0, 0], [1.0, 0.0])
    np.testing.assert_allclose(g[0, 1], np.array([2.8, -2.0]) / math.hypot(2.8, 2.0), atol=1e-12)
    np.testing.assert_allclose(g[1, 1], [0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(g[2, 1], [1.0, 0.0], atol=1e-12)  # inside: out through the nearest face (x = 0.2)

    T = 6
    x = np.array([3.0, 1.35, 1.2, 1.5, 1.25, 3.0])  # cylinder r = 1 at the origin: contact when x < 1.3
    pos = np.zeros((T, 1, 2))
    pos[:, 0, 0] = x
    stats = proximity(_record(pos, vel=np.zeros((T, 1, 2)), cylinders=[[0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(stats.min_obstacle_distance, x - 1.0)
    assert stats.obstacle_collisions == 2


def test_finished_robots_stop_counting_and_summary_is_json():
    T = 10
    pos = np.zeros((T, 2, 2))
    pos[:, 1, 0] = 0.4  # overlapping the whole time
    in_goal = np.zeros((T, 2), dtype=bool)
    in_goal[:, 1] = True  # but robot 1 is in its goal from the start
    rec = _record(pos, vel=np.zeros((T, 2, 2)), in_goal=in_goal)
    stats = proximity(rec)
    assert stats.robot_collisions == 0
    summary = summarize(rec, stats)
    text = json.dumps(summary, allow_nan=False)
    assert json.loads(text)["outcomes"] == {"success": 1, "timeout": 1, "turnover": 0}
    assert summary["min_robot_distance_m"] is None and summary["right_pass_share"] is None


def test_record_shape_check():
    with pytest.raises(ValueError, match="pos"):
        EpisodeRecord(t=np.zeros(3), pos=np.zeros((3, 2, 3)), rpy=np.zeros((3, 2, 3)), vel=np.zeros((3, 2, 2)),
                      in_goal=np.zeros((3, 2), bool), robot_env=np.zeros(2, int))


def _busy_record(seed: int = 0) -> EpisodeRecord:
    """12 robots in two environments wandering among obstacles: contacts, passes, successes and turnovers."""
    rng = np.random.default_rng(seed)
    T, n = 300, 12
    heading = rng.uniform(-np.pi, np.pi, n) + np.cumsum(rng.normal(0.0, 0.15, (T, n)), axis=0)
    vel = 0.8 * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    pos = rng.uniform(-2.0, 2.0, (n, 2)) + np.cumsum(vel * DT, axis=0)
    pos = 3.0 - np.abs((pos + 3.0) % 12.0 - 6.0)  # reflect into [-3, 3]: they keep meeting
    rpy = np.zeros((T, n, 3))
    rpy[120:, 3, 0] = 0.7  # robot 3 turns over at frame 120
    rpy[200:, 5, 1] = -0.6  # robot 5 tilts at 200, after its success
    in_goal = np.linalg.norm(pos - np.array([2.0, 2.0]), axis=-1) < 0.8
    in_goal[150:, 3] = True  # in goal after its turnover: still a turnover
    in_goal[100:, 5] = True
    env = np.repeat([0, 1], n // 2)
    return EpisodeRecord(t=(np.arange(T) + 1) * DT, pos=pos, rpy=rpy, vel=vel, in_goal=in_goal, robot_env=env,
                         cylinders=[np.array([[0.0, 0.0, 0.5]]), np.zeros((0, 3))],
                         boxes=[np.array([[1.5, -1.5, 0.3, 0.6, 0.2]]), np.array([[0.0, 1.0, 0.0, 1.0, 0.3]])],
                         horizon=T * DT)


def test_streamed_metrics_equal_the_recorded_ones_across_a_snapshot():
    """EpisodeMetrics fed frame by frame, its state saved and loaded into a fresh one halfway (as an episode snapshot
    does), gives summarize()'s dict and the same traces."""
    import torch

    rec = _busy_record()
    expected, prox = summarize(rec), proximity(rec)
    assert expected["outcomes"]["turnover"] >= 1 and expected["outcomes"]["success"] >= 1
    assert expected["robot_collisions"] > 0 and expected["obstacle_collisions"] > 0 and expected["head_on_passes"] > 0

    def fresh():
        return EpisodeMetrics(rec.robot_env, rec.cylinders, rec.boxes, dt=DT, horizon=rec.horizon)

    first = fresh()
    for k in range(137):
        first.add(rec.pos[k], rec.rpy[k], rec.vel[k], rec.in_goal[k])
    first.summary()  # a look at the running metrics leaves the scan as it was
    state = torch.load(_roundtrip(first.state_dict()), weights_only=True)
    second = fresh()
    second.load_state_dict(state)
    for k in range(137, rec.n_frames):
        second.add(rec.pos[k], rec.rpy[k], rec.vel[k], rec.in_goal[k])
    got = second.summary()
    assert got.pop("mean_speed_mps") == pytest.approx(expected.pop("mean_speed_mps"), rel=1e-12)
    assert got == expected
    np.testing.assert_array_equal(second.proximity().min_robot_distance, prox.min_robot_distance)
    np.testing.assert_array_equal(second.proximity().min_obstacle_distance, prox.min_obstacle_distance)
    for a, b in zip(second.event_frames(), event_frames(rec), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(second.outcomes(), outcomes(rec))
    np.testing.assert_array_equal(second.progress_curve()[1], progress_curve(rec)[1])


def _roundtrip(state):
    import io

    import torch

    from warpswarm.evaluate import _to_tensors

    buf = io.BytesIO()
    torch.save(_to_tensors(state), buf)
    buf.seek(0)
    return buf

