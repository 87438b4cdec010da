# SPDX-License-Identifier: Apache-2.0
"""Training-only target velocities that lead around obstacles (``--target-guidance geodesic``).

The paper's navigation losses compare the point mass's velocity with a target velocity that points straight at
the goal (or along the scene's fixed direction). A robot whose straight line runs into a fence then has no
gradient toward the way round: standing still against the fence costs less velocity error than walking sideways
(docs/navigation.md: the robots aimed at the fence between the circular fence's exits time out). This module gives
the losses another target where that line is blocked: the direction of the shortest obstacle-free path to the goal
region, from a distance field computed once per (scene, goal region) on a grid.

Only the losses see it. The policy's observation keeps the straight target velocity (what a robot knows at run
time: its goal), so the policy has to learn from its depth image where the way round is.

Per robot and control step (:meth:`GeodesicGuide.target_velocity`):

* the straight target velocity ``v_s`` (:meth:`warpswarm.rollout.PolicyDriver.target_velocity`) is kept where the
  segment from the robot along ``v_s`` (as far as the goal point, at most :attr:`GeodesicGuide.check_distance`)
  stays clear of obstacles by ``inflate``; outside the grid, inside the goal region, or where the goal region
  cannot be reached on the grid;
* elsewhere the target is ``|v_s|`` along the field's direction at the robot's cell: toward the cell
  ``lookahead`` metres further along the shortest path (16-connected Dijkstra on ``resolution`` cells, obstacles
  grown by ``inflate``);
* with ``--target-guidance committed`` a guided robot that already walks across its straight line, to the other
  side than the shortest path's (faster than ``commit_speed``), where that path turns more than ``commit_angle``
  (60 degrees) away from the straight line, gets the path's direction mirrored about the straight line instead:
  it keeps the way round it took. Met head-on, a fence's nearer end may be out of the camera's view; the
  nearer-exit target then differs between robots whose images and observations look alike, and their mean is to
  stand still. Which way a robot is walking is in its observation;
* with ``--target-guidance right_hand`` as ``committed``, and a robot there that does not yet walk across its
  straight line either way (slower than ``commit_speed``) goes round on its right: one rule for the robots that
  stand alike before a wall (the paper's swarms yield to the right).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import torch

# 16-connected grid moves (the 8 neighbours and the 8 knight moves): path lengths within ~3 % of the Euclidean
# distance in every direction, where 8-connected moves are up to 8 % off
_MOVES = [(di, dj) for di in (-2, -1, 0, 1, 2) for dj in (-2, -1, 0, 1, 2)
          if (di, dj) != (0, 0) and math.gcd(abs(di), abs(dj)) == 1]


def _passed_cells(di: int, dj: int) -> tuple[tuple[int, int], ...]:
    """Cells a move of (di, dj) crosses besides its ends (a diagonal or knight move must not cut a blocked corner)."""
    si, sj = (di > 0) - (di < 0), (dj > 0) - (dj < 0)
    if abs(di) == 2:
        return ((si, 0), (si, dj))
    if abs(dj) == 2:
        return ((0, sj), (di, sj))
    if di and dj:
        return ((di, 0), (0, dj))
    return ()


def shortest_path_field(free: np.ndarray, source: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shortest 16-connected paths over the free cells of a grid to the nearest source cell.

    Args:
        free: [H, W] bool, cells a path may use.
        source: [H, W] bool, cells at distance 0 (only free ones count).

    Returns:
        (dist [H, W] float64 in cells, ``inf`` where no source is reachable; parent [H, W] int64 flat index of the
        next cell toward the nearest source, -1 at sources and unreachable cells).
    """
    h, w = free.shape
    starts = np.flatnonzero(source.reshape(-1) & free.reshape(-1))
    # plain lists: element access in the loop below is several times faster than on numpy arrays
    free_flat = free.reshape(-1).tolist()
    dist = [math.inf] * (h * w)
    parent = [-1] * (h * w)
    for i in starts.tolist():
        dist[i] = 0.0
    heap = [(0.0, i) for i in starts.tolist()]
    heapq.heapify(heap)
    moves = [(di, dj, math.hypot(di, dj), _passed_cells(di, dj)) for di, dj in _MOVES]
    while heap:
        d, k = heapq.heappop(heap)
        if d > dist[k]:
            continue
        i, j = divmod(k, w)
        for di, dj, cost, passed in moves:
            a, b = i + di, j + dj
            if 0 <= a < h and 0 <= b < w:
                m = a * w + b
                nd = d + cost
                if nd < dist[m] and free_flat[m] and all(free_flat[(i + pi) * w + j + pj] for pi, pj in passed):
                    dist[m] = nd
                    parent[m] = k
                    heapq.heappush(heap, (nd, m))
    return np.asarray(dist).reshape(h, w), np.asarray(parent, dtype=np.int64).reshape(h, w)


class GeodesicGuide:
    """Per-(scene, goal region) shortest-path directions and the blocked-line test, as torch tensors on ``device``.

    Args:
        scenes: one :class:`warpswarm.scenes.schema.Scene` (or ``None``: no obstacles, straight targets) per
            environment, robots ``[e * robots_per_env, (e + 1) * robots_per_env)`` in environment ``e``; robot
            positions are environment-local, as :class:`warpswarm.world.SwarmWorld` reports them.
        robots_per_env: robots per environment.
        device: torch device of the targets.
        resolution: grid cell size [m].
        inflate: obstacle growth: cells (and straight lines) closer than this to geometry are blocked [m].
        lookahead: the field's direction points this far along the shortest path [m].
        check_distance: longest stretch of the straight line that is tested [m].
        margin: the grid reaches this far beyond the scene's bounds (obstacles, spawn and goal regions) [m].
        commit_speed: with velocities given to :meth:`target_velocity`, a robot walking across its straight line
            faster than this, to the other side than the shortest path's, keeps that side [m/s].
        commit_angle: and only where the shortest path turns more than this away from the straight line (0: wherever
            the target is guided, session 35's first probe) [deg].
    """

    def __init__(self, scenes, robots_per_env: int, device, *, resolution: float = 0.1, inflate: float = 0.2,
                 lookahead: float = 1.0, check_distance: float = 6.0, margin: float = 1.0,
                 commit_speed: float = 0.1, commit_angle: float = 60.0) -> None:
        if resolution <= 0 or inflate < 0 or lookahead <= 0 or check_distance <= 0 or commit_speed < 0:
            raise ValueError("resolution, lookahead and check_distance must be > 0, inflate and commit_speed >= 0")
        if not 0.0 <= commit_angle <= 180.0:
            raise ValueError("commit_angle must be in [0, 180] degrees")
        self.scenes = list(scenes)
        self.robots_per_env = int(robots_per_env)
        self.device = torch.device(device)
        self.resolution = float(resolution)
        self.inflate = float(inflate)
        self.check_steps = max(1, math.ceil(check_distance / resolution))
        self.check_distance = float(check_distance)
        self.commit_speed = float(commit_speed)
        self.commit_cos = math.cos(math.radians(commit_angle))
        blocked, dirs, origins, shapes, field_scene = [], [], [], [], []
        field_of_goal: dict[int, np.ndarray] = {}  # per scene: goal-region index -> field index
        by_scene: dict[int, int] = {}
        for scene in self.scenes:
            if scene is None or id(scene) in by_scene:
                continue
            by_scene[id(scene)] = len(by_scene)
            lo, hi = scene.bounds()
            origin = np.asarray(lo[:2], dtype=np.float64) - margin
            size = np.ceil((np.asarray(hi[:2]) + margin - origin) / resolution).astype(int) + 1
            xs = origin[0] + resolution * np.arange(size[0])
            ys = origin[1] + resolution * np.arange(size[1])
            centers = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)  # [W*H, 2], i along x
            free = (scene.clearance(centers, cap=inflate + resolution) >= inflate).reshape(size[0], size[1])
            blocked.append(~free)  # once per scene: every goal region's field shares it
            for g, region in enumerate(scene.goals):
                inside = region.area.contains(centers).reshape(size[0], size[1])
                dist, parent = shortest_path_field(free, inside)
                carrot = np.arange(free.size).reshape(free.shape)
                for _ in range(max(1, round(lookahead / resolution))):
                    nxt = parent.reshape(-1)[carrot]
                    carrot = np.where(nxt >= 0, nxt, carrot)
                step = centers[carrot.reshape(-1)] - centers
                norm = np.linalg.norm(step, axis=1, keepdims=True)
                d = np.where(norm > 1e-9, step / np.maximum(norm, 1e-9), 0.0)
                d[~np.isfinite(dist.reshape(-1))] = 0.0  # unreachable: no guidance
                dirs.append(d.reshape(size[0], size[1], 2))
                field_scene.append(by_scene[id(scene)])
                origins.append(origin)
                shapes.append(size)
            first = len(dirs) - len(scene.goals)
            field_of_goal[by_scene[id(scene)]] = np.arange(first, len(dirs), dtype=np.int64)
        self._scene_index = by_scene
        self._field_of_goal = field_of_goal
        n_fields = len(dirs)
        # every field's grid is its scene's: the scenes' grids bound both arrays
        h_max, w_max = (np.max([g.shape for g in blocked], axis=0) if blocked else (1, 1))
        dir_grid = np.zeros((max(n_fields, 1), h_max, w_max, 2), dtype=np.float32)
        blocked_grid = np.zeros((max(len(blocked), 1), h_max, w_max), dtype=bool)
        for f in range(n_fields):
            a, b = shapes[f]
            dir_grid[f, :a, :b] = dirs[f]
        for k, grid in enumerate(blocked):
            blocked_grid[k, :grid.shape[0], :grid.shape[1]] = grid
        self.directions = torch.as_tensor(dir_grid, device=self.device)
        """[F, X, Y, 2] unit direction of the shortest path per cell (zero: no guidance)."""
        self.blocked = torch.as_tensor(blocked_grid, device=self.device)
        """[S, X, Y] bool per scene: cells within ``inflate`` of geometry."""
        self.field_scene = torch.as_tensor(np.asarray(field_scene or [0], dtype=np.int64), device=self.device)
        """[F] scene index of each field (its row of :attr:`blocked`)."""
        self.origins = torch.as_tensor(np.asarray(origins or [np.zeros(2)], dtype=np.float32), device=self.device)
        self.shapes = torch.as_tensor(np.asarray(shapes or [np.ones(2, dtype=int)]), device=self.device)
        self.field = torch.full((len(self.scenes) * self.robots_per_env,), -1, dtype=torch.long, device=self.device)
        """[n] field index of each robot (-1: straight target)."""

    def set_groups(self, group: np.ndarray) -> None:
        """Point each robot at the field of its environment's scene and its spawn group's goal region.

        Args:
            group: [n] spawn-region index of each robot (:attr:`warpswarm.world.SwarmWorld.group`).
        """
        group = np.asarray(group, dtype=np.int64).reshape(-1)
        field = np.full(len(group), -1, dtype=np.int64)
        per = self.robots_per_env
        for e, scene in enumerate(self.scenes):
            if scene is None:
                continue
            sl = slice(e * per, (e + 1) * per)
            field[sl] = self._field_of_goal[self._scene_index[id(scene)]][scene.goal_index[group[sl]]]
        self.field = torch.as_tensor(field, device=self.device)

    def _cells(self, xy: torch.Tensor, field: torch.Tensor):
        """Integer cells of points ``xy`` [..., 2] in fields ``field`` [...] and whether they lie on the grid."""
        f = field.clamp_min(0)
        ij = torch.round((xy - self.origins[f]) / self.resolution).long()
        shape = self.shapes[f]
        on = (field >= 0) & (ij >= 0).all(-1) & (ij < shape).all(-1)
        ij = torch.minimum(ij.clamp_min(0), shape - 1)
        return f, ij[..., 0], ij[..., 1], on

    def target_velocity(self, xy: torch.Tensor, straight: torch.Tensor, goal_xy: torch.Tensor,
                        velocity: torch.Tensor | None = None, *, keep_right: bool = False) -> torch.Tensor:
        """[n, 2] guided target velocity.

        Args:
            xy: [n, 2] environment-local robot positions [m].
            straight: [n, 2] straight target velocity [m/s].
            goal_xy: [n, 2] goal points [m] (bound the tested stretch of the straight line).
            velocity: [n, 2] the robots' planar velocities [m/s], or ``None``. Given, a guided robot that already
                walks round the other side of the straight line (its velocity across that line, on the side away
                from the shortest path's, faster than ``commit_speed``) where the shortest path turns more than
                ``commit_angle`` away from the straight line keeps its side: its target is the shortest path's
                direction mirrored about the straight line (``--target-guidance committed``).
            keep_right: with ``velocity``, a robot there that walks across its straight line slower than
                ``commit_speed`` (either way) goes round on its right: the shortest path's direction, mirrored
                about the straight line where that path turns left (``--target-guidance right_hand``). Met
                head-on, both ways round may look alike to the robot; one rule for all of them is learnable.
        """
        speed = torch.linalg.vector_norm(straight, dim=-1)
        unit = straight / speed.clamp_min(1e-9).unsqueeze(-1)
        reach = torch.linalg.vector_norm(goal_xy - xy, dim=-1).clamp(max=self.check_distance)
        s = torch.linspace(0.0, 1.0, self.check_steps + 1, device=xy.device)[1:]
        samples = xy.unsqueeze(1) + unit.unsqueeze(1) * (reach.unsqueeze(1) * s).unsqueeze(-1)  # [n, K, 2]
        field = self.field.unsqueeze(1).expand(-1, samples.shape[1])
        f, i, j, on = self._cells(samples, field)
        line_blocked = (self.blocked[self.field_scene[f], i, j] & on).any(dim=1)
        f, i, j, on = self._cells(xy, self.field)
        d = self.directions[f, i, j]
        guided = on & line_blocked & (torch.linalg.vector_norm(d, dim=-1) > 0.5) & (speed > 1e-6)
        if velocity is not None:
            along = (d * unit).sum(-1, keepdim=True)
            across = d - along * unit  # the shortest path's side of the straight line
            side = across / torch.linalg.vector_norm(across, dim=-1, keepdim=True).clamp_min(1e-9)
            # only where the shortest path turns far off the straight line (a wall met head-on): beside a fence's
            # end the other way round may be the long way round the whole enclosure
            lateral = (velocity * side).sum(-1)  # > 0: toward the shortest path's side
            head_on = along.squeeze(-1) < self.commit_cos
            other = lateral < -self.commit_speed
            if keep_right:  # undecided robots: the right-hand side of the straight line (unit turned by -90 deg)
                path_left = (side[..., 0] * unit[..., 1] - side[..., 1] * unit[..., 0]) < 0
                other = other | ((lateral.abs() <= self.commit_speed) & path_left)
            other = other & head_on
            d = torch.where(other.unsqueeze(-1), 2.0 * along * unit - d, d)
        return torch.where(guided.unsqueeze(-1), d * speed.unsqueeze(-1), straight)


def changed_targets(guided: torch.Tensor, straight: torch.Tensor) -> torch.Tensor:
    """[n] bool: robots whose target :meth:`GeodesicGuide.target_velocity` turned away from the straight one."""
    return (guided - straight).abs().amax(dim=-1) > 1e-6


def main(argv: list[str] | None = None) -> int:
    """``python -m warpswarm.guidance --scene NAME [--n N] --out PNG``: draw where the guided target differs."""
    import argparse
    import sys

    from warpswarm.scenes import find_scene
    from warpswarm.scenes.plot import plot_scene
    from warpswarm.scenes.schema import SceneError
    from warpswarm.scenes.usd import load_scene

    parser = argparse.ArgumentParser(prog="python -m warpswarm.guidance", description=main.__doc__)
    parser.add_argument("--scene", required=True, help="scene name or .usda path")
    parser.add_argument("--n", type=int, default=None, help="robots to spawn (default: the scene's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, help="PNG to write")
    args = parser.parse_args(argv)
    try:
        scene = load_scene(find_scene(args.scene))
        n = args.n or scene.default_robots
        scene.validate(n)
    except (SceneError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    episode = scene.sample_episode(n, np.random.default_rng(args.seed))
    guide = GeodesicGuide([scene], n, "cpu")
    guide.set_groups(episode.group)
    xy = torch.tensor(np.array(episode.spawn_xy), dtype=torch.float32)
    straight = torch.tensor(np.array(episode.target_direction(episode.spawn_xy)), dtype=torch.float32)
    tv = guide.target_velocity(xy, straight, torch.tensor(np.array(episode.goal_xy), dtype=torch.float32))
    moved = changed_targets(tv, straight)
    plot_scene(scene, args.out, episode, arrows=(xy[moved].numpy(), tv[moved].numpy(),
                                                 f"guided loss target ({int(moved.sum())} of {n})"),
               title=f"{scene.name}, {n} robots: geodesic loss targets where the straight line is blocked")
    print(f"{int(moved.sum())} of {n} robots' loss targets guided; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
