# SPDX-License-Identifier: Apache-2.0
"""benchmarks/loco_fall_times.py: the evaluation's fall events come back with their time, the world class untouched."""

from scriptload import load_script


def test_a_collapsing_policy_falls_and_its_fall_times_are_logged(tmp_path, capsys, collapsing_loco_checkpoint):
    from warpswarm.world import SwarmWorld

    mod = load_script("benchmarks/loco_fall_times.py")
    step, turned_over = SwarmWorld.step, SwarmWorld.turned_over
    results, events = mod.fall_times(collapsing_loco_checkpoint, "forward", 1.0, robots=2, seconds=3.0)
    assert (SwarmWorld.step, SwarmWorld.turned_over) == (step, turned_over)  # nothing patched into the world class
    assert results["forward_1"]["falls"] == 2
    assert events and all(0 < t <= 3.0 for t, _ in events)
    assert sum(n for _, n in events) >= 2 and [t for t, _ in events] == sorted(t for t, _ in events)
    assert mod.main([str(tmp_path / "missing.pt")]) == 2
    assert "no checkpoint" in capsys.readouterr().err
