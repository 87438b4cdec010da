# SPDX-License-Identifier: Apache-2.0
"""benchmarks/nav_saturation.py: a fresh network is alive, one whose depth branch blew up is saturated and constant."""

import torch
from scriptload import load_script


def test_a_blown_up_depth_branch_saturates_the_gru_and_flattens_the_output(tmp_path, capsys):
    from warpswarm.policies import NavPolicy

    mod = load_script("benchmarks/nav_saturation.py")
    torch.manual_seed(1)
    fresh = mod.probe(NavPolicy())
    assert fresh["depth_features"] < 0.1 and fresh["gru_saturated"] == 0.0 and fresh["output_spread"] > 0
    blown = NavPolicy()
    with torch.no_grad():  # every depth weight the same positive value: the features grow layer by layer
        for layer in (blown.stem[0], blown.stem[2], blown.stem[4], blown.stem[7]):
            layer.weight.fill_(0.05)
    b = mod.probe(blown)
    assert b["depth_features"] > 100 * fresh["depth_features"] and b["gru_saturated"] > 0.3
    assert b["output_spread"] < fresh["output_spread"]
    ckpt = tmp_path / "blown.pt"
    torch.save({"models": {"nav": blown.state_dict()}}, ckpt)
    out = tmp_path / "sat.json"
    assert mod.main([str(ckpt), "--json", str(out)]) == 0 and str(ckpt) in out.read_text()
    assert mod.main([str(tmp_path / "missing.pt")]) == 2 and "no checkpoint" in capsys.readouterr().err
