# SPDX-License-Identifier: Apache-2.0
"""Plain-Warp example: optimise a small swarm's velocity commands through the point-mass surrogate.

Robots start on a circle and must reach the antipodal point within the horizon; a tree stands in the middle and
the robots see each other as discs. The commands of every control step are optimised with Adam through a rollout
recorded on a ``wp.Tape``: the point mass (delay and first-order lag), the proximity query, and the navigation
obstacle/collision/speed/acceleration terms of ``warpswarm_kernels``, plus a goal term defined here. No torch, no
Newton. The loss printed every few iterations goes down.

    python examples/surrogate_pointmass.py --iterations 200 --device cpu
"""

import argparse
import math

import numpy as np
import warp as wp
import warp.optim
from warpswarm_kernels.losses_nav import NAV_LOSS_TERMS, nav_loss_kernels
from warpswarm_kernels.pointmass import point_mass_kernels
from warpswarm_kernels.proximity import proximity_kernels

# weights of the navigation terms used here (the others are off); the goal term has weight GOAL_WEIGHT
WEIGHTS = {"obstacle": 2.0, "collision": 2.0, "speed": 0.01, "acceleration": 0.01}
GOAL_WEIGHT = 1.0


@wp.kernel
def accumulate_goal_loss(
    p_final: wp.array(dtype=wp.vec3),
    goal: wp.array(dtype=wp.vec3),
    scale: float,
    # outputs
    loss: wp.array(dtype=float),
):
    """Mean squared distance to the goal at the end of the horizon. Launch dim=n_robots.

    p_final: [n] final positions [m]. goal: [n] goals [m]. scale: weight / n. loss: [1] accumulated [m^2].
    """
    i = wp.tid()
    e = p_final[i] - goal[i]
    wp.atomic_add(loss, 0, scale * wp.dot(e, e))


@wp.kernel
def accumulate_weighted_terms(
    terms: wp.array(dtype=float),
    weights: wp.array(dtype=float),
    # outputs
    loss: wp.array(dtype=float),
):
    """loss += sum_j weights[j] * terms[j]. Launch dim=len(terms)."""
    j = wp.tid()
    wp.atomic_add(loss, 0, weights[j] * terms[j])


class Example:
    """Commands [T_c, n] optimised to bring n robots across a circle of radius ``radius`` past a central tree."""

    def __init__(self, num_robots: int = 4, device: str | None = None, radius: float = 3.0) -> None:
        self.device = wp.get_device(device)
        self.n = n = num_robots
        self.control_steps = 40
        self.decimation = 2
        self.steps = self.control_steps * self.decimation
        self.dt = 0.05
        self.k_pm = point_mass_kernels(wp.float32)
        self.k_px = proximity_kernels(wp.float32)
        self.k_loss = nav_loss_kernels(wp.float32)
        angle = 2.0 * math.pi * np.arange(n) / n
        start = np.stack([radius * np.cos(angle), radius * np.sin(angle), np.zeros(n)], -1)
        with wp.ScopedDevice(self.device):
            self.goal = wp.array(-start, dtype=wp.vec3)
            p0 = np.zeros((self.steps + 1, n, 3))
            p0[0] = start
            self.p = wp.array(p0, dtype=wp.vec3, requires_grad=True)
            self.v = wp.zeros((self.steps, n), dtype=wp.vec3, requires_grad=True)
            self.residual = wp.zeros((self.steps, n), dtype=wp.vec3)
            # start from the straight line at constant speed, slightly perturbed to break the symmetry
            rng = np.random.default_rng(0)
            straight = (-2.0 * start) / (self.steps * self.dt)
            cmd0 = straight[None] + 0.1 * rng.normal(size=(self.control_steps, n, 3)) * [1.0, 1.0, 0.0]
            self.cmd = wp.array(cmd0, dtype=wp.vec3, requires_grad=True)
            self.cmd_history = wp.zeros((2, n), dtype=wp.vec3)
            self.heading = wp.zeros((self.control_steps, n), dtype=wp.vec3)
            self.v_tgt = wp.zeros((self.control_steps, n), dtype=wp.vec3)
            self.v_init = wp.zeros(n, dtype=wp.vec3)
            self.no_reference = wp.zeros(n, dtype=wp.vec3)  # free rollout: there is no simulation to pin to
            self.delay = wp.array(1 + np.arange(n) % 2, dtype=wp.int32)  # 1 or 2 control steps
            self.alpha = wp.array(np.exp(-12.0 * self.dt) * np.ones(n), dtype=float)  # lag rate 12 1/s
            self.p_query = wp.zeros((self.steps, n), dtype=wp.vec3)
            self.nearest_distance = wp.zeros((self.steps, n), dtype=float)
            self.nearest_normal = wp.zeros((self.steps, n), dtype=wp.vec3)
            self.d = wp.zeros((self.steps, n), dtype=float, requires_grad=True)
            self.v_obs = wp.zeros((self.steps, n), dtype=float, requires_grad=True)
            self.terms = wp.zeros(len(NAV_LOSS_TERMS), dtype=float, requires_grad=True)
            self.weights = wp.array([WEIGHTS.get(name, 0.0) for name in NAV_LOSS_TERMS], dtype=float)
            self.enabled = wp.array([int(name in WEIGHTS) for name in NAV_LOSS_TERMS], dtype=wp.int32)
            self.loss = wp.zeros(1, dtype=float, requires_grad=True)
            self.trees = wp.array([[0.0, 0.0, 0.4]], dtype=wp.vec3)  # (cx, cy, radius)
            self.tree_offsets = wp.array([0, 1], dtype=wp.int32)
            self.boxes = wp.zeros(1, dtype=wp.vec3)
            self.box_half = wp.zeros(1, dtype=wp.vec2)
            self.box_offsets = wp.zeros(2, dtype=wp.int32)
        self.optimizer = warp.optim.Adam([self.cmd.flatten()], lr=0.05)
        self.tape = wp.Tape()

    def forward(self) -> None:
        """Record the rollout and the loss on the tape."""
        n, t = self.n, self.steps
        self.loss.zero_()
        self.terms.zero_()
        with self.tape:
            for k in range(t):
                wp.launch(
                    self.k_pm.step_point_mass,
                    dim=n,
                    inputs=[self.p[k], self.v_init if k == 0 else self.v[k - 1], self.cmd, self.cmd_history,
                            self.delay, self.alpha, self.no_reference, k, self.decimation, self.dt, 1.0, 0],
                    outputs=[self.v[k], self.p[k + 1], self.residual[k]],
                )  # fmt: skip
            # the robots see each other (and the tree) at their detached positions
            wp.launch(self.k_pm.copy_positions, dim=(t, n), inputs=[self.p[1:]], outputs=[self.p_query],
                      record_tape=False)  # fmt: skip
            wp.launch(
                self.k_px.find_nearest_obstacle,
                dim=(t, n),
                inputs=[self.p_query, self.p_query, self.trees, self.tree_offsets, self.boxes, self.box_half,
                        self.box_offsets, n, 0.3],
                outputs=[self.nearest_distance, self.nearest_normal],
                record_tape=False,
            )  # fmt: skip
            wp.launch(self.k_px.evaluate_proximity, dim=(t, n),
                      inputs=[self.p, self.p_query, self.nearest_distance, self.nearest_normal, self.dt, 0.3],
                      outputs=[self.d, self.v_obs])  # fmt: skip
            wp.launch(self.k_loss.accumulate_proximity_losses, dim=(t, n),
                      inputs=[self.d, self.v_obs, 1.0, 32.0, self.enabled, 1.0 / (t * n)], outputs=[self.terms])
            wp.launch(self.k_loss.accumulate_command_losses, dim=(self.control_steps, n),
                      inputs=[self.cmd, self.cmd_history, self.heading, self.v_tgt, self.dt * self.decimation, 0.01,
                              1e-3, self.enabled, 1.0 / (self.control_steps * n)],
                      outputs=[self.terms])  # fmt: skip
            wp.launch(accumulate_goal_loss, dim=n, inputs=[self.p[t], self.goal, GOAL_WEIGHT / n], outputs=[self.loss])
            wp.launch(accumulate_weighted_terms, dim=len(NAV_LOSS_TERMS), inputs=[self.terms, self.weights],
                      outputs=[self.loss])  # fmt: skip

    def step(self) -> float:
        """One optimisation step; returns the loss before the update."""
        with wp.ScopedDevice(self.device):
            self.tape.reset()
            self.forward()
            self.tape.backward(self.loss)
            self.optimizer.step([self.cmd.grad.flatten()])
        return float(self.loss.numpy()[0])

    def summary(self) -> str:
        """Goal miss distance and the smallest clearance of the last rollout."""
        miss = np.linalg.norm(self.p.numpy()[-1] - self.goal.numpy(), axis=-1)
        return f"max goal miss {miss.max():.3f} m, min clearance {self.d.numpy().min():.3f} m"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--iterations", type=int, default=200)
    parser.add_argument("--robots", type=int, default=4)
    parser.add_argument("--device", default=None)
    args = parser.parse_args()
    example = Example(num_robots=args.robots, device=args.device)
    for i in range(args.iterations):
        loss = example.step()
        if i % 10 == 0 or i == args.iterations - 1:
            print(f"iteration {i:4d}  loss {loss:10.4f}  {example.summary()}")


if __name__ == "__main__":
    main()
