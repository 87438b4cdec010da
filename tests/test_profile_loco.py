# SPDX-License-Identifier: Apache-2.0
"""benchmarks/profile_{loco,nav}_update.py: the sections account for the whole update, ``--plain`` times whole
updates (no timing thresholds)."""

import json

import pytest
from scriptload import load_script


def _module():
    return load_script("benchmarks/profile_loco_update.py")


def test_sections_sum_to_the_update_and_json_is_written(tmp_path):
    mod = _module()
    out = tmp_path / "p.json"
    assert mod.main(["--n", "2", "--updates", "2", "--warmup", "1", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["robots"] == 2 and r["updates"] == 2
    assert r["sim_steps_per_update"] == 20  # one sim_step per control frame of the 20-frame window
    sections = r["sections_s_per_update"]
    assert all(v >= 0 for v in sections.values())
    assert sum(sections.values()) == pytest.approx(r["s_per_update"], rel=1e-6)


def test_bad_arguments_exit_with_a_message():
    mod = _module()
    with pytest.raises(SystemExit) as e:
        mod.main(["--n", "0"])
    assert e.value.code == 2


def test_nav_profile_sections_sum_to_the_update(tmp_path):
    mod = load_script("benchmarks/profile_nav_update.py")
    out = tmp_path / "n.json"
    assert mod.main(["--n", "2", "--updates", "1", "--warmup", "1", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["robots"] == 2 and r["scene"] == "fence_exit_radial" and r["robot_bvh"] == "rebuild"  # CPU default
    assert r["sim_steps_per_update"] == 80  # S_n = 80 simulation frames per navigation update
    sections = r["sections_s_per_update"]
    assert all(v >= 0 for v in sections.values())
    assert sum(sections.values()) == pytest.approx(r["s_per_update"], rel=1e-6)


def test_nav_profile_plain_times_whole_updates(tmp_path):
    mod = load_script("benchmarks/profile_nav_update.py")
    out = tmp_path / "plain.json"
    assert mod.main(["--n", "2", "--updates", "2", "--warmup", "0", "--plain", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["plain"] and "sections_s_per_update" not in r and not r["loco_graph"]  # no CUDA graph on the CPU
    assert len(r["s_per_update_each"]) == 2 and r["s_per_update"] == pytest.approx(sum(r["s_per_update_each"]) / 2)
    assert r["robot_steps_per_s"] == pytest.approx(2 * 80 / r["s_per_update"])


def test_nav_profile_rejects_an_unknown_scene(capsys):
    mod = load_script("benchmarks/profile_nav_update.py")
    assert mod.main(["--scene", "nope", "--n", "2"]) == 2
    assert "unknown scene" in capsys.readouterr().err
