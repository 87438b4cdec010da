# SPDX-License-Identifier: Apache-2.0
"""Export the navigation policy for deployment: TorchScript, ONNX and a JSON sidecar.

Both artefacts compute one recurrent step with the GRU state as an explicit input and output::

    out [n, 4], h_new [n, 192] = policy(depth [n, 1, 12, 16], obs [n, 9], h [n, 192])

with a dynamic batch axis ``n``. Start an episode with ``h = 0`` and feed ``h_new`` back at every 15 Hz step.
The GRU cell is written out gate by gate (:class:`NavPolicyExport`) so the graph uses only MatMul, Sigmoid, Tanh and
elementwise ops, which every ONNX runtime supports; it is checked against ``torch.nn.GRUCell`` in the tests.

The sidecar (``<name>.json``) tells a deployment everything outside the weights: the camera model and depth
normalisation (from :mod:`warpswarm.camera`), the observation and output layouts with units
(:mod:`warpswarm.policies`), the output-to-command mapping and its bounds, the control rate, and the SHA-256 of the
checkpoint and of the weights.

ONNX export uses torch's TorchScript-based exporter (``dynamo=False``): it needs only the ``onnx`` package, while the
torch.export-based default also needs ``onnxscript``.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from warpswarm.camera import NORMALIZE_FAR, NORMALIZE_NEAR, POLICY_CAMERA, CameraConfig
from warpswarm.config import NavTrainConfig, config_from_dict
from warpswarm.policies import (
    DEFAULT_MAX_HEADING_OFFSET,
    DEFAULT_MAX_YAW_RATE,
    NAV_ACTION_DIM,
    NAV_ACTION_FIELDS,
    NAV_DEPTH_SHAPE,
    NAV_HIDDEN_DIM,
    NAV_OBS_DIM,
    NAV_OBS_FIELDS,
    NavPolicy,
    field_slices,
)
from warpswarm.runs import read_checkpoint

__all__ = [
    "SIDECAR_FORMAT",
    "NavPolicyExport",
    "ExportedFiles",
    "export_nav_policy",
    "export_nav_checkpoint",
    "nav_policy_metadata",
    "file_sha256",
    "state_dict_sha256",
]

SIDECAR_FORMAT = "warpswarm-nav-policy/1"
INPUT_NAMES = ("depth", "obs", "h")
OUTPUT_NAMES = ("out", "h_new")


class NavPolicyExport(nn.Module):
    """A :class:`~warpswarm.policies.NavPolicy` step with an explicit, gate-by-gate GRU cell.

    Args:
        policy: Trained policy; its weights are copied (later training does not change the export).
    """

    def __init__(self, policy: NavPolicy) -> None:
        super().__init__()
        self.stem = copy.deepcopy(policy.stem)
        self.obs_proj = copy.deepcopy(policy.obs_proj)
        self.head = copy.deepcopy(policy.head)
        gru = policy.gru
        if gru.bias_ih is None or gru.bias_hh is None:
            raise ValueError("NavPolicyExport expects a GRUCell with biases")
        self.w_ih = nn.Parameter(gru.weight_ih.detach().clone())
        self.w_hh = nn.Parameter(gru.weight_hh.detach().clone())
        self.b_ih = nn.Parameter(gru.bias_ih.detach().clone())
        self.b_hh = nn.Parameter(gru.bias_hh.detach().clone())
        self.slope = float(policy.act.negative_slope)
        self.eval()

    def forward(self, depth: torch.Tensor, obs: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step.

        Args:
            depth: [n, 1, 12, 16] normalised depth.
            obs: [n, 9] observation.
            h: [n, 192] GRU state.

        Returns:
            (out [n, 4], h_new [n, 192]).
        """
        x = F.leaky_relu(self.stem(depth) + self.obs_proj(obs), self.slope)
        gi = torch.matmul(x, self.w_ih.t()) + self.b_ih
        gh = torch.matmul(h, self.w_hh.t()) + self.b_hh
        i_r, i_z, i_n = gi.chunk(3, dim=1)
        h_r, h_z, h_n = gh.chunk(3, dim=1)
        r = torch.sigmoid(i_r + h_r)
        z = torch.sigmoid(i_z + h_z)
        n = torch.tanh(i_n + r * h_n)
        h_new = n + z * (h - n)  # = (1 - z) * n + z * h, torch.nn.GRUCell's update
        return self.head(F.leaky_relu(h_new, self.slope)), h_new


class ExportedFiles(NamedTuple):
    """Paths written by :func:`export_nav_policy`."""

    torchscript: Path
    onnx: Path | None
    sidecar: Path


def file_sha256(path: Path | str) -> str:
    """Hex SHA-256 of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def state_dict_sha256(module: nn.Module) -> str:
    """Hex SHA-256 over a module's parameter/buffer names, shapes, dtypes and bytes (sorted by name)."""
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        t = tensor.detach().cpu().contiguous()
        digest.update(f"{name}|{tuple(t.shape)}|{t.dtype}|".encode())
        digest.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return digest.hexdigest()


def _fields_json(fields) -> list[dict[str, Any]]:
    slices = field_slices(fields)
    return [{"name": f.name, "start": slices[f.name].start, "stop": slices[f.name].stop, "size": f.size,
             "unit": f.unit, "scale": f.scale, "description": f.description} for f in fields]


def nav_policy_metadata(policy: NavPolicy, *, camera: CameraConfig | None = None, control_hz: float = 15.0,
                        max_yaw_rate: float = DEFAULT_MAX_YAW_RATE,
                        max_heading_offset: float = DEFAULT_MAX_HEADING_OFFSET,
                        checkpoint: Path | str | None = None) -> dict[str, Any]:
    """The sidecar content (JSON-safe dict) for a navigation policy.

    Args:
        policy: The policy being exported.
        camera: Camera model used in training; defaults to :data:`warpswarm.camera.POLICY_CAMERA`.
        control_hz: Policy rate [Hz].
        max_yaw_rate: Yaw-rate bound of :func:`warpswarm.policies.nav_command` [rad/s].
        max_heading_offset: Heading-offset bound of :func:`warpswarm.policies.nav_command` [rad].
        checkpoint: Checkpoint file the weights came from (hashed), if any.

    Returns:
        The metadata dict.
    """
    camera = camera or POLICY_CAMERA
    if (camera.height, camera.width) != NAV_DEPTH_SHAPE[1:]:
        raise ValueError(f"camera renders {camera.height}x{camera.width}, the policy takes {NAV_DEPTH_SHAPE[1:]}")
    return {
        "format": SIDECAR_FORMAT,
        "control_rate_hz": control_hz,
        "inputs": [
            {"name": "depth", "shape": ["n", *NAV_DEPTH_SHAPE], "dtype": "float32",
             "description": "normalised depth image, row 0 = top, column 0 = left"},
            {"name": "obs", "shape": ["n", NAV_OBS_DIM], "dtype": "float32", "description": "see observation"},
            {"name": "h", "shape": ["n", NAV_HIDDEN_DIM], "dtype": "float32",
             "description": "GRU state: zeros at episode start, then the previous h_new"},
        ],
        "outputs": [
            {"name": "out", "shape": ["n", NAV_ACTION_DIM], "dtype": "float32", "description": "see action"},
            {"name": "h_new", "shape": ["n", NAV_HIDDEN_DIM], "dtype": "float32",
             "description": "GRU state to feed back as h"},
        ],
        "camera": {
            "width_px": camera.width,
            "height_px": camera.height,
            "hfov_deg": camera.hfov_deg,
            "vfov_deg": camera.vfov_deg,
            "min_range_m": camera.min_range,
            "max_range_m": camera.max_range,
            "planar_depth": camera.planar_depth,
            "mount_pos_m": list(camera.mount_pos),
            "mount_rpy_deg": list(camera.mount_rpy_deg),
            "frame": "trunk; camera +x forward (optical axis), +y left, +z up",
            "pixel_reduction": (f"nearest of {camera.supersample}x{camera.supersample} rays per pixel" if
                                camera.supersample > 1 else "one ray through each pixel centre"),
        },
        "depth_normalisation": {
            "formula": "x = 3 / clamp(d, near, far) - 0.6",
            "near_m": NORMALIZE_NEAR,
            "far_m": NORMALIZE_FAR,
            "before": f"depth is clipped to [{camera.min_range}, {camera.max_range}] m (nearer obstacles read "
                      f"{camera.min_range} m); pixels without a return read {camera.hole_value} m",
        },
        "observation": _fields_json(NAV_OBS_FIELDS),
        "observation_frames": "yaw frame: world rotated by the robot's yaw (x forward, y left, z up); "
                              "body frame: the trunk frame",
        "action": _fields_json(NAV_ACTION_FIELDS),
        "command_mapping": {
            "velocity_yaw_frame_m_s": "max_speed * u * tanh(|u|) / |u|, u = out[0:2]",
            "yaw_rate_rad_s": "max_yaw_rate * tanh(out[2])",
            "heading_rad": "yaw + max_heading_offset * tanh(out[3])",
            "max_yaw_rate_rad_s": max_yaw_rate,
            "max_heading_offset_rad": max_heading_offset,
        },
        "weights_sha256": state_dict_sha256(policy),
        "checkpoint": None if checkpoint is None else {"file": Path(checkpoint).name,
                                                       "sha256": file_sha256(checkpoint)},
    }


def export_nav_policy(policy: NavPolicy, out_dir: Path | str, *, name: str = "nav_policy",
                      camera: CameraConfig | None = None, control_hz: float = 15.0,
                      max_yaw_rate: float = DEFAULT_MAX_YAW_RATE,
                      max_heading_offset: float = DEFAULT_MAX_HEADING_OFFSET,
                      checkpoint: Path | str | None = None, onnx: bool = True, opset: int = 17) -> ExportedFiles:
    """Write ``<name>.pt`` (TorchScript), ``<name>.onnx`` and ``<name>.json`` into ``out_dir``.

    Args:
        policy: Navigation policy (any device; exported on the CPU in float32).
        out_dir: Output folder (created).
        name: File stem.
        camera: Camera model for the sidecar.
        control_hz: Policy rate for the sidecar [Hz].
        max_yaw_rate: Command bound for the sidecar [rad/s].
        max_heading_offset: Command bound for the sidecar [rad].
        checkpoint: Source checkpoint to hash into the sidecar.
        onnx: Also write the ONNX file (needs the ``onnx`` package).
        opset: ONNX opset.

    Returns:
        :class:`ExportedFiles`.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cpu_policy = copy.deepcopy(policy).cpu().float().eval()
    module = NavPolicyExport(cpu_policy)
    metadata = nav_policy_metadata(cpu_policy, camera=camera, control_hz=control_hz, max_yaw_rate=max_yaw_rate,
                                   max_heading_offset=max_heading_offset, checkpoint=checkpoint)

    ts_path = out_dir / f"{name}.pt"
    with warnings.catch_warnings():
        # torch.jit is deprecated in Python-side torch, but a TorchScript file is still what libtorch (C++) loads.
        warnings.simplefilter("ignore", DeprecationWarning)
        scripted = torch.jit.script(module)
    scripted.save(str(ts_path), _extra_files={"warpswarm.json": json.dumps(metadata)})

    onnx_path = None
    if onnx:
        import onnx as onnx_lib

        onnx_path = out_dir / f"{name}.onnx"
        example = (torch.zeros(1, *NAV_DEPTH_SHAPE), torch.zeros(1, NAV_OBS_DIM), torch.zeros(1, NAV_HIDDEN_DIM))
        buf = io.BytesIO()
        with warnings.catch_warnings():
            # The TorchScript-based exporter is deprecated in favour of the torch.export one (needs onnxscript).
            warnings.simplefilter("ignore", DeprecationWarning)
            torch.onnx.export(module, example, buf, dynamo=False, input_names=list(INPUT_NAMES),
                              output_names=list(OUTPUT_NAMES), opset_version=opset,
                              dynamic_axes={k: {0: "n"} for k in INPUT_NAMES + OUTPUT_NAMES})
        model = onnx_lib.load_from_string(buf.getvalue())
        entry = model.metadata_props.add()
        entry.key, entry.value = "warpswarm", json.dumps(metadata)
        onnx_lib.checker.check_model(model)
        onnx_lib.save(model, str(onnx_path))

    sidecar = out_dir / f"{name}.json"
    metadata["files"] = {"torchscript": ts_path.name, "onnx": None if onnx_path is None else onnx_path.name}
    sidecar.write_text(json.dumps(metadata, indent=2) + "\n")
    return ExportedFiles(ts_path, onnx_path, sidecar)


def export_nav_checkpoint(checkpoint: Path | str, out_dir: Path | str, *, model_key: str = "nav",
                          **kwargs: Any) -> ExportedFiles:
    """Export the navigation policy stored in a training checkpoint (:mod:`warpswarm.runs` format).

    The camera model, policy rate and command bounds default to those of the :class:`NavTrainConfig` stored in
    the checkpoint (when it has one).

    Args:
        checkpoint: Checkpoint file.
        out_dir: Output folder.
        model_key: Name of the policy in the checkpoint's ``models``.
        **kwargs: Forwarded to :func:`export_nav_policy` (``camera``, ``control_hz``, bounds, ``name``, ...),
            overriding the stored config.

    Returns:
        :class:`ExportedFiles`.

    Raises:
        warpswarm.runs.CheckpointNotFoundError: No such file.
        KeyError: No model of that name in the checkpoint.
    """
    payload = read_checkpoint(checkpoint)
    if model_key not in payload["models"]:
        raise KeyError(f"{checkpoint}: no model {model_key!r} (has {sorted(payload['models'])})")
    policy = NavPolicy()
    policy.load_state_dict(payload["models"][model_key])
    if payload.get("config") is not None:
        cfg = config_from_dict(NavTrainConfig, payload["config"])
        defaults = {"camera": cfg.camera, "control_hz": cfg.policy_hz, "max_yaw_rate": cfg.max_yaw_rate,
                    "max_heading_offset": cfg.max_heading_offset}
        kwargs = {**defaults, **kwargs}
    return export_nav_policy(policy, out_dir, checkpoint=checkpoint, **kwargs)
