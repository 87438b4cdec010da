# SPDX-License-Identifier: Apache-2.0
"""Torch bridge: surrogate rollouts and their loss terms recorded on a ``wp.Tape``, gradients returned to torch.

:class:`NavigationSurrogate` (point mass, navigation losses) and :class:`LocomotionSurrogate` (single rigid body,
locomotion losses) each own every Warp array they need, allocated once for fixed shapes. Per training window the
caller hands in the simulated trajectory with ``set_episode(...)`` (detached data), then calls the surrogate with the
policy outputs; the call is a ``torch.autograd.Function`` returning the per-term loss means (for
:mod:`warpswarm.losses`) and the surrogate states, all differentiable.

Warp interop rules followed (``docs/user_guide/interoperability/pytorch.rst``):

* every Warp launch runs on torch's current stream (``wp.stream_from_torch``) on CUDA;
* incoming gradients are copied into preallocated ``.grad`` arrays, never attached with ``wp.from_torch``;
* input gradients are cloned out before the next backward zeroes them, and backward can run several times on the
  same forward (``retain_graph=True``) with identical results;
* nothing is allocated per call, so forward and backward are each captured once as a graph (``use_graph=True``;
  CUDA graphs on GPU, Warp's CPU graphs on CPU) and replayed; the capture runs on a private stream and the
  replay on torch's stream. With ``use_graph=False`` every call records a fresh tape with plain launches, which
  an outer ``torch.cuda.graph`` capture can include.

A surrogate instance holds one rollout at a time: a second forward overwrites the first one's arrays, and the
backward of the first then re-runs its forward from the saved inputs before differentiating. Calling
``set_episode``/``set_obstacles`` between a forward and its backward is an error.

dtype ``torch.float32`` for training and ``torch.float64`` for gradient checks; CPU and CUDA.
"""

from __future__ import annotations

import abc
import contextlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import warp as wp
from torch.autograd.function import once_differentiable
from warpswarm_kernels.legs import STANCE_POSE
from warpswarm_kernels.losses_loco import LOCO_LOSS_TERMS, loco_loss_kernels
from warpswarm_kernels.losses_nav import NAV_LOSS_TERMS, nav_loss_kernels
from warpswarm_kernels.pointmass import point_mass_kernels, types_for
from warpswarm_kernels.proximity import proximity_kernels
from warpswarm_kernels.rigidbody import rigid_body_kernels

from warpswarm.losses import LocoLossConfig, NavLossConfig

__all__ = [
    "LocoOutputs",
    "LocomotionSurrogate",
    "NavOutputs",
    "NavigationSurrogate",
    "RigidBodyParams",
    "go2_rigid_body",
    "sample_point_mass_response",
]

_SCALARS = {torch.float32: wp.float32, torch.float64: wp.float64}
GO2_XML = Path(__file__).with_name("assets") / "go2.xml"


class _TapeEngine(abc.ABC):
    """Preallocated arrays, one tape, and optional forward/backward graphs.

    Subclasses allocate their arrays, register differentiable inputs and outputs, and implement ``_prepare``
    (forward-only work before the tape) and ``_record`` (launches recorded on the tape).
    """

    def __init__(self, device: torch.device | str, dtype: torch.dtype, use_graph: bool) -> None:
        if dtype not in _SCALARS:
            raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        wp.init()
        torch_device = torch.device(device)
        if torch_device.type == "cuda" and torch_device.index is None:
            torch_device = torch.device("cuda", torch.cuda.current_device())
        self.torch_device = torch_device
        self.device = wp.device_from_torch(torch_device)
        self.torch_dtype = dtype
        self.scalar = _SCALARS[dtype]
        self.use_graph = use_graph
        self.tape = wp.Tape()
        self.generation = 0
        self.episode = 0
        self._graphs: tuple | None = None
        self._capture_stream: wp.Stream | None = None
        self._inputs: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._outputs: list[tuple[torch.Tensor, torch.Tensor, tuple[int, ...]]] = []
        self._output_grads: list[wp.array] = []
        self._zero_on_backward: list[wp.array] = []

    # -- allocation helpers ---------------------------------------------------------------------------------
    def _array(self, shape, dtype, requires_grad: bool = False) -> wp.array:
        return wp.zeros(shape, dtype=dtype, device=self.device, requires_grad=requires_grad)

    def _register_input(self, arr: wp.array) -> None:
        self._inputs.append((wp.to_torch(arr, requires_grad=False), wp.to_torch(arr.grad, requires_grad=False)))
        self._zero_on_backward.append(arr.grad)

    def _register_output(self, arr: wp.array, shape: tuple[int, ...]) -> None:
        self._outputs.append((wp.to_torch(arr, requires_grad=False), wp.to_torch(arr.grad, requires_grad=False), shape))
        self._output_grads.append(arr.grad)

    @staticmethod
    def _view(arr: wp.array) -> torch.Tensor:
        return wp.to_torch(arr, requires_grad=False)

    def _stream_scope(self) -> contextlib.AbstractContextManager:
        if self.device.is_cuda:
            return wp.ScopedStream(wp.stream_from_torch(torch.cuda.current_stream(self.torch_device)))
        return wp.ScopedDevice(self.device)

    def _load(self, view: torch.Tensor, value, name: str) -> None:
        value = torch.as_tensor(value, device=self.torch_device)
        if value.numel() == view.numel():
            view.copy_(value.reshape(view.shape))
        elif view.shape[-1] == 3 and value.shape[-1] == 2 and value.numel() * 3 == view.numel() * 2:
            # planar vectors: z = 0
            view[..., :2].copy_(value.reshape(*view.shape[:-1], 2))
            view[..., 2].zero_()
        else:
            raise ValueError(f"{name}: expected shape {tuple(view.shape)}, got {tuple(value.shape)}")

    def _bump_episode(self) -> None:
        self.episode += 1

    def invalidate_graphs(self) -> None:
        """Forget the captured graphs (after arrays were reallocated); the next forward captures again."""
        self._graphs = None

    # -- forward / backward ---------------------------------------------------------------------------------
    @abc.abstractmethod
    def _prepare(self) -> None:
        """Untaped set-up before each forward (copy the initial state, zero the loss accumulators)."""

    @abc.abstractmethod
    def _record(self) -> None:
        """Launch the window's kernels; called inside ``wp.Tape()`` (and inside graph capture on CUDA)."""

    def _forward_eager(self) -> None:
        self._reset_tape()
        self._prepare()
        with self.tape:
            self._record()

    def _reset_tape(self) -> None:
        """Clear the recorded launches, zero the gradients the last backward wrote, and forget those arrays.

        ``wp.Tape.reset`` zeroes every gradient the tape has ever registered and keeps them all. ``_record`` passes
        per-step views (``self.pos[k]``), which are new array objects every window, so the registry grew by a window's
        worth each step and zeroing it took ever longer: on the CPU, where no graph is captured, a locomotion update
        slowed from 0.39 s to 1.40 s over 2,750 updates (two runs on two cores). The zeroing is the same (the
        forgotten views alias the preallocated arrays' gradients, and the next backward registers them again).
        """
        self.tape.reset()
        self.tape.gradients.clear()

    def _backward_eager(self) -> None:
        for grad in self._zero_on_backward:
            grad.zero_()
        self.tape.backward()

    def _capture(self) -> None:
        # warm-up loads the modules and checks the launches before anything is captured
        self._forward_eager()
        self._backward_eager()
        if self.device.is_cuda and self._capture_stream is None:
            # torch's default stream is the legacy one, which cannot capture: capture on our own stream
            self._capture_stream = wp.Stream(self.device)
        scope = wp.ScopedStream(self._capture_stream) if self.device.is_cuda else contextlib.nullcontext()
        with scope:
            self._reset_tape()
            with wp.ScopedCapture(device=self.device, force_module_load=False) as forward:
                self._prepare()
                with self.tape:
                    self._record()
            with wp.ScopedCapture(device=self.device, force_module_load=False) as backward:
                self._backward_eager()
        self._graphs = (forward.graph, backward.graph)

    def run_forward(self) -> None:
        """Evaluate the rollout and the loss terms from the arrays' current contents (current Warp stream)."""
        if self.use_graph:
            if self._graphs is None:
                self._capture()
            wp.capture_launch(self._graphs[0])
        else:
            self._forward_eager()
        self.generation += 1

    def run_backward(self) -> None:
        """Back-propagate the gradients held by the output arrays' ``.grad`` into the inputs' ``.grad``."""
        if self.use_graph:
            wp.capture_launch(self._graphs[1])
        else:
            self._backward_eager()

    # -- torch side -----------------------------------------------------------------------------------------
    def _load_inputs(self, tensors: Sequence[torch.Tensor]) -> None:
        for (view, _), t in zip(self._inputs, tensors, strict=True):
            self._load(view, t.detach(), "input")

    def _read_outputs(self) -> tuple[torch.Tensor, ...]:
        return tuple(view.clone().reshape(shape) for view, _, shape in self._outputs)

    def _load_output_grads(self, grads: Sequence[torch.Tensor | None]) -> None:
        for (_, grad_view, _), grad, g in zip(self._outputs, self._output_grads, grads, strict=True):
            if g is None:
                grad.zero_()  # a memset on the current stream
            else:
                grad_view.copy_(g.reshape(grad_view.shape))

    def _read_input_grads(self, shapes: Sequence[torch.Size]) -> tuple[torch.Tensor, ...]:
        grads = []
        for (view, grad_view), shape in zip(self._inputs, shapes, strict=True):
            if view.shape[-1] == 3 and shape[-1] == 2 and math.prod(shape) * 3 == view.numel() * 2:
                grads.append(grad_view[..., :2].clone().reshape(shape))
            else:
                grads.append(grad_view.clone().reshape(shape))
        return tuple(grads)

    def _apply(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        for t in inputs:
            if t.device != self.torch_device:
                raise ValueError(f"input on {t.device}, surrogate on {self.torch_device}")
        return _SurrogateFunction.apply(self, *inputs)


class _SurrogateFunction(torch.autograd.Function):
    """Runs an engine's forward (tape) and backward; see the module docstring for the rules it follows."""

    @staticmethod
    def forward(ctx, engine: _TapeEngine, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        with engine._stream_scope():
            engine._load_inputs(inputs)
            engine.run_forward()
            outputs = engine._read_outputs()
        ctx.engine = engine
        ctx.generation = engine.generation
        ctx.episode = engine.episode
        ctx.shapes = [t.shape for t in inputs]
        ctx.save_for_backward(*inputs)
        return outputs

    @staticmethod
    @once_differentiable
    def backward(ctx, *grads: torch.Tensor | None) -> tuple[torch.Tensor | None, ...]:
        engine: _TapeEngine = ctx.engine
        if ctx.episode != engine.episode:
            raise RuntimeError("set_episode/set_obstacles was called between this forward and its backward")
        with engine._stream_scope():
            if ctx.generation != engine.generation:
                # another forward reused the arrays: recompute this one from its saved inputs
                engine._load_inputs(ctx.saved_tensors)
                engine.run_forward()
                ctx.generation = engine.generation
            engine._load_output_grads(grads)
            engine.run_backward()
            input_grads = engine._read_input_grads(ctx.shapes)
        return (None, *input_grads)


# ---------------------------------------------------------------------------------------------------------------
# Navigation: point mass + proximity + navigation losses
# ---------------------------------------------------------------------------------------------------------------


class NavOutputs(NamedTuple):
    """Outputs of :class:`NavigationSurrogate` (all differentiable w.r.t. the commands and headings).

    Attributes:
        terms: [8] window mean of each navigation term, :data:`NAV_LOSS_TERMS` order (unweighted).
        positions: [T+1, n, 3] surrogate positions p[0..T] [m].
        velocities: [T, n, 3] surrogate velocities v[0..T-1] (delayed, lagged commands) [m/s].
        clearance: [T, n] clearance d at p[1..T] [m].
        approach_speed: [T, n] approach speed v_obs toward the nearest obstacle [m/s].
    """

    terms: torch.Tensor
    positions: torch.Tensor
    velocities: torch.Tensor
    clearance: torch.Tensor
    approach_speed: torch.Tensor


def sample_point_mass_response(
    num_robots: int,
    dt: float,
    *,
    generator: torch.Generator | None = None,
    rate_mean: float = 12.0,
    rate_std: float = 1.2,
    delay_steps: tuple[int, int] = (1, 2),
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-robot response randomisation of the point mass, as in DiffPhysDrone.

    Args:
        num_robots: robots n.
        dt: surrogate step the lag runs at [s].
        generator: torch RNG.
        rate_mean: mean of the lag rate lambda [1/s].
        rate_std: standard deviation of lambda [1/s].
        delay_steps: inclusive range of the delay [control steps].

    Returns:
        delay [n] int32 [control steps] and alpha [n] float32 = exp(-lambda dt), the retained fraction per step.
    """
    rate = rate_mean + rate_std * torch.randn(num_robots, generator=generator)
    delay = torch.randint(delay_steps[0], delay_steps[1] + 1, (num_robots,), generator=generator)
    return delay.to(torch.int32), torch.exp(-rate.clamp(min=0.0) * dt).to(torch.float32)


class NavigationSurrogate(_TapeEngine):
    """Point-mass surrogate with the navigation losses, bridged to torch.

    Surrogate step ``k`` (``T = num_control_steps * decimation`` steps of ``dt``) uses the command of control step
    ``k // decimation - delay``, lags it, integrates, and is pinned to the simulated position (``pin=True``).
    Clearance and approach speed are evaluated at ``p[k+1]`` with the step's velocity ``(p[k+1] - p[k]) / dt``
    (the simulated one in the forward pass, the surrogate's ``v[k]`` in the backward pass); other robots are
    obstacles at their simulated positions (detached).

    Args:
        num_robots: robots n (``num_envs * robots_per_env``).
        num_control_steps: policy steps per window T_c.
        decimation: surrogate steps per control step (60 Hz / 15 Hz = 4).
        dt: surrogate step [s].
        robots_per_env: robots sharing an environment (default: all).
        history_steps: commands kept from before the window H (>= max delay, >= 1) [control steps].
        grad_decay: gradient factor per second through time (0.4 in the predecessor); None disables.
        body_radius: the robot's own disc radius subtracted from every distance [m].
        robot_radius: disc radius of the other robots [m].
        loss: loss weights/options (default: the paper's).
        pin: pin the surrogate to the simulated positions with the detached residual (False: free rollout).
        dtype: torch.float32 or torch.float64.
        device: torch device.
        use_graph: capture forward and backward as graphs.
    """

    def __init__(
        self,
        *,
        num_robots: int,
        num_control_steps: int,
        decimation: int = 4,
        dt: float = 1.0 / 60.0,
        robots_per_env: int | None = None,
        history_steps: int = 2,
        grad_decay: float | None = 0.4,
        body_radius: float = 0.3,
        robot_radius: float = 0.3,
        loss: NavLossConfig | None = None,
        pin: bool = True,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
        use_graph: bool = True,
    ) -> None:
        super().__init__(device, dtype, use_graph)
        robots_per_env = num_robots if robots_per_env is None else robots_per_env
        if num_robots % robots_per_env:
            raise ValueError("num_robots must be a multiple of robots_per_env")
        if history_steps < 1:
            raise ValueError("history_steps must be >= 1")
        self.loss = NavLossConfig() if loss is None else loss
        self.num_robots = n = num_robots
        self.num_control_steps = tc = num_control_steps
        self.decimation = decimation
        self.num_steps = t = num_control_steps * decimation
        self.num_envs = num_robots // robots_per_env
        self.robots_per_env = robots_per_env
        self.dt = dt
        self.decay = 1.0 if grad_decay is None else grad_decay**dt
        self.body_radius = body_radius
        self.robot_radius = robot_radius
        self.pin = pin
        S = self.scalar
        V2 = types_for(S).V2
        V3 = types_for(S).V3
        self._k_pm = point_mass_kernels(S)
        self._k_px = proximity_kernels(S)
        self._k_loss = nav_loss_kernels(S)

        self.p = self._array((t + 1, n), V3, True)
        self.v = self._array((t, n), V3, True)
        self.residual = self._array((t, n), V3)
        self.cmd = self._array((tc, n), V3, True)
        self.heading = self._array((tc, n), V3, True)
        self.cmd_history = self._array((history_steps, n), V3)
        self.delay = self._array(n, wp.int32)
        self.alpha = self._array(n, S)
        self.v_init = self._array(n, V3)
        self.p_sim = self._array((t + 1, n), V3)
        self.v_tgt = self._array((tc, n), V3)
        self.p_query = self.p_sim[1:] if pin else self._array((t, n), V3)
        self.nearest_distance = self._array((t, n), S)
        self.nearest_normal = self._array((t, n), V3)
        self.nearest_kind = self._array((t, n), wp.int32) if self.loss.robots_apart else None
        self.d = self._array((t, n), S, True)
        self.v_obs = self._array((t, n), S, True)
        self.terms = self._array(len(NAV_LOSS_TERMS), S, True)
        enabled = [int(w != 0.0) for w in self.loss.weights().values()]
        moving_average = self.loss.velocity_form == "moving_average_smooth_l1"
        command_enabled = list(enabled)
        command_enabled[NAV_LOSS_TERMS.index("velocity")] = 0 if moving_average else enabled[0]
        self._moving_average = moving_average and enabled[0] != 0
        self.enabled = wp.array(enabled, dtype=wp.int32, device=self.device)
        self.command_enabled = wp.array(command_enabled, dtype=wp.int32, device=self.device)
        self._cylinders = self._array(1, V3)
        self._cylinder_offsets = self._array(self.num_envs + 1, wp.int32)
        self._box_poses = self._array(1, V3)
        self._box_half = self._array(1, V2)
        self._box_offsets = self._array(self.num_envs + 1, wp.int32)
        self._p_steps = [self.p[k] for k in range(t + 1)]
        self._v_steps = [self.v[k] for k in range(t)]
        self._r_steps = [self.residual[k] for k in range(t)]
        self._psim_steps = [self.p_sim[k] for k in range(t + 1)]

        self._register_input(self.cmd)
        self._register_input(self.heading)
        self._register_output(self.terms, (len(NAV_LOSS_TERMS),))
        self._register_output(self.p, (t + 1, n, 3))
        self._register_output(self.v, (t, n, 3))
        self._register_output(self.d, (t, n))
        self._register_output(self.v_obs, (t, n))
        wp.synchronize_device(self.device)  # the allocations ran on Warp's stream, the calls use torch's

    def set_episode(
        self,
        *,
        positions: torch.Tensor,
        initial_velocity: torch.Tensor,
        command_history: torch.Tensor,
        delay: torch.Tensor,
        alpha: torch.Tensor,
        target_velocity: torch.Tensor,
    ) -> None:
        """Load the detached data of one window.

        Args:
            positions: [T+1, n, 3] simulated base positions p_sim[0..T] [m] (p_sim[0] starts the surrogate; with
                ``pin=False`` the rest only place the other robots).
            initial_velocity: [n, 2|3] lagged command before step 0 (the surrogate velocity v[-1]) [m/s].
            command_history: [H, n, 2|3] commands of the H control steps before the window, newest last [m/s].
            delay: [n] command delay [control steps].
            alpha: [n] lag retention per surrogate step, exp(-lambda dt) [-].
            target_velocity: [T_c, n, 2|3] target velocity per control step [m/s].
        """
        with torch.no_grad(), self._stream_scope():
            self._load(self._view(self.p_sim), positions, "positions")
            self._load(self._view(self.v_init), initial_velocity, "initial_velocity")
            self._load(self._view(self.cmd_history), command_history, "command_history")
            self._load(self._view(self.delay), torch.as_tensor(delay).to(torch.int32), "delay")
            self._load(self._view(self.alpha), alpha, "alpha")
            self._load(self._view(self.v_tgt), target_velocity, "target_velocity")
        self._bump_episode()

    def set_obstacles(
        self,
        cylinders: Sequence[np.ndarray | Sequence] | None = None,
        boxes: Sequence[np.ndarray | Sequence] | None = None,
    ) -> None:
        """Static geometry per environment (xy plane); reallocates and forgets captured graphs.

        Args:
            cylinders: per environment, [m_e, 3] vertical cylinders (cx, cy, radius) [m]; None: none.
            boxes: per environment, [b_e, 5] boxes (cx, cy, yaw, half_x, half_y) [m, m, rad, m, m]; None: none.
        """
        S = self.scalar
        V2 = types_for(S).V2
        V3 = types_for(S).V3
        np_dtype = np.float32 if S is wp.float32 else np.float64

        def pack(per_env, width):
            per_env = [[] for _ in range(self.num_envs)] if per_env is None else per_env
            if len(per_env) != self.num_envs:
                raise ValueError(f"expected geometry for {self.num_envs} environments, got {len(per_env)}")
            rows = [np.asarray(g, dtype=np_dtype).reshape(-1, width) for g in per_env]
            offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int32)
            data = np.concatenate(rows) if offsets[-1] else np.zeros((1, width), np_dtype)
            return data, offsets

        cyl, cyl_offsets = pack(cylinders, 3)
        box, box_offsets = pack(boxes, 5)
        with self._stream_scope():
            self._cylinders = wp.array(cyl, dtype=V3, device=self.device)
            self._cylinder_offsets = wp.array(cyl_offsets, dtype=wp.int32, device=self.device)
            self._box_poses = wp.array(np.ascontiguousarray(box[:, :3]), dtype=V3, device=self.device)
            self._box_half = wp.array(np.ascontiguousarray(box[:, 3:]), dtype=V2, device=self.device)
            self._box_offsets = wp.array(box_offsets, dtype=wp.int32, device=self.device)
        self.invalidate_graphs()
        self._bump_episode()

    def _prepare(self) -> None:
        wp.launch(self._k_pm.copy_positions, dim=(1, self.num_robots), inputs=[self.p_sim[0:1]],
                  outputs=[self.p[0:1]], device=self.device, record_tape=False)  # fmt: skip
        self.terms.zero_()

    def _record(self) -> None:
        k_pm, k_px, k_loss = self._k_pm, self._k_px, self._k_loss
        n, t, tc = self.num_robots, self.num_steps, self.num_control_steps
        S = self.scalar
        pin = int(self.pin)
        for k in range(t):
            v_prev = self.v_init if k == 0 else self._v_steps[k - 1]
            wp.launch(
                k_pm.step_point_mass,
                dim=n,
                inputs=[self._p_steps[k], v_prev, self.cmd, self.cmd_history, self.delay, self.alpha,
                        self._psim_steps[k + 1], k, self.decimation, S(self.dt), S(self.decay), pin],
                outputs=[self._v_steps[k], self._p_steps[k + 1], self._r_steps[k]],
                device=self.device,
            )  # fmt: skip
        if not self.pin:
            wp.launch(k_pm.copy_positions, dim=(t, n), inputs=[self.p[1:]], outputs=[self.p_query],
                      device=self.device, record_tape=False)  # fmt: skip
        apart = self.nearest_kind is not None
        wp.launch(
            k_px.find_nearest_obstacle_kind if apart else k_px.find_nearest_obstacle,
            dim=(t, n),
            inputs=[self.p_query, self.p_sim[1:], self._cylinders, self._cylinder_offsets, self._box_poses,
                    self._box_half, self._box_offsets, self.robots_per_env, S(self.robot_radius)],
            outputs=[self.nearest_distance, self.nearest_normal] + ([self.nearest_kind] if apart else []),
            device=self.device,
            record_tape=False,
        )  # fmt: skip
        wp.launch(
            k_px.evaluate_proximity,
            dim=(t, n),
            inputs=[self.p, self.p_query, self.nearest_distance, self.nearest_normal, S(self.dt),
                    S(self.body_radius)],
            outputs=[self.d, self.v_obs],
            device=self.device,
        )  # fmt: skip
        cfg = self.loss
        wp.launch(
            k_loss.accumulate_command_losses,
            dim=(tc, n),
            inputs=[self.cmd, self.cmd_history, self.heading, self.v_tgt, S(self.dt * self.decimation),
                    S(cfg.time_eps), S(cfg.cosine_eps), self.command_enabled, S(1.0 / (tc * n))],
            outputs=[self.terms],
            device=self.device,
        )  # fmt: skip
        if apart:
            wp.launch(
                k_loss.accumulate_proximity_losses_by_kind,
                dim=(t, n),
                inputs=[self.d, self.v_obs, self.nearest_kind, S(cfg.obstacle_margin), S(cfg.robot_margin),
                        S(cfg.obstacle_robot_scale), S(cfg.collision_sharpness), self.enabled, S(1.0 / (t * n))],
                outputs=[self.terms],
                device=self.device,
            )  # fmt: skip
        else:
            wp.launch(
                k_loss.accumulate_proximity_losses,
                dim=(t, n),
                inputs=[self.d, self.v_obs, S(cfg.obstacle_margin), S(cfg.collision_sharpness), self.enabled,
                        S(1.0 / (t * n))],
                outputs=[self.terms],
                device=self.device,
            )  # fmt: skip
        if self._moving_average:
            wp.launch(
                k_loss.accumulate_moving_average_velocity_loss,
                dim=(t, n),
                inputs=[self.p, self.v_tgt, self.decimation, cfg.velocity_window, S(self.dt), self.enabled,
                        S(1.0 / (t * n))],
                outputs=[self.terms],
                device=self.device,
            )  # fmt: skip

    def __call__(self, cmd: torch.Tensor, heading: torch.Tensor) -> NavOutputs:
        """Roll out the window and evaluate the navigation terms.

        Args:
            cmd: [T_c, n, 2|3] planned velocity from the navigation policy [m/s].
            heading: [T_c, n, 2|3] planned forward direction f [-].

        Returns:
            :class:`NavOutputs`, differentiable w.r.t. ``cmd`` and ``heading``.
        """
        return NavOutputs(*self._apply(cmd, heading))

    def residuals(self) -> torch.Tensor:
        """[T, n, 3] residual r[k] of the last forward [m] (how far the simulation departs from the point mass)."""
        return self._view(self.residual).clone()


# ---------------------------------------------------------------------------------------------------------------
# Locomotion: rigid body + swing feet + locomotion losses
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RigidBodyParams:
    """Lumped rigid body of the robot.

    Attributes:
        mass: total mass [kg].
        com: centre of mass in the trunk frame [m], shape (3,).
        inertia: inertia about the centre of mass in the trunk frame [kg m^2], shape (3, 3).
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


def go2_rigid_body(xml_path: str | Path | None = None) -> RigidBodyParams:
    """Trunk and legs of the Go2 lumped into one rigid body at the stance pose, computed once from the MJCF.

    Every body's mass and inertia (``go2.xml``) is placed with MuJoCo's forward kinematics at the stance joint
    angles with the trunk at the origin, and the inertias are summed about the common centre of mass with the
    parallel-axis theorem (``I = sum R_b I_b R_b^T + m_b (|r_b|^2 E - r_b r_b^T)``).

    Args:
        xml_path: MJCF path (default: ``warpswarm/assets/go2.xml``).
    """
    import mujoco  # noqa: PLC0415

    model = mujoco.MjModel.from_xml_path(str(GO2_XML if xml_path is None else xml_path))
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    data.qpos[3] = 1.0  # MuJoCo quaternion is wxyz
    data.qpos[7:19] = np.asarray(STANCE_POSE).reshape(-1)
    mujoco.mj_kinematics(model, data)
    bodies = range(1, model.nbody)
    masses = model.body_mass[1:]
    mass = float(masses.sum())
    com = (masses[:, None] * data.xipos[1:]).sum(axis=0) / mass
    inertia = np.zeros((3, 3))
    for b in bodies:
        rot = data.ximat[b].reshape(3, 3)
        r = data.xipos[b] - com
        parallel_axis = model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
        inertia += rot @ np.diag(model.body_inertia[b]) @ rot.T + parallel_axis
    return RigidBodyParams(mass=mass, com=tuple(com.tolist()), inertia=tuple(map(tuple, inertia.tolist())))


class LocoOutputs(NamedTuple):
    """Outputs of :class:`LocomotionSurrogate` (all differentiable w.r.t. the joint targets).

    Attributes:
        terms: [8] window mean of each locomotion term, :data:`LOCO_LOSS_TERMS` order (unweighted).
        positions: [T+1, n, 3] base positions [m].
        velocities: [T+1, n, 3] base linear velocities, world [m/s].
        orientations: [T+1, n, 4] base orientations, xyzw.
        angular_velocities: [T+1, n, 3] base angular velocities, trunk frame [rad/s].
        torques: [T, n, 12] PD torques [N m].
        feet: [T, n, 4, 3] foot-sphere centres at step k+1, world [m].
    """

    terms: torch.Tensor
    positions: torch.Tensor
    velocities: torch.Tensor
    orientations: torch.Tensor
    angular_velocities: torch.Tensor
    torques: torch.Tensor
    feet: torch.Tensor


class LocomotionSurrogate(_TapeEngine):
    """Single-rigid-body surrogate with the locomotion losses, bridged to torch.

    Args:
        num_robots: robots n.
        num_steps: control steps per window T.
        dt: control step [s].
        body: lumped rigid body (default: :func:`go2_rigid_body`).
        kp: PD stiffness [N m/rad].
        kd: PD damping [N m s/rad].
        gravity: gravity along z [m/s^2].
        grad_decay: gradient factor per second through time; None disables.
        loss: loss weights/options (default: the paper's).
        pin: pin every state to the simulation with the detached residual (False: free rollout).
        dtype: torch.float32 or torch.float64.
        device: torch device.
        use_graph: capture forward and backward as graphs.
    """

    def __init__(
        self,
        *,
        num_robots: int,
        num_steps: int,
        dt: float = 1.0 / 60.0,
        body: RigidBodyParams | None = None,
        kp: float = 40.0,
        kd: float = 1.0,
        gravity: float = -9.81,
        grad_decay: float | None = None,
        loss: LocoLossConfig | None = None,
        pin: bool = True,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
        use_graph: bool = True,
    ) -> None:
        super().__init__(device, dtype, use_graph)
        self.body = go2_rigid_body() if body is None else body
        self.loss = LocoLossConfig() if loss is None else loss
        self.num_robots = n = num_robots
        self.num_steps = t = num_steps
        self.dt = dt
        self.kp = kp
        self.kd = kd
        self.gravity = gravity
        self.decay = 1.0 if grad_decay is None else grad_decay**dt
        self.pin = pin
        S = self.scalar
        V3 = types_for(S).V3
        Q = types_for(S).Q
        M33 = types_for(S).M33
        self._k_rb = rigid_body_kernels(S)
        self._k_loss = loco_loss_kernels(S)
        inertia = np.asarray(self.body.inertia, dtype=np.float64)
        self._inertia = M33(inertia.reshape(-1).tolist())
        self._inertia_inv = M33(np.linalg.inv(inertia).reshape(-1).tolist())
        self._com = V3(*self.body.com)
        self._gravity = V3(0.0, 0.0, gravity)

        self.pos = self._array((t + 1, n), V3, True)
        self.vel = self._array((t + 1, n), V3, True)
        self.quat = self._array((t + 1, n), Q, True)
        self.ang_vel = self._array((t + 1, n), V3, True)
        self.sim_pos = self._array((t + 1, n), V3)
        self.sim_vel = self._array((t + 1, n), V3)
        self.sim_quat = self._array((t + 1, n), Q)
        self.sim_ang_vel = self._array((t + 1, n), V3)
        self.joint_target = self._array((t, n, 4), V3, True)
        self.joint_q = self._array((t + 1, n, 4), V3)
        self.joint_qd = self._array((t + 1, n, 4), V3)
        self.stance = self._array((t, n, 4), S)
        self.swing = self._array((t, n, 4), S)
        self.foot_ref = self._array((t, n, 4), V3)
        self.v_ref = self._array((t, n), V3)
        self.yaw_ref = self._array((t, n), S)
        self.yaw_rate_ref = self._array((t, n), S)
        self.torque = self._array((t, n, 4), V3, True)
        self.force = self._array((t, n, 4), V3)
        self.foot = self._array((t, n, 4), V3, True)
        self.residual_pos = self._array((t, n), V3)
        self.residual_vel = self._array((t, n), V3)
        self.residual_rot = self._array((t, n), V3)
        self.residual_ang_vel = self._array((t, n), V3)
        self.terms = self._array(len(LOCO_LOSS_TERMS), S, True)
        self.enabled = wp.array([int(w != 0.0) for w in self.loss.weights().values()], dtype=wp.int32,
                                device=self.device)  # fmt: skip
        self.joint_stance = wp.array(np.asarray(STANCE_POSE), dtype=V3, device=self.device)
        self.sim_quat.fill_(Q(0.0, 0.0, 0.0, 1.0))
        wp.synchronize_device(self.device)  # the allocations ran on Warp's stream, the calls use torch's

        self._register_input(self.joint_target)
        self._register_output(self.terms, (len(LOCO_LOSS_TERMS),))
        self._register_output(self.pos, (t + 1, n, 3))
        self._register_output(self.vel, (t + 1, n, 3))
        self._register_output(self.quat, (t + 1, n, 4))
        self._register_output(self.ang_vel, (t + 1, n, 3))
        self._register_output(self.torque, (t, n, 12))
        self._register_output(self.foot, (t, n, 4, 3))

    def set_episode(
        self,
        *,
        base_pos: torch.Tensor,
        base_quat: torch.Tensor,
        base_vel: torch.Tensor,
        base_ang_vel: torch.Tensor,
        joint_q: torch.Tensor,
        joint_qd: torch.Tensor,
        stance: torch.Tensor,
        foot_ref: torch.Tensor,
        v_ref: torch.Tensor,
        yaw_ref: torch.Tensor,
        yaw_rate_ref: torch.Tensor,
        swing: torch.Tensor | None = None,
    ) -> None:
        """Load the detached data of one window (simulated trajectory and references).

        Args:
            base_pos: [T+1, n, 3] simulated base positions [m] (state 0 starts the surrogate; with ``pin=False``
                the rest are unused).
            base_quat: [T+1, n, 4] simulated base orientations, xyzw.
            base_vel: [T+1, n, 3] simulated base linear velocities, world [m/s].
            base_ang_vel: [T+1, n, 3] simulated base angular velocities, trunk frame [rad/s].
            joint_q: [T+1, n, 12] simulated joint angles [rad].
            joint_qd: [T+1, n, 12] simulated joint velocities [rad/s].
            stance: [T, n, 4] stance mask of step k (feet that push the body) [-].
            foot_ref: [T, n, 4, 3] swing-foot reference positions for step k+1, world [m].
            v_ref: [T, n, 2|3] reference base velocity (navigation command) [m/s].
            yaw_ref: [T, n] planned yaw [rad].
            yaw_rate_ref: [T, n] planned yaw rate [rad/s].
            swing: [T, n, 4] swing mask of the swing-foot loss (default: 1 - stance) [-].
        """
        with torch.no_grad(), self._stream_scope():
            self._load(self._view(self.sim_pos), base_pos, "base_pos")
            self._load(self._view(self.sim_quat), base_quat, "base_quat")
            self._load(self._view(self.sim_vel), base_vel, "base_vel")
            self._load(self._view(self.sim_ang_vel), base_ang_vel, "base_ang_vel")
            self._load(self._view(self.joint_q), joint_q, "joint_q")
            self._load(self._view(self.joint_qd), joint_qd, "joint_qd")
            self._load(self._view(self.stance), stance, "stance")
            swing = 1.0 - torch.as_tensor(stance) if swing is None else swing
            self._load(self._view(self.swing), swing, "swing")
            self._load(self._view(self.foot_ref), foot_ref, "foot_ref")
            self._load(self._view(self.v_ref), v_ref, "v_ref")
            self._load(self._view(self.yaw_ref), yaw_ref, "yaw_ref")
            self._load(self._view(self.yaw_rate_ref), yaw_rate_ref, "yaw_rate_ref")
        self._bump_episode()

    def _prepare(self) -> None:
        copy = self._k_rb.copy_state
        wp.launch(copy, dim=self.num_robots,
                  inputs=[self.sim_pos[0], self.sim_vel[0], self.sim_quat[0], self.sim_ang_vel[0]],
                  outputs=[self.pos[0], self.vel[0], self.quat[0], self.ang_vel[0]],
                  device=self.device, record_tape=False)  # fmt: skip
        self.terms.zero_()

    def _record(self) -> None:
        k_rb, k_loss = self._k_rb, self._k_loss
        n, t = self.num_robots, self.num_steps
        S = self.scalar
        pin = int(self.pin)
        for k in range(t):
            wp.launch(
                k_rb.step_rigid_body,
                dim=n,
                inputs=[self.pos[k], self.vel[k], self.quat[k], self.ang_vel[k], self.joint_target[k],
                        self.joint_q[k], self.joint_qd[k], self.stance[k], self.sim_pos[k + 1],
                        self.sim_vel[k + 1], self.sim_quat[k + 1], self.sim_ang_vel[k + 1], S(self.body.mass),
                        self._inertia, self._inertia_inv, self._com, self._gravity, S(self.kp), S(self.kd),
                        S(self.dt), S(self.decay), pin],
                outputs=[self.pos[k + 1], self.vel[k + 1], self.quat[k + 1], self.ang_vel[k + 1], self.torque[k],
                         self.force[k], self.residual_pos[k], self.residual_vel[k], self.residual_rot[k],
                         self.residual_ang_vel[k]],
                device=self.device,
            )  # fmt: skip
        wp.launch(
            k_rb.compute_foot_positions,
            dim=(t, n, 4),
            inputs=[self.pos, self.quat, self.joint_target, self.joint_q, pin],
            outputs=[self.foot],
            device=self.device,
        )
        wp.launch(
            k_loss.accumulate_locomotion_losses,
            dim=(t, n),
            inputs=[self.pos, self.vel, self.quat, self.ang_vel, self.sim_quat, self.joint_target,
                    self.joint_stance, self.torque, self.foot, self.stance, self.swing, self.foot_ref, self.v_ref,
                    self.yaw_ref, self.yaw_rate_ref, S(self.loss.body_height), self.enabled, S(1.0 / (t * n))],
            outputs=[self.terms],
            device=self.device,
        )  # fmt: skip

    def __call__(self, joint_target: torch.Tensor) -> LocoOutputs:
        """Roll out the window and evaluate the locomotion terms.

        Args:
            joint_target: [T, n, 12] joint position targets from the locomotion policy [rad].

        Returns:
            :class:`LocoOutputs`, differentiable w.r.t. ``joint_target``.
        """
        return LocoOutputs(*self._apply(joint_target))

    def residuals(self) -> dict[str, torch.Tensor]:
        """Residuals of the last forward, [T, n, 3] each: position [m], velocity [m/s], rotation vector [rad],
        angular velocity [rad/s]."""
        return {
            "position": self._view(self.residual_pos).clone(),
            "velocity": self._view(self.residual_vel).clone(),
            "rotation": self._view(self.residual_rot).clone(),
            "angular_velocity": self._view(self.residual_ang_vel).clone(),
        }

    def ground_reaction_forces(self) -> torch.Tensor:
        """[T, n, 4, 3] ground-reaction forces on the trunk of the last forward, world [N]."""
        return self._view(self.force).clone()
