# SPDX-License-Identifier: Apache-2.0
"""Multi-process training on the CPU: two gloo processes (torchrun) against one process over the union of their
environments, same seeds."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
# depth noise is keyed by the robot's index inside its process, so it is switched off for this comparison
COMMON = ["--scene", "position_exchange", "--envs", "2", "--robots-per-env", "4", "--opt-steps", "1",
          "--sim-steps-per-opt-step", "8", "--sim.device", "cpu", "--force", "--no-camera.noise.enabled"]


@pytest.mark.skipif(shutil.which("torchrun") is None and not (Path(sys.executable).parent / "torchrun").exists(),
                    reason="torchrun not installed")
def test_two_gloo_ranks_match_one_process_over_the_union(tmp_path):
    torchrun = str(Path(sys.executable).parent / "torchrun") if (Path(sys.executable).parent / "torchrun").exists() \
        else shutil.which("torchrun")
    single = subprocess.run([sys.executable, str(ROOT / "train" / "nav.py"), *COMMON, "--runs-root", str(tmp_path),
                             "--run-name", "single", "--dump-params", str(tmp_path / "single")],
                            capture_output=True, text=True, timeout=600)
    assert single.returncode == 0, single.stderr[-2000:]
    ddp = subprocess.run([torchrun, "--nproc-per-node=2", str(ROOT / "train" / "nav.py"), *COMMON,
                          "--runs-root", str(tmp_path), "--run-name", "ddp", "--dump-params", str(tmp_path / "ddp")],
                         capture_output=True, text=True, timeout=900)
    assert ddp.returncode == 0, ddp.stderr[-3000:]
    r0 = torch.load(tmp_path / "ddp.rank0.pt")
    r1 = torch.load(tmp_path / "ddp.rank1.pt")
    one = torch.load(tmp_path / "single.rank0.pt")
    saved = torch.load(tmp_path / "ddp" / "checkpoints" / "latest.pt", weights_only=True)["models"]["nav"]
    for k in r0:
        assert torch.equal(r0[k], r1[k]), f"ranks differ in {k}"
        torch.testing.assert_close(r0[k], one[k], atol=1e-5, rtol=0)
        assert torch.equal(saved[k], r0[k])  # rank 0's checkpoint holds the updated weights
    # only rank 0 wrote a run folder, checkpoints and logs
    assert (tmp_path / "ddp" / "metrics.jsonl").is_file()
