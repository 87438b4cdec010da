# SPDX-License-Identifier: Apache-2.0
"""Depth-camera configuration (Intel RealSense D435i depth stream) and the policy-input normalisation.

The simulated camera is a pinhole with the D435i depth field of view (about 87 deg x 58 deg), rendered at the
policy's tile size (16 x 12 by default) with optional internal supersampling. Depth conventions, applied in
this order (see :func:`warpswarm_kernels.raycast.cast_depth_rays`):

1. Each ray reads its nearest hit. Depth is *planar* (distance along the optical axis, what the D435i
   reports) unless ``planar_depth=False``, which gives the range along the ray.
2. A ray that hits nothing closer than ``max_range`` reads ``max_range`` exactly (no noise).
3. Hits get Gaussian noise whose standard deviation grows with the square of the distance (stereo depth
   error: ``sigma = std_base + std_quadratic * d^2``), then are clipped to ``[min_range, max_range]``.
   An obstacle closer than ``min_range`` therefore reads ``min_range``: the policy sees "as close as it
   gets" rather than a hole. (The real D435i returns 0 there; deployment must map those zeros the same way.)
4. With ``supersample = s > 1`` the ``s x s`` rays of a pixel are reduced by their minimum (nearest
   obstacle wins), as DiffPhysDrone reduced its 64 x 48 render to 16 x 12, so thin obstacles are not lost.
5. Each output pixel is invalid with probability ``hole_prob``; an invalid pixel reads ``max_range`` by
   default (``hole_reads_max=True``) or 0.0. Zero would read as the *nearest* value after
   :func:`normalize_depth`, which is why far is the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import warp as wp
from warpswarm_kernels.raycast import normalize_depth_values

NORMALIZE_NEAR = 0.3
"""Lower clamp of :func:`normalize_depth` [m] (DiffPhysDrone)."""
NORMALIZE_FAR = 24.0
"""Upper clamp of :func:`normalize_depth` [m] (DiffPhysDrone); beyond the D435i's 10 m range."""


@dataclass(frozen=True, kw_only=True)
class DepthNoiseConfig:
    """Sim-to-real noise of the depth image; seeded and switchable off.

    The noise stream is seeded per sensor and advances by one frame on every render, on the device.
    The quadratic coefficient follows Intel's stereo RMS-error model ``d^2 * subpixel / (focal_px * baseline)``:
    for the D435i (baseline 50 mm, 848 px wide at 87 deg, subpixel 0.08) it is about 0.0036 1/m; the default
    is somewhat larger to cover textureless surfaces.
    """

    enabled: bool = True
    """Turn every noise term on or off; off makes the render deterministic."""
    seed: int = 0
    """Base seed of the per-sensor noise stream [-]."""
    std_base: float = 0.005
    """Distance-independent standard deviation [m]."""
    std_quadratic: float = 0.005
    """Coefficient of the squared depth in the standard deviation [1/m] (sigma = std_base + this * d^2)."""
    hole_prob: float = 0.02
    """Probability that an output pixel is invalid (a hole) [-]."""
    hole_reads_max: bool = True
    """Holes read ``max_range`` if True, 0.0 if False [m]."""

    def __post_init__(self) -> None:
        if self.std_base < 0.0 or self.std_quadratic < 0.0:
            raise ValueError("noise standard deviations must be non-negative")
        if not 0.0 <= self.hole_prob <= 1.0:
            raise ValueError(f"hole_prob must be in [0, 1], got {self.hole_prob}")


@dataclass(frozen=True, kw_only=True)
class CameraConfig:
    """Forward depth camera on the trunk of every robot (D435i depth stream, rendered at policy resolution).

    Camera frame: +x forward along the optical axis, +y left, +z up; it is placed on the trunk by
    ``mount_pos`` and the roll-pitch-yaw angles ``mount_rpy_deg`` (extrinsic x-y-z; positive pitch looks down).
    """

    width: int = 16
    """Output image width W [px]."""
    height: int = 12
    """Output image height H [px]."""
    hfov_deg: float = 87.0
    """Horizontal field of view [deg]."""
    vfov_deg: float = 58.0
    """Vertical field of view [deg]."""
    min_range: float = 0.3
    """Nearest valid depth [m]; closer hits read this value."""
    max_range: float = 10.0
    """Farthest valid depth [m]; misses and farther hits read this value."""
    mount_pos: tuple[float, float, float] = (0.33, 0.0, 0.04)
    """Camera origin in the trunk frame [m] (the Go2 ``front_camera`` site)."""
    mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Camera roll, pitch (positive looks down), yaw relative to the trunk [deg]."""
    supersample: int = 1
    """Rays per pixel along each axis [-]; 4 renders 64 x 48 rays and keeps the nearest of each 4 x 4 block."""
    planar_depth: bool = True
    """Planar depth along the optical axis (as the D435i) if True, range along the ray if False."""
    noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    """Noise model (set ``DepthNoiseConfig(enabled=False)`` for a deterministic render)."""

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1 or self.supersample < 1:
            raise ValueError("width, height and supersample must be positive")
        if not (0.0 < self.hfov_deg < 180.0 and 0.0 < self.vfov_deg < 180.0):
            raise ValueError("fields of view must be in (0, 180) deg")
        if not 0.0 <= self.min_range < self.max_range:
            raise ValueError("need 0 <= min_range < max_range")

    @property
    def tan_half_fov(self) -> tuple[float, float]:
        """``(tan(hfov / 2), tan(vfov / 2))`` [-]."""
        return math.tan(math.radians(self.hfov_deg) / 2.0), math.tan(math.radians(self.vfov_deg) / 2.0)

    @property
    def hole_value(self) -> float:
        """Depth written to invalid pixels [m]."""
        return self.max_range if self.noise.hole_reads_max else 0.0

    def mount_quat(self) -> np.ndarray:
        """Camera orientation in the trunk frame, quaternion ``xyzw`` [-], float64 shape [4]."""
        roll, pitch, yaw = (math.radians(a) for a in self.mount_rpy_deg)
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        # q = q_yaw * q_pitch * q_roll (extrinsic x, then y, then z)
        return np.array(
            [
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
                cr * cp * cy + sr * sp * sy,
            ]
        )

    def ray_directions(self) -> np.ndarray:
        """Camera-frame ray directions of the internal (supersampled) grid, float64 [H*s, W*s, 3].

        Planar mode gives un-normalised ``(1, y, z)`` directions, so the ray parameter is the planar depth;
        range mode gives unit directions. Row 0 is the top of the image, column 0 its left.
        """
        tan_h, tan_v = self.tan_half_fov
        rows = self.height * self.supersample
        cols = self.width * self.supersample
        u = (np.arange(cols) + 0.5) / cols
        v = (np.arange(rows) + 0.5) / rows
        d = np.empty((rows, cols, 3))
        d[..., 0] = 1.0
        d[..., 1] = ((1.0 - 2.0 * u) * tan_h)[None, :]
        d[..., 2] = ((1.0 - 2.0 * v) * tan_v)[:, None]
        if not self.planar_depth:
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d


def normalize_depth(
    depth: np.ndarray | wp.array,
    out: np.ndarray | wp.array | None = None,
    near: float = NORMALIZE_NEAR,
    far: float = NORMALIZE_FAR,
) -> np.ndarray | wp.array:
    """Policy input from depth: ``3 / clamp(depth, near, far) - 0.6`` (DiffPhysDrone's inverse depth).

    Near obstacles give large values (9.4 at 0.3 m), the D435i's 10 m maximum gives -0.3, and 24 m would
    give -0.475. The transform is monotone decreasing, so the nearest-depth (min) pooling of the sensor is
    the max pooling of DiffPhysDrone's inverse-depth image.

    Args:
        depth: depth [m], a numpy array (any shape) or a contiguous float32 ``wp.array`` (any shape).
        out: optional output of the same kind and shape (may be ``depth`` itself for in place); a new array
            is allocated when None.
        near: lower clamp [m].
        far: upper clamp [m].

    Returns:
        The normalised values, numpy in / numpy out, ``wp.array`` in / ``wp.array`` out (on the same
        device, computed by one Warp launch, so ``wp.to_torch`` reads it without a copy).
    """
    if isinstance(depth, np.ndarray):
        value = 3.0 / np.clip(depth, near, far) - 0.6
        if out is None:
            return value
        out[...] = value
        return out

    if not isinstance(depth, wp.array):
        raise TypeError(f"depth must be a numpy array or a wp.array, got {type(depth).__name__}")
    if out is None:
        out = wp.empty(depth.shape, dtype=depth.dtype, device=depth.device)
    if out.shape != depth.shape:
        raise ValueError(f"out shape {out.shape} does not match depth shape {depth.shape}")
    flat_in = depth.reshape(-1)
    flat_out = out.reshape(-1)
    wp.launch(
        normalize_depth_values,
        dim=flat_in.shape[0],
        inputs=[flat_in, float(near), float(far)],
        outputs=[flat_out],
        device=depth.device,
    )
    return out


POLICY_CAMERA = CameraConfig(supersample=4)
"""The camera the navigation policy trains and runs with: 4 x 4 rays per pixel (64 x 48) reduced to 16 x 12 by
nearest-depth pooling, as the paper's predecessor did. At one ray per pixel another Go2 1.7 m straight ahead
changed 0 of 192 pixels (rear view) and a broadside Go2 at 4 m none; with 4 x 4 rays 12 and 2 pixels
(``tests/test_camera_visibility.py``)."""

