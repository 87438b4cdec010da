# SPDX-License-Identifier: Apache-2.0
"""The experiment script's result table (benchmarks/experiments.py)."""

import json

from scriptload import load_script


def _module():
    return load_script("benchmarks/experiments.py")


def test_table_rows_sorted_by_setting_with_dotted_names(tmp_path):
    mod = _module()
    for setting, method, succ in (("1.0", "ours", 3), ("0.5", "straight", 4), ("0.5", "ours", 5)):
        agg = {"robots_mean": 5.0, "outcomes": {"success": succ, "timeout": 5 - succ, "turnover": 0},
               "time_to_50_s_mean": None, "mean_speed_mps_mean": 0.5}
        (tmp_path / f"{setting}_{method}.json").write_text(json.dumps({"aggregate": agg}))
    table = mod.write_table(tmp_path).read_text().splitlines()
    assert table[2].startswith("| 0.5 | ours | 5 | 5 / 0 / 0 | — |")
    assert table[3].startswith("| 0.5 | straight | 5 | 4 / 1 / 0 |")
    assert table[4].startswith("| 1.0 | ours | 5 | 3 / 2 / 0 |")
    assert "0.50" in table[4]


def test_unknown_single_without_checkpoint_fails(tmp_path):
    mod = _module()
    assert mod.main(["gap", "--methods", "single", "--settings", "0.5", "--out", str(tmp_path)]) == 2
    assert not list((tmp_path / "gap").glob("*.json"))


def test_bad_choices_fail_before_any_run(tmp_path, capsys):
    mod = _module()
    # an unknown method after a valid one, an unknown setting, a missing checkpoint: exit 2, nothing written
    assert mod.main(["gap", "--methods", "straight", "nonsense", "--out", str(tmp_path)]) == 2
    assert "unknown method 'nonsense'" in capsys.readouterr().err
    assert mod.main(["fence", "--settings", "24", "25", "--methods", "straight", "--out", str(tmp_path)]) == 2
    assert "no setting 25" in capsys.readouterr().err
    assert mod.main(["gap", "--methods", "straight", "ours", "--policy", str(tmp_path / "missing.pt"),
                     "--out", str(tmp_path)]) == 2
    assert "missing.pt" in capsys.readouterr().err
    assert not list(tmp_path.rglob("*.json"))
