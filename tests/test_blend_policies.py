# SPDX-License-Identifier: Apache-2.0
"""benchmarks/blend_policies.py: the ends give back the inputs, the middle is the parameter-wise mean, bad inputs
exit 2 with nothing written."""

import torch
from scriptload import load_script


def _checkpoint(path, seed):
    from warpswarm.policies import LocoPolicy

    torch.manual_seed(seed)
    torch.save({"models": {"loco": LocoPolicy().state_dict()}, "step": 1}, path)
    return path


def test_blend_ends_and_middle(tmp_path, capsys):
    from warpswarm.checkpoints import load_loco_policy, policy_state_dict

    mod = load_script("benchmarks/blend_policies.py")
    a, b = _checkpoint(tmp_path / "a.pt", 0), _checkpoint(tmp_path / "b.pt", 1)
    sa, sb = policy_state_dict(a, "loco"), policy_state_dict(b, "loco")
    for alpha, want in ((0.0, sa), (1.0, sb)):
        out = tmp_path / f"blend{alpha}.pt"
        assert mod.main([str(a), str(b), "--alpha", str(alpha), "--out", str(out)]) == 0
        got = load_loco_policy(out).state_dict()  # loads where the tools load a policy
        assert all(torch.equal(got[k], want[k]) for k in want)
    out = tmp_path / "mid.pt"
    assert mod.main([str(a), str(b), "--alpha", "0.25", "--out", str(out)]) == 0
    got = policy_state_dict(out, "loco")
    for k in sa:
        assert torch.allclose(got[k], 0.75 * sa[k] + 0.25 * sb[k], atol=1e-6)
    assert not torch.equal(got["net.0.weight"], sa["net.0.weight"])  # (zero-initialised biases blend to zero)
    assert torch.load(out, weights_only=True)["blend"]["alpha"] == 0.25
    assert "% of |A|" in capsys.readouterr().out


def test_blend_rejects_bad_inputs(tmp_path, capsys):
    mod = load_script("benchmarks/blend_policies.py")
    a = _checkpoint(tmp_path / "a.pt", 0)
    out = tmp_path / "out.pt"
    assert mod.main([str(a), str(tmp_path / "missing.pt"), "--alpha", "0.5", "--out", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert mod.main([str(a), str(a), "--alpha", "0.5", "--kind", "nav", "--out", str(out)]) == 2
    assert "no 'nav' policy" in capsys.readouterr().err
    bad = torch.load(a, weights_only=True)
    bad["models"]["loco"]["net.0.weight"] = torch.zeros(3, 3)
    torch.save(bad, tmp_path / "bad.pt")
    assert mod.main([str(a), str(tmp_path / "bad.pt"), "--alpha", "0.5", "--out", str(out)]) == 2
    assert "shape" in capsys.readouterr().err
    assert not out.exists()
    try:
        mod.main([str(a), str(a), "--alpha", "0.5", "--out", str(a)])
    except SystemExit as e:
        assert e.code == 2
    else:
        raise AssertionError("--out over an input was accepted")
