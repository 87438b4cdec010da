# SPDX-License-Identifier: Apache-2.0
"""The trot-controller sweep script (benchmarks/teacher_sweep.py)."""

import json

import pytest
from scriptload import load_script


def test_unknown_controller_setting_exits_2(capsys):
    mod = load_script("benchmarks/teacher_sweep.py")
    assert mod.main(["default,bogus=1", "--speeds", "1.0", "--conditions", "forward"]) == 2
    assert "unknown controller setting 'bogus'" in capsys.readouterr().err


def test_variant_line_reports_rmse_bias_sway_and_yaw_rate(capsys):
    mod = load_script("benchmarks/teacher_sweep.py")
    assert mod.main(["slow_yaw_gain=6", "--speeds", "1.0", "--conditions", "forward", "--robots", "2",
                     "--seconds", "2.5"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["variant"] == "slow_yaw_gain=6"
    rmse, falls = line["rmse_falls"]["forward_1"]
    d = line["detail"]["forward_1"]
    assert falls == 0 and set(d) == {"bias", "sway", "yaw_rate"}
    # the split of the evaluation: RMSE^2 = bias^2 + fluctuation^2 >= bias^2 + sway^2 (rounded to 3 digits)
    assert rmse ** 2 >= d["bias"] ** 2 + d["sway"] ** 2 - 2e-3
    assert rmse == pytest.approx((d["bias"] ** 2 + d["sway"] ** 2) ** 0.5, abs=0.02)


def test_setting_without_a_number_exits_2(capsys):
    mod = load_script("benchmarks/teacher_sweep.py")
    assert mod.main(["yaw_gain", "--speeds", "1.0"]) == 2
    assert "needs a number" in capsys.readouterr().err
