# SPDX-License-Identifier: Apache-2.0
"""benchmarks/exit_flow.py: the crossing rates it reports (one from :mod:`warpswarm.metrics`) and a short doorway
episode."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scriptload import load_script

from warpswarm.metrics import crossing_rate_p10_p90
from warpswarm.scenes import find_scene, load_scene


@pytest.fixture(scope="module")
def flow():
    return load_script("benchmarks/exit_flow.py")


def test_rate_between_the_10th_and_90th_percentile():
    t = np.concatenate([np.arange(1.0, 11.0), [np.nan, np.nan]])  # ten crossings 1..10 s, two robots never
    # 80 % of ten crossings between the 10th (1.9 s) and 90th (9.1 s) percentile
    assert crossing_rate_p10_p90(t) == pytest.approx(8.0 / 7.2)
    assert crossing_rate_p10_p90(np.array([1.0, 2.0, 3.0, 4.0])) is None  # too few
    assert crossing_rate_p10_p90(np.full(6, 5.0)) is None  # all at once: no span


def test_best_window_rate_counts_the_densest_window(flow):
    # a burst of 6 crossings within 2 s, then one every 3 s
    t = np.array([10.0, 10.2, 10.5, 11.0, 11.5, 11.9, 15.0, 18.0, 21.0, np.nan])
    assert flow.best_window_rate(t, 2.0) == pytest.approx(6 / 2.0)
    assert flow.best_window_rate(t, 10.0) == pytest.approx(8 / 10.0)  # [10, 20): six of the burst, 15 and 18
    assert flow.best_window_rate(np.array([np.nan]), 5.0) == 0.0
    with pytest.raises(ValueError, match="window"):
        flow.best_window_rate(t, 0.0)


def test_doorway_scene_has_one_2m_exit_and_the_goal_beyond_it():
    scene = load_scene(find_scene("doorway"))
    ys = sorted((o.center[1] - o.half_extents[0], o.center[1] + o.half_extents[0]) for o in scene.obstacles)
    # two fence pieces along x = 0 whose inner ends (less half the fence's thickness) leave 2 m
    assert all(abs(o.center[0]) < 1e-9 for o in scene.obstacles)
    gap = ys[1][0] - ys[0][1]
    assert gap == pytest.approx(2.0 - 0.06, abs=1e-6)
    episode = scene.sample_episode(scene.max_robots, np.random.default_rng(0))
    assert (episode.spawn_xy[:, 0] < 0).all() and (episode.goal_xy[:, 0] > 0).all()


def test_a_short_episode_writes_the_flow_record(flow, tmp_path):
    out, png = tmp_path / "flow.json", tmp_path / "flow.png"
    assert flow.main(["--n", "3", "--seconds", "1", "--device", "cpu", "--json", str(out), "--plot", str(png)]) == 0
    assert png.stat().st_size > 0
    result = json.loads(out.read_text())
    assert sum(result["outcomes"].values()) == 3
    assert result["config"]["method"] == "policy:default" and result["config"]["finished"] == "walk_on"
    # spawned at x <= -1 m: nobody is through the fence line within one second at 1 m/s
    assert result["crossed"] == 0 and result["crossing_s"] == [None, None, None]
    assert result["rows"] and all(r["behind"] == 3 for r in result["rows"])


def test_bad_input_exits_2(flow, tmp_path):
    out = tmp_path / "x.json"
    assert flow.main(["--n", "49", "--json", str(out)]) == 2  # the doorway spawns at most 48
    assert flow.main(["--controller", "nope", "--n", "2", "--json", str(out)]) == 2
    assert flow.main(["--policy", str(tmp_path / "missing.pt"), "--n", "2", "--json", str(out)]) == 2
    assert not out.exists()
