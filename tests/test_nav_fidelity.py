# SPDX-License-Identifier: Apache-2.0
"""benchmarks/nav_fidelity.py: settings parsing, one JSON line per setting, resume by skipping measured settings."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import nav_fidelity  # noqa: E402


def test_settings_parse_and_bad_ones_are_refused():
    assert nav_fidelity.parse_setting("s2:cg:20:10") == {
        "substeps": 2, "solver": "cg", "iterations": 20, "ls_iterations": 10}
    assert nav_fidelity.parse_setting("s4:newton:-:-")["iterations"] is None
    for bad in ("s2:cg:20", "2:cg:20:10", "s2:pgs:20:10", "s2:cg:0:10", "s2:cg:x:10"):
        with pytest.raises(ValueError):
            nav_fidelity.parse_setting(bad)


def test_bad_setting_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        nav_fidelity.main(["--settings", "s2:cg", "--json", str(tmp_path / "f.jsonl")])
    assert e.value.code == 2 and "expected sK" in capsys.readouterr().err
    assert not (tmp_path / "f.jsonl").exists()


@pytest.mark.slow
def test_one_line_per_setting_and_a_second_call_skips_it(tmp_path):
    out = tmp_path / "fidelity.jsonl"
    argv = ["--settings", "s4:newton:-:-", "--engine", "mujoco_cpu", "--n", "3", "--updates", "2",
            "--runs-root", str(tmp_path / "runs"), "--json", str(out)]
    assert nav_fidelity.main(argv) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(rows) == 1
    r = rows[0]
    assert (r["setting"], r["substeps"], r["solver"], r["iterations"], r["engine"]) == (
        "s4:newton:-:-", 4, "newton", None, "mujoco_cpu")
    assert r["updates"] == 2 and r["s_per_update_median"] > 0
    assert 0 <= r["robots_turned_over"] <= 3 and r["constraint_rows_peak_share_max"] is None  # C engine: no buffers
    config = json.loads((tmp_path / "runs" / "fidelity_s4_newton_d_d_seed0" / "config.json").read_text())
    assert config["lr"] == 1e-6 and config["sim"]["substeps"] == 4 and config["init_checkpoint"] == "default"
    assert nav_fidelity.main(argv) == 0  # measured already: not run again
    assert len(out.read_text().splitlines()) == 1
