# SPDX-License-Identifier: Apache-2.0
"""The teacher-fit diagnostic (benchmarks/teacher_fit.py)."""

import json

from scriptload import load_script


def test_bad_teacher_settings_exit_2_before_any_simulation(capsys):
    mod = load_script("benchmarks/teacher_fit.py")
    assert mod.main(["default", "yaw_gain"]) == 2
    assert "is not KEY=VALUE" in capsys.readouterr().err
    assert mod.main(["slow_forward_only=maybe"]) == 2
    assert "needs a number or true/false" in capsys.readouterr().err
    assert mod.main(["bogus=1"]) == 2
    assert "teacher 'bogus=1'" in capsys.readouterr().err


def test_parse_variant_reads_numbers_and_flags():
    mod = load_script("benchmarks/teacher_fit.py")
    assert mod.parse_variant("default") == {}
    assert mod.parse_variant("slow_yaw_gain=6,slow_forward_only=true") == {"slow_yaw_gain": 6.0,
                                                                           "slow_forward_only": True}


def test_fit_scores_what_the_inputs_can_explain():
    """Labels that depend on a hidden input: the held-out error drops once that input is given."""
    import torch

    mod = load_script("benchmarks/teacher_fit.py")
    g = torch.Generator().manual_seed(0)
    seen, hidden = torch.randn(4000, 3, generator=g), torch.randn(4000, 1, generator=g)
    y = torch.cat([seen[:, :1] * 0.5, hidden], dim=1)
    train, test = torch.arange(3200), torch.arange(3200, 4000)
    without = float(mod.fit(seen, y, train, test, updates=300).mean())
    with_hidden = float(mod.fit(torch.cat([seen, hidden], 1), y, train, test, updates=300).mean())
    assert without > 0.4  # half the label variance (1.0 of the hidden column over 2 columns) is unexplained
    assert with_hidden < 0.1 * without


def test_a_short_recording_reports_every_input_set(tmp_path):
    import math

    mod = load_script("benchmarks/teacher_fit.py")
    out = tmp_path / "fit.json"
    assert mod.main(["default", "--robots", "2", "--windows", "2", "--updates", "30", "--inputs", "obs",
                     "obs+vel+yaw", "--json", str(out)]) == 0
    (line,) = json.loads(out.read_text())
    assert line["teacher"] == "default" and line["frames"] == 2 * 2 * 20 and line["label_var"] > 0
    assert all(math.isfinite(line[k]) and line[k] > 0 for k in ("mse_obs", "mse_obs+vel+yaw"))
