# SPDX-License-Identifier: Apache-2.0
"""Evaluation snapshots: an episode killed mid-way continues from its snapshot to the same result on the CPU."""

import numpy as np
import pytest

from warpswarm.evaluate import EvalError, evaluate
from warpswarm.world import SwarmWorld

SCENE, N, SECONDS = "position_exchange", 4, 1.0  # 60 frames


class Killed(Exception):
    pass


def _kill_after(monkeypatch, steps: int) -> None:
    """Make SwarmWorld.step raise after ``steps`` control steps (a process killed mid-episode)."""
    real = SwarmWorld.step
    count = {"n": 0}

    def step(self):
        if count["n"] == steps:
            raise Killed
        count["n"] += 1
        real(self)

    monkeypatch.setattr(SwarmWorld, "step", step)


def _killed_evaluation(monkeypatch, steps: int, snap, **kw) -> None:
    """Start an evaluation that snapshots after every frame and is killed after ``steps`` control steps."""
    with monkeypatch.context() as m:
        _kill_after(m, steps)
        with pytest.raises(Killed):
            evaluate(SCENE, N, snapshot=snap, snapshot_every_s=0.0, **kw)
    assert snap.is_file()


@pytest.mark.parametrize("method", [{"policy": "default"}, {"controller": "flocking"}])
def test_killed_episode_resumes_to_the_same_result(tmp_path, monkeypatch, method):
    kw = {"seconds": SECONDS, "device": "cpu", "progress": False, **method}
    whole = evaluate(SCENE, N, **kw)

    snap = tmp_path / "episode.snapshot.pt"
    _killed_evaluation(monkeypatch, 37, snap, **kw)

    resumed = evaluate(SCENE, N, snapshot=snap, **kw)
    assert resumed["config"]["resumed_at_frame"] == 37
    assert "resumed_at_frame" not in whole["config"]
    assert resumed["per_seed"] == whole["per_seed"]
    for a, b in zip(whole["traces"], resumed["traces"], strict=True):
        for name in ("t", "share", "min_robot", "min_obstacle"):
            np.testing.assert_array_equal(a[name], b[name])


def test_snapshot_of_another_episode_is_refused(tmp_path, monkeypatch):
    snap = tmp_path / "episode.snapshot.pt"
    kw = {"seconds": SECONDS, "device": "cpu", "progress": False, "controller": "straight", "loco": "none"}
    _killed_evaluation(monkeypatch, 5, snap, **kw)
    with pytest.raises(EvalError, match="another episode.*robots"):
        evaluate(SCENE, N - 1, snapshot=snap, **kw)
    assert snap.is_file()  # left for the episode it belongs to


def test_snapshot_with_a_retrained_policy_at_the_same_path_is_refused(tmp_path, monkeypatch):
    import shutil

    from warpswarm.checkpoints import DEFAULT_NAV_CHECKPOINT

    policy, snap = tmp_path / "nav.pt", tmp_path / "episode.snapshot.pt"
    shutil.copy(DEFAULT_NAV_CHECKPOINT, policy)
    kw = {"seconds": SECONDS, "device": "cpu", "progress": False, "policy": str(policy)}
    _killed_evaluation(monkeypatch, 5, snap, **kw)
    policy.write_bytes(policy.read_bytes() + b"\0")  # another file under the same name
    with pytest.raises(EvalError, match="another episode.*policy_sha256"):
        evaluate(SCENE, N, snapshot=snap, **kw)


def test_snapshot_holds_the_metrics_and_a_recorded_one_is_taken_up(tmp_path, monkeypatch):
    """The evaluation's snapshot keeps the metrics' state, not the frames; a snapshot that ``record_episode`` wrote
    (the frames, as before the metrics were streamed) resumes to the same result, its frames fed to the metrics."""
    import torch

    import warpswarm.evaluate as ev

    kw = {"seconds": SECONDS, "device": "cpu", "progress": False, "policy": "default"}
    whole = evaluate(SCENE, N, **kw)

    small = tmp_path / "metrics.snapshot.pt"
    _killed_evaluation(monkeypatch, 20, small, **kw)
    saved = torch.load(small, weights_only=True)
    assert "metrics" in saved and "frames" not in saved and saved["frame"] == 20

    recorded = tmp_path / "frames.snapshot.pt"
    with monkeypatch.context() as m:
        m.setattr(ev, "run_episode", lambda world, driver, frames, **k: ev.record_episode(world, driver, frames, **k))
        _killed_evaluation(monkeypatch, 29, recorded, **kw)
    assert "frames" in torch.load(recorded, weights_only=True)
    resumed = evaluate(SCENE, N, snapshot=recorded, **kw)
    assert resumed["config"]["resumed_at_frame"] == 29
    assert resumed["per_seed"] == whole["per_seed"]
