# SPDX-License-Identifier: Apache-2.0
"""benchmarks/loco_command_replay.py: recorded commands drive lone robots, and falls are counted with their time."""

import numpy as np
from scriptload import load_script


def _commands(frames: int, n: int, vx: float) -> dict:
    vel = np.zeros((frames, n, 2), dtype=np.float32)
    vel[..., 0] = vx
    zeros = np.zeros((frames, n), dtype=np.float32)
    return {"vel_yaw": vel, "yaw_rate": zeros, "rel_heading": zeros.copy()}


def test_a_replayed_forward_command_walks_the_committed_policy_and_a_collapsing_policy_falls(
        collapsing_loco_checkpoint):
    from warpswarm.world import CONTROL_DT

    mod = load_script("benchmarks/loco_command_replay.py")
    frames = int(round(2.0 / CONTROL_DT))
    walked = mod.replay(_commands(frames, 2, 0.8), "default", seed=0, substeps=4, progress=False)
    assert walked["falls"] == 0 and (walked["fell_at_s"] < 0).all()
    assert (walked["net_distance_m"] > 0.6).all()  # 0.8 m/s for 2 s from standing

    fell = mod.replay(_commands(frames, 2, 0.8), collapsing_loco_checkpoint, seed=0, substeps=4, progress=False)
    assert fell["falls"] == 2 and ((fell["fell_at_s"] > 0) & (fell["fell_at_s"] <= 2.0)).all()


def test_command_statistics_cover_the_masked_samples_only():
    mod = load_script("benchmarks/loco_command_replay.py")
    cmds = _commands(4, 2, 1.0)
    cmds["vel_yaw"][:, 1, 0] = 0.5  # robot 1 slower
    cmds["yaw_rate"][:, 1] = -0.3
    mask = np.zeros((4, 2), dtype=bool)
    mask[:, 1] = True
    stats = mod.command_stats(cmds, mask)
    assert stats["samples"] == 4
    assert stats["speed_mps"]["mean"] == 0.5 and stats["abs_yaw_rate_radps"]["mean"] == 0.3
    assert stats["command_change_mps2"]["p95"] == 0.0  # constant commands
    assert mod.command_stats(cmds, np.zeros((4, 2), dtype=bool))["speed_mps"] is None


def test_bad_input_stops_before_recording(tmp_path, capsys):
    mod = load_script("benchmarks/loco_command_replay.py")
    assert mod.main(["--loco", str(tmp_path / "missing.pt"), "--no-progress"]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert mod.main(["--loco", "default", "--scene", "no_such_scene", "--no-progress"]) == 2
    assert "no_such_scene" in capsys.readouterr().err
    assert mod.main(["--loco", "default", "--scene", "gap_0.5", "--n", "50", "--no-progress"]) == 2
    assert "at most" in capsys.readouterr().err
