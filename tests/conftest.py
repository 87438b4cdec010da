# SPDX-License-Identifier: Apache-2.0
"""Shared pytest fixtures: a ``device`` fixture over every Warp device present (GPU cases skip cleanly) and a
locomotion checkpoint whose robots collapse."""

import pytest
import warp as wp

wp.config.quiet = True


def _devices() -> list[str]:
    return ["cpu", "cuda:0"]


@pytest.fixture(params=_devices())
def device(request) -> str:
    """Each available Warp device; ``cuda:0`` is skipped where Warp sees no GPU."""
    if request.param.startswith("cuda") and not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    return request.param


@pytest.fixture
def collapsing_loco_checkpoint(tmp_path) -> str:
    """A locomotion checkpoint that drives every joint 2.5 rad off the stance pose: its robots collapse."""
    import torch

    from warpswarm.policies import LocoPolicy

    policy = LocoPolicy()
    with torch.no_grad():
        last = [m for m in policy.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.fill_(2.5)
    ckpt = tmp_path / "collapse.pt"
    torch.save({"models": {"loco": policy.state_dict()}}, ckpt)
    return str(ckpt)
