# SPDX-License-Identifier: Apache-2.0
"""Navigation policy export: gate-by-gate GRU, TorchScript and ONNX parity over recurrent steps, sidecar."""

import json

import numpy as np
import pytest
import torch

from warpswarm import export as E
from warpswarm import policies as P
from warpswarm import runs as R
from warpswarm.camera import CameraConfig
from warpswarm.config import NavTrainConfig

STEPS = 4
TOL = 1e-5
# torch.jit.load is deprecated on the Python side; TorchScript files remain what libtorch deployments load.
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")


def _policy(seed=0):
    torch.manual_seed(seed)
    policy = P.NavPolicy()
    with torch.no_grad():
        policy.head.weight.mul_(1000.0)  # undo the 0.01 init (and more) so outputs are O(1)
    return policy.eval()


def _inputs(n, steps=STEPS, seed=1):
    g = torch.Generator().manual_seed(seed)
    depth = 3.0 / torch.empty(steps, n, 1, 12, 16).uniform_(0.3, 10.0, generator=g) - 0.6
    obs = torch.randn(steps, n, 9, generator=g)
    return depth, obs


def _rollout(step_fn, depth, obs):
    h = torch.zeros(depth.shape[1], P.NAV_HIDDEN_DIM)
    outs, hs = [], []
    for t in range(depth.shape[0]):
        out, h = step_fn(depth[t], obs[t], h)
        outs.append(out)
        hs.append(h)
    return torch.stack(outs), torch.stack(hs)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    policy = _policy()
    out_dir = tmp_path_factory.mktemp("export")
    ckpt = out_dir / "ckpt.pt"
    R.save_checkpoint(ckpt, 7, models={"nav": policy})
    files = E.export_nav_policy(policy, out_dir, checkpoint=ckpt)
    return policy, files, ckpt


def test_explicit_gru_matches_eager_policy():
    policy = _policy()
    module = E.NavPolicyExport(policy)
    depth, obs = _inputs(5)
    with torch.no_grad():
        ref = _rollout(policy, depth, obs)
        got = _rollout(module, depth, obs)
    assert ref[0].abs().max() > 0.5  # outputs are not trivially small
    for a, b in zip(ref, got):
        torch.testing.assert_close(b, a, atol=TOL, rtol=0)


def test_torchscript_parity_any_batch(exported):
    policy, files, _ = exported
    scripted = torch.jit.load(str(files.torchscript))
    for n in (1, 6):
        depth, obs = _inputs(n)
        with torch.no_grad():
            ref = _rollout(policy, depth, obs)
            got = _rollout(scripted, depth, obs)
        for a, b in zip(ref, got):
            torch.testing.assert_close(b, a, atol=TOL, rtol=0)
    extra = {"warpswarm.json": ""}
    torch.jit.load(str(files.torchscript), _extra_files=extra)
    assert json.loads(extra["warpswarm.json"])["format"] == E.SIDECAR_FORMAT


def test_onnx_model_is_valid_and_matches(exported):
    onnx = pytest.importorskip("onnx")
    policy, files, _ = exported
    model = onnx.load(str(files.onnx))
    onnx.checker.check_model(model)
    assert [i.name for i in model.graph.input] == ["depth", "obs", "h"]
    assert [o.name for o in model.graph.output] == ["out", "h_new"]
    assert {p.key for p in model.metadata_props} == {"warpswarm"}
    ort = pytest.importorskip("onnxruntime")
    session = ort.InferenceSession(str(files.onnx), providers=["CPUExecutionProvider"])

    def step(depth, obs, h):
        out, h_new = session.run(None, {"depth": depth.numpy(), "obs": obs.numpy(), "h": h.numpy()})
        return torch.from_numpy(out), torch.from_numpy(h_new)

    for n in (1, 3):
        depth, obs = _inputs(n)
        with torch.no_grad():
            ref = _rollout(policy, depth, obs)
        got = _rollout(step, depth, obs)
        for a, b in zip(ref, got):
            np.testing.assert_allclose(b.numpy(), a.numpy(), atol=TOL, rtol=0)


def test_sidecar_contents(exported):
    policy, files, ckpt = exported
    meta = json.loads(files.sidecar.read_text())
    assert meta["format"] == E.SIDECAR_FORMAT and meta["control_rate_hz"] == 15.0
    cam = meta["camera"]
    assert (cam["width_px"], cam["height_px"], cam["hfov_deg"], cam["vfov_deg"]) == (16, 12, 87.0, 58.0)
    assert (cam["min_range_m"], cam["max_range_m"]) == (0.3, 10.0)
    assert meta["depth_normalisation"]["formula"] == "x = 3 / clamp(d, near, far) - 0.6"
    names = [(f["name"], f["start"], f["stop"]) for f in meta["observation"]]
    assert names == [("target_velocity", 0, 2), ("max_speed", 2, 3), ("base_velocity", 3, 5), ("yaw_rate", 5, 6),
                     ("up_body", 6, 9)]
    assert all(f["unit"] for f in meta["observation"])
    assert [f["name"] for f in meta["action"]] == ["velocity", "yaw_rate", "heading_offset"]
    assert meta["checkpoint"]["sha256"] == E.file_sha256(ckpt)
    assert meta["weights_sha256"] == E.state_dict_sha256(policy)
    assert meta["files"] == {"torchscript": files.torchscript.name, "onnx": files.onnx.name}
    assert [i["shape"] for i in meta["inputs"]] == [["n", 1, 12, 16], ["n", 9], ["n", 192]]


def test_weights_hash_changes_with_weights():
    a, b = _policy(0), _policy(0)
    assert E.state_dict_sha256(a) == E.state_dict_sha256(b)
    with torch.no_grad():
        b.head.weight[0, 0] += 1e-6
    assert E.state_dict_sha256(a) != E.state_dict_sha256(b)


def test_export_from_checkpoint_uses_stored_config(tmp_path):
    policy = _policy(3)
    cfg = NavTrainConfig(max_yaw_rate=0.7, camera=CameraConfig(max_range=8.0))
    ckpt = tmp_path / "latest.pt"
    R.save_checkpoint(ckpt, 5, models={"nav": policy}, config=cfg)
    files = E.export_nav_checkpoint(ckpt, tmp_path / "out", onnx=False)
    assert files.onnx is None
    meta = json.loads(files.sidecar.read_text())
    assert meta["command_mapping"]["max_yaw_rate_rad_s"] == 0.7 and meta["camera"]["max_range_m"] == 8.0
    assert meta["weights_sha256"] == E.state_dict_sha256(policy)
    scripted = torch.jit.load(str(files.torchscript))
    depth, obs = _inputs(2, steps=1)
    h = torch.zeros(2, 192)
    with torch.no_grad():
        torch.testing.assert_close(scripted(depth[0], obs[0], h)[0], policy(depth[0], obs[0], h)[0], atol=TOL, rtol=0)
    with pytest.raises(KeyError, match="loco"):
        E.export_nav_checkpoint(ckpt, tmp_path / "o2", model_key="loco")
    with pytest.raises(R.CheckpointNotFoundError):
        E.export_nav_checkpoint(tmp_path / "missing.pt", tmp_path / "o3")
