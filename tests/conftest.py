# SPDX-License-Identifier: Apache-2.0
"""Shared pytest fixtures: a ``device`` fixture over every Warp device present (GPU cases skip cleanly)."""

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
