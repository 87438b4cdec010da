# SPDX-License-Identifier: Apache-2.0
"""benchmarks/loco_fall_times.py: the evaluation's fall events come back with their time, the world class untouched."""

import torch
from scriptload import load_script


def test_a_collapsing_policy_falls_and_its_fall_times_are_logged(tmp_path, capsys):
    from warpswarm.policies import LocoPolicy
    from warpswarm.world import SwarmWorld

    mod = load_script("benchmarks/loco_fall_times.py")
    policy = LocoPolicy()
    with torch.no_grad():  # every joint driven 2.5 rad off the stance pose: the robots collapse
        last = [m for m in policy.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.fill_(2.5)
    ckpt = tmp_path / "collapse.pt"
    torch.save({"models": {"loco": policy.state_dict()}}, ckpt)
    step, turned_over = SwarmWorld.step, SwarmWorld.turned_over
    results, events = mod.fall_times(str(ckpt), "forward", 1.0, robots=2, seconds=3.0)
    assert (SwarmWorld.step, SwarmWorld.turned_over) == (step, turned_over)  # nothing patched into the world class
    assert results["forward_1"]["falls"] == 2
    assert events and all(0 < t <= 3.0 for t, _ in events)
    assert sum(n for _, n in events) >= 2 and [t for t, _ in events] == sorted(t for t, _ in events)
    assert mod.main([str(tmp_path / "missing.pt")]) == 2
    assert "no checkpoint" in capsys.readouterr().err
