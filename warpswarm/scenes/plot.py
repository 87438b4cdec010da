# SPDX-License-Identifier: Apache-2.0
"""Top-down PNG of a scene: obstacles, spawn and goal regions, spawned robots and optional tracks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from warpswarm.scenes.geometry import convex_hull, quat_to_matrix
from warpswarm.scenes.schema import Annulus, Box, Cylinder, Episode, MeshObstacle, PointSet, Rectangle, Scene

ROBOT_LENGTH = 0.7  # footprint drawn per robot [m] (Go2 ~0.7 x 0.31 m)
ROBOT_WIDTH = 0.31


def _footprint(obstacle) -> np.ndarray:
    """Convex hull [k, 2] of a box/cylinder's top-down projection."""
    if isinstance(obstacle, Box):
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * obstacle.half_extents
    else:
        theta = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        ring = np.stack([obstacle.radius * np.cos(theta), obstacle.radius * np.sin(theta)], axis=1)
        corners = np.concatenate([np.c_[ring, np.full(48, z)] for z in (-obstacle.half_height, obstacle.half_height)])
    world = corners @ quat_to_matrix(obstacle.quat).T + obstacle.center
    return convex_hull(world[:, :2])


def _group_color(scene: Scene, group: int):
    """A spawn region named after a colour (the paper's red / yellow / blue groups) is drawn in it."""
    from matplotlib import colors

    name = scene.spawns[group].name
    if colors.is_color_like(name):
        return tuple(0.85 * np.array(colors.to_rgb(name)))
    return colors.to_rgb(f"C{group % 10}")


def _area_patch(area, **style):
    from matplotlib import patches

    if isinstance(area, Rectangle):
        corners = area.to_world(np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array(area.half_size))
        return [patches.Polygon(corners, closed=True, **style)]
    if isinstance(area, Annulus):
        if area.inner_radius > 0:
            width = area.outer_radius - area.inner_radius
            return [patches.Annulus(area.center, area.outer_radius, width, **style)]
        return [patches.Circle(area.center, area.outer_radius, **style)]
    if isinstance(area, PointSet):
        return [patches.Circle(p, area.radius, **style) for p in area.points]
    raise TypeError(type(area))


def plot_scene(scene: Scene, path: str | Path, episode: Episode | None = None, tracks: np.ndarray | None = None,
               *, title: str | None = None, dpi: int = 110,
               arrows: tuple[np.ndarray, np.ndarray, str] | None = None) -> Path:
    """Write a top-down PNG of a scene.

    Args:
        scene: the scene.
        path: output PNG.
        episode: spawned robots to draw (footprint, heading, line to the goal point).
        tracks: [T, n, 2] robot base positions over time [m], drawn as lines (colour by group when
            ``episode`` is given).
        title: figure title (default: scene name and figures).
        dpi: resolution.
        arrows: (xy [m, 2], direction [m, 2], label): unit arrows 0.6 m long from ``xy``, drawn in red with a legend.

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import patches
    from matplotlib.collections import PolyCollection

    lo, hi = scene.bounds()
    extent = np.maximum(hi[:2] - lo[:2], 1.0)
    width = float(np.clip(extent[0] / extent[1] * 6.0, 6.0, 18.0))
    height = float(np.clip(width * extent[1] / extent[0], 3.0, 12.0)) + 0.8
    fig, ax = plt.subplots(figsize=(width, height))

    for goal in scene.goals:
        users = [g for g, s in enumerate(scene.spawns) if s.goal == goal.name]
        color = _group_color(scene, users[0]) if len(users) == 1 else "0.5"
        for patch in _area_patch(goal.area, facecolor=color, alpha=0.18, edgecolor=color, lw=1.0):
            ax.add_patch(patch)
        cx, cy = goal.area.array.mean(axis=0) if isinstance(goal.area, PointSet) else goal.area.center
        ax.annotate(goal.name, (cx, cy), ha="center", va="center", fontsize=7, color="0.25")
    for group, spawn in enumerate(scene.spawns):
        color = _group_color(scene, group)
        if isinstance(spawn.area, PointSet):
            pts = spawn.area.array
            ax.plot(pts[:, 0], pts[:, 1], "+", color=color, ms=4, mew=0.8)
        else:
            for patch in _area_patch(spawn.area, fill=False, edgecolor=color, lw=1.2, ls="--"):
                ax.add_patch(patch)

    solids = [_footprint(o) for o in scene.obstacles if isinstance(o, (Box, Cylinder))]
    if solids:
        ax.add_collection(PolyCollection(solids, facecolor="0.3", edgecolor="0.1", lw=0.4))
    meshes = [o for o in scene.obstacles if isinstance(o, MeshObstacle)]
    if meshes:
        tris = np.concatenate([m.triangles[:, :, :2] for m in meshes])
        ax.add_collection(PolyCollection(tris, facecolor="#4a7d3a", edgecolor="#4a7d3a", lw=0.2))

    group = episode.group if episode is not None else None
    if tracks is not None:
        tracks = np.asarray(tracks, dtype=np.float64)
        for robot in range(tracks.shape[1]):
            color = _group_color(scene, int(group[robot])) if group is not None else "tab:blue"
            ax.plot(tracks[:, robot, 0], tracks[:, robot, 1], "-", color=color, lw=0.8, alpha=0.8)
    if episode is not None:
        for robot in range(episode.n_robots):
            color = _group_color(scene, int(episode.group[robot]))
            x, y = episode.spawn_xy[robot]
            yaw = episode.spawn_yaw[robot]
            body = patches.Rectangle((-0.5 * ROBOT_LENGTH, -0.5 * ROBOT_WIDTH), ROBOT_LENGTH, ROBOT_WIDTH,
                                     facecolor=color, edgecolor="k", lw=0.4)
            body.set_transform(matplotlib.transforms.Affine2D().rotate(yaw).translate(x, y) + ax.transData)
            ax.add_patch(body)
            ax.plot([x, x + 0.45 * np.cos(yaw)], [y, y + 0.45 * np.sin(yaw)], "-", color="k", lw=0.6)
        gx, gy = episode.goal_xy[:, 0], episode.goal_xy[:, 1]
        ax.plot(gx, gy, "x", color="k", ms=3, mew=0.6)
    if arrows is not None:
        xy, uv, label = arrows
        xy, uv = np.asarray(xy, dtype=np.float64).reshape(-1, 2), 0.6 * np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        ax.quiver(xy[:, 0], xy[:, 1], uv[:, 0], uv[:, 1], angles="xy", scale_units="xy", scale=1.0, color="tab:red",
                  width=0.003, label=label, zorder=5)
        ax.legend(loc="upper right", fontsize=7)

    pad = 0.5
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    robots = f", {episode.n_robots} robots" if episode is not None else ""
    ax.set_title(title or f"{scene.name}{robots} (horizon {scene.horizon:g} s, target {scene.target_speed:g} m/s)",
                 fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
