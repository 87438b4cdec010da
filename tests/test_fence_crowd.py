# SPDX-License-Identifier: Apache-2.0
"""benchmarks/fence_crowd.py: the circular fence's radius and the zones it counts robots in."""

from __future__ import annotations

import numpy as np
import pytest
from scriptload import load_script

from warpswarm.scenes import find_scene, load_scene


@pytest.fixture(scope="module")
def crowd():
    return load_script("benchmarks/fence_crowd.py")


def test_fence_radius_is_the_circular_fences(crowd):
    radius = crowd.fence_radius(load_scene(find_scene("circular_fence")))
    # 5.9 m centre line; segment centres sit a little inside it (chords)
    assert 5.8 < radius <= 5.9


def test_zone_counts_split_by_distance_from_the_centre(crowd):
    r = 5.9
    band = crowd.AT_FENCE_BAND
    xy = np.array([[0.0, 0.0], [r - band - 0.01, 0.0], [0.0, r - band + 0.01], [r - 0.01, 0.0], [r + 0.01, 0.0],
                   [8.0, 3.0]])
    assert crowd.zone_counts(xy, r) == {"inside": 2, "at_fence": 2, "outside": 2}


def test_straight_lines_through_the_exits_are_clear_and_the_rest_blocked(crowd):
    from warpswarm.nav_train import scene_obstacles_xy

    scene = load_scene(find_scene("circular_fence"))
    boxes = scene_obstacles_xy(scene)[1]
    # exits centred at +-30 deg on the 5.9 m ring: a line along +x at y = 5.9 sin(30 deg) passes through the middle;
    # at y = 0 and y = +-5 it meets the fence between or beside the exits
    y = np.array([2.95, -2.95, 0.0, 5.0, -5.0])
    start = np.stack([np.full_like(y, -1.0), y], axis=1)
    end = np.stack([np.full_like(y, 9.0), y], axis=1)
    assert crowd.line_blocked(start, end, boxes).tolist() == [False, False, True, True, True]
    # a margin wider than the exit's half width (1 m) blocks even the middle
    assert crowd.line_blocked(start[:1], end[:1], boxes, margin=1.1).tolist() == [True]


def test_exit_angles_and_which_lines_meet_the_fence_between_them(crowd):
    scene = load_scene(find_scene("circular_fence"))
    exits = crowd.exit_angles(scene)
    np.testing.assert_allclose(np.degrees(exits), [-30.0, 30.0], atol=1.0)
    radius = crowd.fence_radius(scene)
    y = np.array([0.0, 1.5, -1.5, 5.0, -5.0])
    start = np.stack([np.full_like(y, -1.0), y], axis=1)
    end = np.stack([np.full_like(y, 9.0), y], axis=1)
    # along +x these meet the ring at 0, +-15 deg (the fence piece between the exits) and +-58 deg (beside them)
    assert crowd.between_exits(start, end, radius, exits).tolist() == [True, True, True, False, False]
    # a line that never reaches the ring meets no fence
    assert crowd.between_exits(np.zeros((1, 2)), np.array([[1.0, 0.0]]), radius, exits).tolist() == [False]


def test_outcome_by_line_counts_each_class(crowd):
    outcome = np.array(["success", "timeout", "success", "turnover"], dtype=object)
    blocked = np.array([False, False, True, True])
    assert crowd.outcome_by_line(outcome, blocked) == {
        "line_clear": {"success": 1, "timeout": 1, "turnover": 0, "robots": 2},
        "line_blocked": {"success": 1, "timeout": 0, "turnover": 1, "robots": 2}}


def test_bad_input_exits_non_zero_and_writes_nothing(crowd, tmp_path, capsys):
    out = tmp_path / "crowd.json"
    assert crowd.main(["--n", "500", "--json", str(out)]) == 2
    assert crowd.main(["--policy", str(tmp_path / "missing.pt"), "--json", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert crowd.main(["--n", "3", "--max-speed", "0", "--json", str(out)]) == 2
    assert "max speed must be positive" in capsys.readouterr().err
    assert crowd.main(["--n", "3", "--loco", str(tmp_path / "missing.pt"), "--json", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    # the committed navigation checkpoint holds no locomotion policy to take with --loco policy
    assert crowd.main(["--n", "3", "--loco", "policy", "--json", str(out)]) == 2
    assert "holds no 'loco' policy" in capsys.readouterr().err
    assert not out.exists()


def test_loco_policy_takes_the_locomotion_policy_the_navigation_checkpoint_holds(crowd, tmp_path,
                                                                                collapsing_loco_checkpoint):
    import json

    import torch

    from warpswarm.checkpoints import DEFAULT_NAV_CHECKPOINT, policy_state_dict

    # a checkpoint as a --no-freeze-loco run saves it: both policies; this one's locomotion policy collapses
    joint = tmp_path / "joint.pt"
    torch.save({"models": {"nav": policy_state_dict(DEFAULT_NAV_CHECKPOINT, "nav"),
                           "loco": policy_state_dict(collapsing_loco_checkpoint, "loco")}}, joint)
    out = tmp_path / "crowd.json"
    args = ["--policy", str(joint), "--n", "3", "--seconds", "3", "--device", "cpu", "--json", str(out)]
    assert crowd.main(args + ["--loco", "policy"]) == 0
    result = json.loads(out.read_text())
    assert result["config"]["loco"] == "policy"
    assert result["outcomes"]["turnover"] == 3
    assert crowd.main(args) == 0  # the committed locomotion policy walks them
    assert json.loads(out.read_text())["outcomes"]["turnover"] == 0


def test_nearest_exit_wraps_round_the_circle(crowd):
    exits = np.radians([-30.0, 30.0])
    phi = np.radians([-29.0, 31.0, 1.0, -1.0, 179.0, -179.0])
    # 1 deg is nearer +30 than -30 (29 vs 31 deg); across the +-180 deg seam 179 deg is 149 deg from +30 and 151 deg
    # from -30, -179 deg the other way round
    assert crowd.nearest_exit(phi, exits).tolist() == [0, 1, 1, 0, 1, 0]


def test_exit_use_counts_groups_and_rates(crowd):
    exits = np.radians([-30.0, 30.0])
    # ten robots through the first opening at 1..10 s, two through the second, one never out
    index = np.array([0] * 10 + [1, 1, -1])
    time = np.array([float(t) for t in range(1, 11)] + [4.0, 6.0, np.nan])
    between = np.zeros(13, dtype=bool)
    between[[0, 1, 10]] = True
    use = crowd.exit_use(index, time, exits, {"blocked_between_exits": between})
    assert [u["robots"] for u in use] == [10, 2]
    assert [u["blocked_between_exits"] for u in use] == [2, 1]
    assert use[0]["first_s"] == 1.0 and use[0]["last_s"] == 10.0
    # 80 % of ten crossings between the 10th (1.9 s) and 90th (9.1 s) percentile: 8 / 7.2 s
    assert use[0]["rate_p10_p90_per_s"] == pytest.approx(8.0 / 7.2)
    assert use[1]["rate_p10_p90_per_s"] is None  # too few crossings for a rate
    assert use[0]["angle_deg"] == -30.0


def test_a_short_episode_writes_the_exit_record(crowd, tmp_path):
    import json

    out = tmp_path / "crowd.json"
    assert crowd.main(["--n", "3", "--seconds", "1", "--device", "cpu", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert sum(result["outcomes"].values()) == 3
    assert [round(e["angle_deg"]) for e in result["exits"]] == [-30, 30]
    # nobody walks from r <= 5.5 m through the fence ring at 5.9 m in one second
    assert all(r["exit"] == -1 and r["exit_s"] is None for r in result["robots"])
    assert sum(e["robots"] for e in result["exits"]) == 0
    # every robot ends within a second's walk of its spawn, and the timeouts' places add up to the timeouts
    for r in result["robots"]:
        assert np.hypot(*(np.array(r["end_xy"]) - r["spawn_xy"])) < 1.6
    assert sum(v for k, v in result["timeouts_end"].items() if k != "polar_deg_p10_p50_p90") \
        == result["outcomes"]["timeout"]


def test_end_places_split_the_fence_band_between_and_beside_the_exits(crowd):
    r = 5.9
    exits = np.radians([-30.0, 30.0])
    inner = r - crowd.AT_FENCE_BAND / 2
    xy = np.array([[inner, 0.0],  # at the fence, polar angle 0: between the exits
                   [inner * np.cos(np.radians(20)), inner * np.sin(np.radians(20))],  # between, near the +30 exit
                   [inner * np.cos(np.radians(60)), inner * np.sin(np.radians(60))],  # at the fence beside the exits
                   [0.0, 0.0], [1.0, 2.0]])  # further in
    out = crowd.end_places(xy, r, exits)
    assert (out["at_fence_between_exits"], out["at_fence_elsewhere"], out["inside"], out["outside"]) == (2, 1, 2, 0)
    assert crowd.end_places(np.array([[7.0, 0.0]]), r, exits)["outside"] == 1
    assert out["polar_deg_p10_p50_p90"][1] == pytest.approx(20.0, abs=0.1)
    assert crowd.end_places(np.zeros((0, 2)), r, exits)["polar_deg_p10_p50_p90"] is None


def test_exits_at_builds_the_fence_with_moved_exits(crowd, tmp_path, capsys):
    import json

    from scenes.generate import circular_fence

    committed = load_scene(find_scene("circular_fence"))
    moved = circular_fence(exit_deg=15.0)
    np.testing.assert_allclose(np.degrees(crowd.exit_angles(moved)), [-15.0, 15.0], atol=1.0)
    assert crowd.fence_radius(moved) == pytest.approx(crowd.fence_radius(committed), abs=0.01)  # segment chords
    assert moved.spawns == committed.spawns and moved.goals == committed.goals
    out = tmp_path / "moved.json"
    assert crowd.main(["--n", "2", "--seconds", "0.2", "--device", "cpu", "--exits-at", "15", "--walk-on",
                       "--json", str(out)]) == 0
    config = json.loads(out.read_text())["config"]
    assert config["exits_at_deg"] == 15.0 and config["finished"] == "walk_on" and not config["guided"]
    # exits that would overlap each other or wrap past the sides are refused, with nothing written
    bad = tmp_path / "bad.json"
    assert crowd.main(["--n", "2", "--exits-at", "5", "--json", str(bad)]) == 2
    assert "exit_deg" in capsys.readouterr().err and not bad.exists()
    assert crowd.main(["--n", "2", "--guided", "--guide-inflate", "0.9", "--json", str(bad)]) == 2
    assert "--guide-inflate" in capsys.readouterr().err and not bad.exists()


def test_wall_velocities_split_into_and_along_the_fence_toward_the_nearer_exit(crowd):
    r = 5.9
    exits = np.radians([-30.0, 30.0])
    inner = r - crowd.AT_FENCE_BAND / 2
    a = np.radians(10.0)  # between the exits, nearer the +30 one
    xy = np.array([[inner * np.cos(a), inner * np.sin(a)], [inner * np.cos(-a), inner * np.sin(-a)], [0.0, 0.0]])
    normal = np.array([np.cos(a), np.sin(a)])
    tangent = np.array([-np.sin(a), np.cos(a)])  # +polar angle: toward the +30 exit
    cmd = np.array([0.4 * normal + 0.1 * tangent, [0.4 * np.cos(-a), 0.4 * np.sin(-a)], [1.0, 0.0]])
    vel = np.array([0.2 * tangent, [0.0, -0.3], [1.0, 0.0]])
    out = crowd.wall_velocities(xy, cmd, vel, r, exits)
    assert out.shape == (2, 4)  # the robot in the middle of the fence is not at the fence
    np.testing.assert_allclose(out[0], [0.4, 0.1, 0.0, 0.2], atol=1e-9)
    # the second robot's nearer exit is the -30 one: moving toward -y is moving toward it
    np.testing.assert_allclose(out[1, :2], [0.4, 0.0], atol=1e-9)
    assert out[1, 3] == pytest.approx(0.3 * np.cos(a))
