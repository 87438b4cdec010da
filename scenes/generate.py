# SPDX-License-Identifier: Apache-2.0
"""Generates the committed ``scenes/*.usda`` from the scenes of the paper (one function per scene).

Run ``python scenes/generate.py`` (or ``python -m warpswarm.scenes build``) to regenerate every file;
``python scenes/generate.py maze gap_0.7`` regenerates some. Seeds are fixed, so the output is deterministic.
Frame: x is the main direction of travel, y to the left, z up; meters, seconds. Dimensions the paper does not
give are chosen here and stated in each description and in ``scenes/README.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import trimesh

from warpswarm.scenes import (
    Annulus,
    Box,
    Cylinder,
    GoalRegion,
    MeshObstacle,
    PointSet,
    Rectangle,
    Scene,
    SpawnRegion,
    write_scene,
)
from warpswarm.scenes.geometry import greedy_spaced, yaw_quat

HERE = Path(__file__).resolve().parent
FENCE_HEIGHT = 1.0  # [m]
FENCE_THICKNESS = 0.06  # [m]
WALL_THICKNESS = 0.1  # [m]


# --------------------------------------------------------------------------------------------------------------
# building blocks


def wall(name: str, start: Iterable[float], end: Iterable[float], *, height: float = FENCE_HEIGHT,
         thickness: float = FENCE_THICKNESS) -> Box:
    """Upright box standing on the ground along the segment start-end (its length includes half a thickness
    at each end so that walls meeting at a corner close it)."""
    p0, p1 = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    mid = 0.5 * (p0 + p1)
    length = float(np.linalg.norm(p1 - p0))
    yaw = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
    return Box(name=name, center=(mid[0], mid[1], 0.5 * height), quat=yaw_quat(yaw),
               half_extents=(0.5 * length + 0.5 * thickness, 0.5 * thickness, 0.5 * height))


def polyline(prefix: str, points: Iterable[Iterable[float]], **kwargs) -> list[Box]:
    """Walls along consecutive points."""
    pts = [np.asarray(p, dtype=float) for p in points]
    return [wall(f"{prefix}_{i:02d}", a, b, **kwargs) for i, (a, b) in enumerate(zip(pts[:-1], pts[1:]))]


def ring_fence(prefix: str, center: tuple[float, float], radius: float, gaps: list[tuple[float, float]], *,
               segment: float = 0.5, **kwargs) -> list[Box]:
    """Circular fence of straight segments (at most ``segment`` long) with openings.

    Args:
        prefix: name prefix of the segments.
        center: ring center [m].
        radius: fence center-line radius [m].
        gaps: (angle [rad], half-width [rad]) of each opening, sorted by angle in (-pi, pi].
        segment: longest segment [m].
    """
    arcs = []
    for k, (angle, half) in enumerate(gaps):
        next_angle, next_half = gaps[(k + 1) % len(gaps)]
        stop = next_angle - next_half + (2 * math.pi if k == len(gaps) - 1 else 0.0)
        arcs.append((angle + half, stop))
    if not gaps:
        arcs = [(0.0, 2 * math.pi)]
    boxes = []
    for start, stop in arcs:
        pieces = max(1, math.ceil(radius * (stop - start) / segment))
        edges = np.linspace(start, stop, pieces + 1)
        for a0, a1 in zip(edges[:-1], edges[1:]):
            p0 = np.array(center) + radius * np.array([math.cos(a0), math.sin(a0)])
            p1 = np.array(center) + radius * np.array([math.cos(a1), math.sin(a1)])
            boxes.append(wall(f"{prefix}_{len(boxes):03d}", p0, p1, **kwargs))
    return boxes


def tree(name: str, x: float, y: float, radius: float, height: float = 4.0) -> Cylinder:
    """Upright trunk standing on the ground."""
    return Cylinder(name=name, center=(x, y, 0.5 * height), radius=radius, half_height=0.5 * height)


def scatter(rng: np.random.Generator, lo: Iterable[float], hi: Iterable[float], spacing: float,
            keep: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Random points in a box, at least ``spacing`` apart (random sequential placement), filtered by ``keep``."""
    area = float(np.prod(np.asarray(hi, dtype=float) - np.asarray(lo, dtype=float)))
    pts = rng.uniform(lo, hi, size=(int(20 * area / spacing ** 2), 2))
    if keep is not None:
        pts = pts[keep(pts)]
    return pts[greedy_spaced(pts, spacing)]


def bush_mesh(name: str, x: float, y: float, radius: float, height: float, rng: np.random.Generator) -> MeshObstacle:
    """Irregular closed blob (icosphere with radial noise) resting on the ground."""
    sphere = trimesh.creation.icosphere(subdivisions=1)
    unit = np.asarray(sphere.vertices)
    bumpy = unit * rng.uniform(0.85, 1.1, size=(len(unit), 1))
    vertices = bumpy * np.array([radius, radius, 0.5 * height]) + np.array([x, y, 0.5 * height - 0.05])
    return MeshObstacle(name=name, vertices=vertices, indices=np.asarray(sphere.faces).reshape(-1))


def rect(cx: float, cy: float, hx: float, hy: float, yaw: float = 0.0) -> Rectangle:
    """Rectangle area from center and half sizes [m]."""
    return Rectangle(center=(cx, cy), half_size=(hx, hy), yaw=yaw)


# --------------------------------------------------------------------------------------------------------------
# scenes of the paper (Results, Fig. "Vision-based mutual avoidance in dense swarms")


def forest_crossing() -> Scene:
    """Three groups cross a dense forest on intersecting routes (red to the right, yellow straight, blue left)."""
    rng = np.random.default_rng(101)
    centers = scatter(rng, (1.5, -7.0), (10.5, 7.0), 1.2)
    trees = [tree(f"Trees/tree_{i:03d}", x, y, rng.uniform(0.12, 0.25)) for i, (x, y) in enumerate(centers)]
    lanes = {"red": (3.5, -3.5), "yellow": (0.0, 0.0), "blue": (-3.5, 3.5)}  # start y -> goal y
    spawns = tuple(SpawnRegion(name=k, area=rect(-1.0, y0, 1.0, 1.5), goal=f"goal_{k}") for k, (y0, _) in lanes.items())
    goals = tuple(GoalRegion(name=f"goal_{k}", area=rect(12.5, y1, 1.0, 1.5)) for k, (_, y1) in lanes.items())
    return Scene(
        name="forest_crossing",
        description="Forest crossing (paper Results, simulated scenario A): three groups start side by side before "
                    "a 9 x 14 m forest of trunks (r 0.12-0.25 m, >= 1.2 m apart) and cross it on intersecting "
                    "routes: red (left lane) to the right, yellow straight, blue (right lane) to the left. Group "
                    "size is not given; 8 per group.",
        obstacles=tuple(trees), spawns=spawns, goals=goals, horizon=20.0, target_speed=1.0,
        max_robots=48, default_robots=24)


def grove_path() -> Scene:
    """Six robots file through a narrow winding path in a grove."""
    rng = np.random.default_rng(102)

    def centerline(x: np.ndarray) -> np.ndarray:
        return 0.8 * np.sin(2 * np.pi * np.clip(x, 0.0, 8.0) / 8.0)

    radius_max = 0.18
    centers = scatter(rng, (0.0, -4.5), (8.0, 4.5), 0.65,
                      keep=lambda p: np.abs(p[:, 1] - centerline(p[:, 0])) >= 0.6 + radius_max)
    trees = [tree(f"Trees/tree_{i:03d}", x, y, rng.uniform(0.1, radius_max)) for i, (x, y) in enumerate(centers)]
    return Scene(
        name="grove_path",
        description="Grove path (paper Results, simulated scenario B): six robots start before an 8 x 9 m grove "
                    "(trunks r 0.10-0.18 m, >= 0.65 m apart, too close for a Go2 to pass between) and must file "
                    "through its one winding path "
                    "(>= 1.2 m clear, centre line y = 0.8 sin(2 pi x / 8)) to the far side.",
        obstacles=tuple(trees),
        spawns=(SpawnRegion(name="start", area=rect(-2.0, 0.0, 1.0, 1.2), goal="finish"),),
        goals=(GoalRegion(name="finish", area=rect(10.0, 0.0, 1.0, 1.5)),),
        horizon=20.0, target_speed=1.0, max_robots=12, default_robots=6)


def bridge_crossing() -> Scene:
    """Two groups of four exchange sides over a 1.2 m wide bridge."""
    rail_y = 0.6 + 0.05
    obstacles = [
        wall("Bridge/rail_left", (-3.0, rail_y), (3.0, rail_y), height=0.6, thickness=0.1),
        wall("Bridge/rail_right", (-3.0, -rail_y), (3.0, -rail_y), height=0.6, thickness=0.1),
    ]
    for side, x in (("west", -3.0), ("east", 3.0)):
        obstacles.append(wall(f"Banks/{side}_left", (x, rail_y), (x, 10.0), height=0.6, thickness=0.1))
        obstacles.append(wall(f"Banks/{side}_right", (x, -rail_y), (x, -10.0), height=0.6, thickness=0.1))
    return Scene(
        name="bridge_crossing",
        description="Bridge crossing (paper Results, simulated scenario C): 8 robots in two groups of four start at "
                    "opposite ends of a 6 m long, 1.2 m wide bridge (rails 0.6 m high) over a river whose banks are "
                    "walls along x = +-3 m, and exchange sides.",
        obstacles=tuple(obstacles),
        spawns=(SpawnRegion(name="west", area=rect(-6.0, 0.0, 1.5, 1.5), goal="east_goal"),
                SpawnRegion(name="east", area=rect(6.0, 0.0, 1.5, 1.5), goal="west_goal")),
        goals=(GoalRegion(name="west_goal", area=rect(-6.0, 0.0, 1.5, 1.5)),
               GoalRegion(name="east_goal", area=rect(6.0, 0.0, 1.5, 1.5))),
        horizon=20.0, target_speed=1.0, max_robots=16, default_robots=8)


def fence_escape() -> Scene:
    """48 robots leave a square enclosure through one narrow opening."""
    half, gap = 5.0, 0.6
    corners = [(half, gap), (half, half), (-half, half), (-half, -half), (half, -half), (half, -gap)]
    return Scene(
        name="fence_escape",
        description="Fenced enclosure with one opening (paper Results, simulated scenario D): 48 robots start at "
                    "random inside a 10 x 10 m fence and leave through its single 1.2 m opening in the +x side to "
                    "the area beyond. The paper gives no horizon here; 60 s, since one opening passes about one "
                    "robot per second.",
        obstacles=tuple(polyline("Fence/side", corners)),
        spawns=(SpawnRegion(name="inside", area=rect(0.0, 0.0, 4.55, 4.55), goal="outside"),),
        goals=(GoalRegion(name="outside", area=rect(9.0, 0.0, 2.0, 5.0)),),
        horizon=60.0, target_speed=1.0, max_robots=96, default_robots=48)


# --------------------------------------------------------------------------------------------------------------
# scalability scenes (Results, Fig. "Scalability analysis")


def circular_fence(*, exit_deg: float = 30.0) -> Scene:
    """Robots leave an 11.8 m circular fence through two 2 m exits on one side and cross a finish line.

    Args:
        exit_deg: polar angle of the exits' centres, +-``exit_deg`` from +x [deg]. The paper does not give it; the
            committed scene uses 30 (a 4.1 m fence piece between the exits). Other values build variants in memory
            (``benchmarks/fence_crowd.py --exits-at``); they keep the scene's name, spawns and goals.
    """
    radius = 5.9
    half_gap = math.asin(1.0 / radius)  # 2 m chord
    if not math.degrees(half_gap) < exit_deg <= 90.0 - math.degrees(half_gap):
        raise ValueError(f"exit_deg must leave fence between and beside the exits: "
                         f"{math.degrees(half_gap):.1f} < exit_deg <= {90.0 - math.degrees(half_gap):.1f}, "
                         f"got {exit_deg}")
    gaps = [(-math.radians(exit_deg), half_gap), (math.radians(exit_deg), half_gap)]
    return Scene(
        name="circular_fence",
        description="Two-exit circular fence (paper Results, Fig. scalability A): robots start at random inside a "
                    "fence of 11.8 m diameter, at least 0.7 m apart, leave through two 2 m exits on its +x side "
                    "(centred at +-30 deg) and cross the finish line at x = 8 m within 36 s. Tested with 24, 48, "
                    "72 and 96 robots; each steers to the finish-line point straight ahead of its start.",
        obstacles=tuple(ring_fence("Fence/seg", (0.0, 0.0), radius, gaps)),
        spawns=(SpawnRegion(name="inside", area=Annulus(center=(0.0, 0.0), outer_radius=5.5), goal="finish"),),
        goals=(GoalRegion(name="finish", area=rect(10.0, 0.0, 2.0, 8.0), goal_point="nearest"),),
        horizon=36.0, target_speed=1.0, max_robots=96, default_robots=96, eval_counts=(24, 48, 72, 96))


def ring_exits(name: str, radius: float, exits: list[tuple[float, float]], what: str) -> Scene:
    """Training scene for the circular fence's wall between exits: a ring fence with openings of given centre
    angles and chord widths; robots start inside and steer to the point straight ahead on a finish line beyond.

    Args:
        name: scene name.
        radius: fence radius [m].
        exits: (centre angle [deg], chord width [m]) of each opening.
        what: the layout in words, for the description.
    """
    gaps = sorted((math.radians(a), math.asin(w / 2 / radius)) for a, w in exits)
    gap_words = ", ".join(f"{w:.1f} m at {a:+.0f} deg" for a, w in sorted(exits))
    return Scene(
        name=name,
        description=f"Ring fence with a wide wall between its exits (a training scene, not in the paper): robots "
                    f"start at random inside a fence of {radius:.1f} m radius with openings {gap_words} ({what}) "
                    f"and steer to the point straight ahead on a finish line at x = {radius + 2.1:.1f} m. Robots "
                    f"whose straight line meets the wall between the exits must walk along it to one of them, as in "
                    f"the circular fence.",
        obstacles=tuple(ring_fence("Fence/seg", (0.0, 0.0), radius, gaps)),
        spawns=(SpawnRegion(name="inside", area=Annulus(center=(0.0, 0.0), outer_radius=radius - 0.4),
                            goal="finish"),),
        goals=(GoalRegion(name="finish", area=rect(radius + 4.1, 0.0, 2.0, radius + 2.0), goal_point="nearest"),),
        horizon=36.0, target_speed=1.0, max_robots=96, default_robots=48)


def ring_exits_wide() -> Scene:
    """Two 1.8 m exits at +-35 deg of a 5.5 m ring: a 4.9 m wall between them, wider than the circular fence's."""
    return ring_exits("ring_exits_wide", 5.5, [(-35.0, 1.8), (35.0, 1.8)], "a 4.9 m wall between them")


def ring_exits_skew() -> Scene:
    """Two 2 m exits at +15 and -45 deg of a 5 m ring: the nearer exit is not the mirror of the farther."""
    return ring_exits("ring_exits_skew", 5.0, [(-45.0, 2.0), (15.0, 2.0)],
                      "a 3.2 m wall between them, off the ring's axis")


def open_field() -> Scene:
    """No obstacles: robots walk 20 m across open ground (locomotion at the navigation policy's speeds)."""
    return Scene(
        name="open_field",
        description="Open ground (a training scene, not in the paper): robots start at random in a 12 x 12 m square, "
                    "at least 0.7 m apart, and walk to the point straight ahead on a finish line 16 m beyond it, with "
                    "no obstacles. Beside a crowded scene (--scene circular_fence,open_field) it keeps a locomotion "
                    "fine-tune (--freeze-nav --no-freeze-loco) walking at the navigation policy's full speeds.",
        obstacles=(),
        spawns=(SpawnRegion(name="start", area=rect(0.0, 0.0, 6.0, 6.0), goal="finish"),),
        goals=(GoalRegion(name="finish", area=rect(22.0, 0.0, 2.0, 12.0), goal_point="nearest"),),
        horizon=20.0, target_speed=1.0, max_robots=96, default_robots=96)


def doorway() -> Scene:
    """One 2 m exit in a straight fence: how many robots per second a single exit of the circular fence passes."""
    half_gap, half_length = 1.0, 8.0
    return Scene(
        name="doorway",
        description="One 2 m exit (a probe, not in the paper): a straight 16 m fence along x = 0 with a 2 m opening "
                    "at y = 0 (1.94 m clear between the fence's ends; the circular fence's exits are 1.93 m clear); robots start at random in the 7 x 7 m square behind it (x from -8 to -1 m), at least "
                    "0.7 m apart, the circular fence's density at 96 robots when 48 stand there, and all steer to the "
                    "point 3 m beyond the opening. Measures a single exit's throughput (benchmarks/exit_flow.py): "
                    "the circular fence's 95 % out in 36 s needs about 1.6 robots/s through each of its two 2 m exits.",
        obstacles=(wall("Fence/left", (0.0, half_gap), (0.0, half_length)),
                   wall("Fence/right", (0.0, -half_length), (0.0, -half_gap))),
        spawns=(SpawnRegion(name="behind", area=rect(-4.5, 0.0, 3.5, 3.5), goal="beyond"),),
        goals=(GoalRegion(name="beyond", area=rect(3.0, 0.0, 1.0, 3.0), goal_point="center"),),
        horizon=36.0, target_speed=1.0, max_robots=48, default_robots=48)


def maze() -> Scene:
    """Up to 512 robots queue on the right and cross fence-enclosed intersecting paths to a finish line."""
    width = 6.0  # half width of the fenced corridor [m]
    row_spacing, lateral_spacing, per_row, rows = 1.5, 1.5, 8, 64
    first_row = 30.5
    back = first_row + row_spacing * (rows - 1) + 1.5
    obstacles = [wall("Fence/left", (-8.0, width), (back, width)), wall("Fence/right", (-8.0, -width), (back, -width)),
                 wall("Fence/back", (back, -width), (back, width))]
    columns = [(2.0 + 4.5 * c, 4.5 + 4.5 * c, "AB"[c % 2]) for c in range(6)]
    islands = {"A": [(-4.5, -0.75), (0.75, 4.5)], "B": [(-width, -3.75), (-2.25, 2.25), (3.75, width)]}
    for c, (x0, x1, kind) in enumerate(columns):
        for k, (y0, y1) in enumerate(islands[kind]):
            loop = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
            segments = polyline(f"Maze/island_{c}{k}", loop)
            # drop the sides that lie on the corridor fence
            segments = [s for s in segments if abs(abs(s.center[1]) - width) > 1e-6 or abs(s.quat[2]) > 1e-6]
            obstacles += segments
    ys = -lateral_spacing * (per_row - 1) / 2 + lateral_spacing * np.arange(per_row)
    points = tuple((first_row + row_spacing * r, float(y)) for r in range(rows) for y in ys)
    return Scene(
        name="maze",
        description="Intersecting-path maze (paper Results, Fig. scalability B, and the PPO comparison): a 12 m "
                    "wide fenced corridor; robots start on the right in rows of 8 (1.5 m apart, rows 1.5 m apart, "
                    "nearest rows first), cross a 27 m maze of fenced islands (six staggered columns) whose gaps "
                    "form intersecting paths, "
                    "and must pass the finish line at x = -1 m within 300 s. Target velocity fixed toward -x. "
                    "Tested with 128, 256, 384 and 512 robots.",
        obstacles=tuple(obstacles),
        spawns=(SpawnRegion(name="queue", area=PointSet(points=points), goal="finish", heading="fixed",
                            heading_yaw=math.pi, target="fixed", target_yaw=math.pi),),
        goals=(GoalRegion(name="finish", area=rect(-4.5, 0.0, 3.5, 5.9), goal_point="nearest"),),
        horizon=300.0, target_speed=1.0, max_robots=512, default_robots=512, eval_counts=(128, 256, 384, 512))


# --------------------------------------------------------------------------------------------------------------
# PPO comparison training scenes (Baseline comparisons, Fig. "Baseline comparison against PPO")


def position_exchange() -> Scene:
    """16 robots in four corner blocks swap to the diagonally opposite corner of an 8 x 12 m area."""
    hx, hy = 6.0, 4.0
    walls = polyline("Walls/side", [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy), (hx, hy)], thickness=WALL_THICKNESS)
    block = [(0.6, 0.6), (-0.6, 0.6), (0.6, -0.6), (-0.6, -0.6)]
    corners = {"ne": (4.2, 2.2), "nw": (-4.2, 2.2), "sw": (-4.2, -2.2), "se": (4.2, -2.2)}
    opposite = {"ne": "sw", "nw": "se", "sw": "ne", "se": "nw"}
    # robot k of a corner goes to the point reflection of its start through the origin (point k of the opposite set)
    points = {k: tuple((cx + dx, cy + dy) for dx, dy in block) for k, (cx, cy) in corners.items() if k in ("ne", "nw")}
    points["sw"] = tuple((-x, -y) for x, y in points["ne"])
    points["se"] = tuple((-x, -y) for x, y in points["nw"])
    spawns = tuple(SpawnRegion(name=k, area=PointSet(points=points[k]), goal=f"to_{opposite[k]}") for k in corners)
    goals = tuple(GoalRegion(name=f"to_{k}", area=PointSet(points=points[k], radius=0.5)) for k in corners)
    return Scene(
        name="position_exchange",
        description="Diagonal position exchange (PPO comparison, training scenario A): 16 robots in 2 x 2 blocks "
                    "(1.2 m apart) at the four corners of a walled 12 x 8 m area move to the predefined positions "
                    "of the diagonally opposite corner (point reflection through the centre). Success: within "
                    "0.5 m of a goal position of that corner.",
        obstacles=tuple(walls), spawns=spawns, goals=goals, horizon=20.0, target_speed=1.0,
        max_robots=16, default_robots=16)


def fence_exit_radial() -> Scene:
    """48 robots leave a circular enclosure through six radial fenced paths at a fixed target direction."""
    radius, half_width, length = 4.5, 0.63, 3.0
    angles = [k * math.pi / 3 for k in range(-2, 4)]
    half_gap = math.asin(half_width / radius)
    obstacles = ring_fence("Fence/ring", (0.0, 0.0), radius, [(a, half_gap) for a in angles])
    start_r = math.sqrt(radius ** 2 - half_width ** 2)
    for k, a in enumerate(angles):
        u, n = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
        for side, s in (("left", 1.0), ("right", -1.0)):
            obstacles.append(wall(f"Fence/path_{k}_{side}", start_r * u + s * half_width * n,
                                  (radius + length) * u + s * half_width * n))
    return Scene(
        name="fence_exit_radial",
        description="Fence exit with radial paths (PPO comparison, training scenario B): 48 robots start at random "
                    "inside a circular fence of 4.5 m radius and leave through six 1.26 m openings, each continued "
                    "by a 3 m fenced radial path, to a ring beyond (8.5-11 m). The target direction is fixed for "
                    "the episode: radially outward through the robot's start.",
        obstacles=tuple(obstacles),
        spawns=(SpawnRegion(name="inside", area=Annulus(center=(0.0, 0.0), outer_radius=4.05), goal="outside",
                            target="initial"),),
        goals=(GoalRegion(name="outside", area=Annulus(center=(0.0, 0.0), outer_radius=11.0, inner_radius=8.5),
                          goal_point="nearest"),),
        horizon=20.0, target_speed=1.0, max_robots=96, default_robots=48)


def cylinder_crossing() -> Scene:
    """Two groups of 16 cross a cylinder field in opposite directions between two regions."""
    rng = np.random.default_rng(109)
    centers = scatter(rng, (-4.0, -6.0), (4.0, 6.0), 1.9)
    cylinders = [tree(f"Cylinders/cyl_{i:03d}", x, y, rng.uniform(0.2, 0.4), height=2.0)
                 for i, (x, y) in enumerate(centers)]
    west, east = rect(-6.5, 0.0, 1.5, 4.0), rect(6.5, 0.0, 1.5, 4.0)
    return Scene(
        name="cylinder_crossing",
        description="Cylinder field crossing (PPO comparison, training scenario C): 32 robots in two groups start "
                    "in regions on either side of an 8 x 12 m field of cylinders (r 0.2-0.4 m, >= 1.9 m apart) and "
                    "cross it in opposite directions, each group to the other's region.",
        obstacles=tuple(cylinders),
        spawns=(SpawnRegion(name="west", area=west, goal="east_goal"),
                SpawnRegion(name="east", area=east, goal="west_goal")),
        goals=(GoalRegion(name="west_goal", area=west), GoalRegion(name="east_goal", area=east)),
        horizon=20.0, target_speed=1.0, max_robots=64, default_robots=32)


# --------------------------------------------------------------------------------------------------------------
# narrow passages (Baseline comparisons, Fig. "Narrow-region traversal")


def gap(width: float) -> Scene:
    """Five robots in a line pass a gap of ``width`` between two cubes."""
    side = 2.0
    cubes = [Box(name=f"Cubes/{k}", center=(0.0, s * (0.5 * width + 0.5 * side), 0.5 * side),
                 half_extents=(0.5 * side, 0.5 * side, 0.5 * side)) for k, s in (("left", 1.0), ("right", -1.0))]
    line = tuple((-2.0 - 1.5 * k, 0.0) for k in range(5))
    return Scene(
        name=f"gap_{width:.1f}",
        description=f"Narrow gap of {width:.1f} m (PPO comparison, Fig. narrow-region B-D): two 2 m cubes leave a "
                    f"{width:.1f} m passage at x = 0; five robots stand in a line in front of it, 1.5 m apart "
                    "(first at x = -2 m), and steer to a point 4 m behind the gap.",
        obstacles=tuple(cubes),
        spawns=(SpawnRegion(name="line", area=PointSet(points=line), goal="beyond", heading="fixed"),),
        goals=(GoalRegion(name="beyond", area=rect(4.0, 0.0, 1.5, 1.5), goal_point="center"),),
        horizon=20.0, target_speed=1.0, max_robots=5, default_robots=5)


def bush() -> Scene:
    """A narrow path through a field of bushes (mesh obstacles)."""
    rng = np.random.default_rng(111)

    def centerline(x: np.ndarray) -> np.ndarray:
        return 0.6 * np.sin(2 * np.pi * np.clip(x, 0.0, 9.0) / 9.0)

    # candidates carry their radius so that the path filter and the spacing act together (bushes fill up to the
    # path); the noise of bush_mesh swells a bush by up to 10 %
    candidates = rng.uniform((0.3, -5.0), (8.7, 5.0), size=(4000, 2))
    radii = rng.uniform(0.45, 0.75, size=len(candidates))
    clear = np.abs(candidates[:, 1] - centerline(candidates[:, 0])) >= 0.5 + 1.1 * radii
    candidates, radii = candidates[clear], radii[clear]
    kept = greedy_spaced(candidates, 1.1)
    bushes = [bush_mesh(f"Bushes/bush_{i:03d}", x, y, r, rng.uniform(0.6, 1.1), rng)
              for i, ((x, y), r) in enumerate(zip(candidates[kept], radii[kept]))]
    return Scene(
        name="bush",
        description="Bush path (PPO comparison, Fig. narrow-region A): four robots pass a 9 x 10 m field of "
                    "irregular bushes (triangle meshes, r 0.45-0.75 m, 0.6-1.1 m high) along its only path, at least "
                    "1 m wide (centre line y = 0.6 sin(2 pi x / 9)).",
        obstacles=tuple(bushes),
        spawns=(SpawnRegion(name="start", area=rect(-2.2, 0.0, 1.0, 1.2), goal="finish"),),
        goals=(GoalRegion(name="finish", area=rect(11.0, 0.0, 1.2, 1.5)),),
        horizon=20.0, target_speed=1.0, max_robots=8, default_robots=4)


# --------------------------------------------------------------------------------------------------------------
# real-world scenes rebuilt in simulation (Results, Fig. "Real-world demonstrations")


def pavilion() -> Scene:
    """Robots from three sides pass a pavilion with a table and four stools in its centre."""
    half, opening = 3.5, 0.8
    obstacles = [tree(f"Pillars/pillar_{i}", sx * half, sy * half, 0.15, height=2.5)
                 for i, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1)))]
    for side, (u, n) in {"east": ((0, 1), (1, 0)), "north": ((-1, 0), (0, 1)), "west": ((0, -1), (-1, 0)),
                         "south": ((1, 0), (0, -1))}.items():
        u, n = np.array(u, dtype=float), np.array(n, dtype=float)
        for k, (a, b) in enumerate(((opening, half), (-half, -opening))):
            obstacles.append(wall(f"Benches/{side}_{k}", half * n + a * u, half * n + b * u, height=0.45,
                                  thickness=0.3))
    obstacles.append(tree("Furniture/table", 0.0, 0.0, 0.5, height=0.75))
    obstacles += [tree(f"Furniture/stool_{i}", sx * 0.85, sy * 0.85, 0.2, height=0.45)
                  for i, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1)))]
    return Scene(
        name="pavilion",
        description="Pavilion (paper Results, real-world scenario C): a 7 x 7 m pavilion with corner pillars and "
                    "stone benches leaving a 1.6 m entrance in each side, a stone table (r 0.5 m) and four stools "
                    "(r 0.2 m) in its centre. Four robots from three directions (two from the west, one each from "
                    "the south and north) cross it to the exit on the opposite side.",
        obstacles=tuple(obstacles),
        spawns=(SpawnRegion(name="west", area=rect(-5.5, 0.0, 1.0, 1.0), goal="east_exit", share=2.0),
                SpawnRegion(name="south", area=rect(0.0, -5.5, 1.0, 1.0), goal="north_exit"),
                SpawnRegion(name="north", area=rect(0.0, 5.5, 1.0, 1.0), goal="south_exit")),
        goals=(GoalRegion(name="east_exit", area=rect(5.8, 0.0, 1.2, 1.5)),
               GoalRegion(name="north_exit", area=rect(0.0, 5.8, 1.5, 1.2)),
               GoalRegion(name="south_exit", area=rect(0.0, -5.8, 1.5, 1.2))),
        horizon=20.0, target_speed=1.0, max_robots=12, default_robots=4)


def cluttered_room() -> Scene:
    """Two groups exchange sides of a walled room with randomly placed boxes."""
    rng = np.random.default_rng(113)
    hx, hy = 5.0, 4.0
    t = WALL_THICKNESS
    obstacles = polyline("Walls/side", [(hx + t / 2, hy + t / 2), (-hx - t / 2, hy + t / 2),
                                        (-hx - t / 2, -hy - t / 2), (hx + t / 2, -hy - t / 2),
                                        (hx + t / 2, hy + t / 2)], height=1.5, thickness=t)
    centers = scatter(rng, (-2.2, -3.2), (2.2, 3.2), 1.6)[:10]
    for i, (x, y) in enumerate(centers):
        half = rng.uniform(0.3, 0.6, size=2)
        height = rng.uniform(0.4, 1.0)
        obstacles.append(Box(name=f"Clutter/box_{i:02d}", center=(x, y, 0.5 * height),
                             quat=yaw_quat(rng.uniform(-math.pi, math.pi)),
                             half_extents=(half[0], half[1], 0.5 * height)))
    west, east = rect(-4.0, 0.0, 0.5, 2.5), rect(4.0, 0.0, 0.5, 2.5)
    return Scene(
        name="cluttered_room",
        description="Cluttered room (paper Results, real-world scenario E): a walled 10 x 8 m room with ten "
                    "randomly placed and rotated boxes (0.6-1.2 m sides, 0.4-1.0 m high) in its middle; two groups "
                    "of three start at opposite walls and exchange sides.",
        obstacles=tuple(obstacles),
        spawns=(SpawnRegion(name="west", area=west, goal="east_goal"),
                SpawnRegion(name="east", area=east, goal="west_goal")),
        goals=(GoalRegion(name="west_goal", area=west), GoalRegion(name="east_goal", area=east)),
        horizon=20.0, target_speed=1.0, max_robots=12, default_robots=6)


# --------------------------------------------------------------------------------------------------------------
# behaviour comparison (Results, Fig. "Behavioral comparison with heuristic and learning-based baselines")


CORNER_WIDTH = 1.8  # clear width of the cornered passage [m]


def cornered_passage(*, corner_x: float = 6.0, exit_y: float = 5.0, horizon: float = 30.0) -> Scene:
    """Three robots in file walk an L-shaped walled corridor with a 90 deg left turn to goals past its exit.

    Args:
        corner_x: centre line of leg B [m] (leg A runs from its back wall at x = -2 m to the corner).
        exit_y: open end of leg B [m].
        horizon: episode length [s].
    """
    half = 0.5 * CORNER_WIDTH + 0.5 * WALL_THICKNESS  # corridor centre line to wall centre line
    back = -2.0  # back wall face [m]
    outer = [(back - 0.5 * WALL_THICKNESS, -half), (corner_x + half, -half), (corner_x + half, exit_y)]
    inner = [(back - 0.5 * WALL_THICKNESS, half), (corner_x - half, half), (corner_x - half, exit_y)]
    obstacles = (polyline("Walls/outer", outer, thickness=WALL_THICKNESS)
                 + polyline("Walls/inner", inner, thickness=WALL_THICKNESS)
                 + [wall("Walls/back", outer[0], inner[0], thickness=WALL_THICKNESS)])
    # robot k of the file (k = 0 leads) steers to goal point k: the leader to the far middle point, the others
    # to the sides, so that a robot that has arrived does not stand in the way of the ones behind it
    file = ((1.0, 0.0), (-0.2, 0.0), (-1.4, 0.0))
    goals = ((corner_x, exit_y + 2.2), (corner_x - 1.1, exit_y + 1.0), (corner_x + 1.1, exit_y + 1.0))
    w = 0.5 * CORNER_WIDTH
    return Scene(
        name="cornered_passage",
        description=f"Cornered passage (paper Results, Fig. behaviour comparison): an L-shaped corridor, "
                    f"{CORNER_WIDTH:g} m clear width between 1 m high, {WALL_THICKNESS:g} m thick walls, with a "
                    f"90 deg left turn. Leg A runs along +x from a closed back end at x = {back:g} m to the corner "
                    f"(centre line y = 0, wall faces y = +-{w:g} m); leg B runs along +y (centre line "
                    f"x = {corner_x:g} m, wall faces x = {corner_x - w:g} and {corner_x + w:g} m) to its open end at "
                    f"y = {exit_y:g} m. Three robots stand in file on leg A's centre line at x = 1.0, -0.2, -1.4 m "
                    f"(1.2 m apart, facing +x); the leader steers to ({goals[0][0]:g}, {goals[0][1]:g}), the second "
                    f"to ({goals[1][0]:g}, {goals[1][1]:g}), the third to ({goals[2][0]:g}, {goals[2][1]:g}), "
                    f"1-2.2 m past the exit. Success: within 0.5 m of a goal point. The target direction points "
                    f"straight at the goal point, across the inner corner, so the inner wall must be followed. "
                    f"Horizon {horizon:g} s (a 1 m/s walk plus margin).",
        obstacles=tuple(obstacles),
        spawns=(SpawnRegion(name="file", area=PointSet(points=file), goal="past_exit", heading="fixed",
                            heading_yaw=0.0),),
        goals=(GoalRegion(name="past_exit", area=PointSet(points=goals, radius=0.5)),),
        horizon=horizon, target_speed=1.0, max_robots=3, default_robots=3)

GAP_WIDTHS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)

SCENES: dict[str, Callable[[], Scene]] = {
    "forest_crossing": forest_crossing,
    "grove_path": grove_path,
    "bridge_crossing": bridge_crossing,
    "fence_escape": fence_escape,
    "circular_fence": circular_fence,
    "ring_exits_wide": ring_exits_wide,
    "ring_exits_skew": ring_exits_skew,
    "maze": maze,
    "open_field": open_field,
    "doorway": doorway,
    "position_exchange": position_exchange,
    "fence_exit_radial": fence_exit_radial,
    "cylinder_crossing": cylinder_crossing,
    **{f"gap_{w:.1f}": (lambda w=w: gap(w)) for w in GAP_WIDTHS},
    "bush": bush,
    "pavilion": pavilion,
    "cluttered_room": cluttered_room,
    "cornered_passage": cornered_passage,
}
"""Scene name -> builder; every entry is committed as ``scenes/<name>.usda``."""


def build(names: Iterable[str] | None = None, out_dir: Path = HERE) -> list[Path]:
    """Build, validate and write scenes.

    Args:
        names: scene names (all when None).
        out_dir: output folder.

    Returns:
        The written files.
    """
    written = []
    for name in names or SCENES:
        if name not in SCENES:
            raise SystemExit(f"unknown scene {name!r}; known: {', '.join(SCENES)}")
        scene = SCENES[name]()
        assert scene.name == name, (scene.name, name)
        scene.validate(scene.default_robots)
        path = Path(out_dir) / f"{name}.usda"
        write_scene(scene, path)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python scenes/generate.py [--out DIR] [NAME ...]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("names", nargs="*", help="scenes to build (default: all)")
    parser.add_argument("--out", type=Path, default=HERE, help="output folder (default: scenes/)")
    args = parser.parse_args(argv)
    for path in build(args.names or None, args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
