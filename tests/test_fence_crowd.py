# SPDX-License-Identifier: Apache-2.0
"""benchmarks/fence_crowd.py: the circular fence's radius and the zones it counts robots in."""

from __future__ import annotations

import numpy as np
import pytest
from scriptload import load_script

from warpswarm.scenes import find_scene, load_scene


@pytest.fixture(scope="module")
def crowd():
    return load_script("benchmarks/fence_crowd.py")


def test_fence_radius_is_the_circular_fences(crowd):
    radius = crowd.fence_radius(load_scene(find_scene("circular_fence")))
    # 5.9 m centre line; segment centres sit a little inside it (chords)
    assert 5.8 < radius <= 5.9


def test_zone_counts_split_by_distance_from_the_centre(crowd):
    r = 5.9
    band = crowd.AT_FENCE_BAND
    xy = np.array([[0.0, 0.0], [r - band - 0.01, 0.0], [0.0, r - band + 0.01], [r - 0.01, 0.0], [r + 0.01, 0.0],
                   [8.0, 3.0]])
    assert crowd.zone_counts(xy, r) == {"inside": 2, "at_fence": 2, "outside": 2}


def test_bad_input_exits_non_zero_and_writes_nothing(crowd, tmp_path, capsys):
    out = tmp_path / "crowd.json"
    assert crowd.main(["--n", "500", "--json", str(out)]) == 2
    assert crowd.main(["--policy", str(tmp_path / "missing.pt"), "--json", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert not out.exists()
