# SPDX-License-Identifier: Apache-2.0
"""Scene schema, USD round trip, validation errors, spawning and the committed scenes."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from scriptload import load_script

from warpswarm.scenes import (
    SPAWN_CLEARANCE,
    SPAWN_SPACING,
    Annulus,
    Box,
    Cylinder,
    GoalRegion,
    MeshObstacle,
    PointSet,
    Rectangle,
    Scene,
    SceneError,
    SpawnRegion,
    find_scene,
    load_scene,
    scene_names,
    scenes_dir,
    write_scene,
)
from warpswarm.scenes.__main__ import main as cli
from warpswarm.scenes.geometry import quat_to_matrix, yaw_quat

pxr = pytest.importorskip("pxr")
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics  # noqa: E402

COMMITTED = scene_names()


def _min_pair_distance(xy: np.ndarray) -> float:
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    d[np.diag_indices(len(xy))] = np.inf
    return float(d.min())


def _octahedron(center, size) -> MeshObstacle:
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float) * size
    faces = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    return MeshObstacle(name="Rocks/octa", vertices=v + np.asarray(center), indices=np.array(faces).reshape(-1))


def _api_scene(**overrides) -> Scene:
    """A scene using every obstacle type, region kind and rule."""
    tilt = (math.sin(0.2) * np.array([1.0, 0.0, 0.0])).tolist() + [math.cos(0.2)]
    fields = dict(
        name="api_scene",
        description="every feature",
        obstacles=(
            Box(name="wall", center=(0.0, 4.0, 0.5), quat=yaw_quat(0.3), half_extents=(3.0, 0.05, 0.5)),
            Box(name="Crates/crate_0", center=(3.0, -3.0, 0.25), quat=tilt, half_extents=(0.25, 0.3, 0.25)),
            Cylinder(name="tree", center=(2.0, 0.0, 1.5), radius=0.2, half_height=1.5),
            Cylinder(name="log", center=(-1.0, -4.0, 0.2), quat=(0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5)),
                     radius=0.2, half_height=1.0),
            _octahedron((-2.0, 1.0, 0.3), 0.6),
        ),
        spawns=(
            SpawnRegion(name="west", area=Rectangle(center=(-7.0, 0.0), half_size=(1.5, 2.0), yaw=0.4), goal="east",
                        share=2.0),
            SpawnRegion(name="ring", area=Annulus(center=(9.0, 0.0), outer_radius=2.0, inner_radius=0.5),
                        goal="around", heading="random", target="initial"),
            SpawnRegion(name="line", area=PointSet(points=((0.0, -7.0), (1.0, -7.0), (2.0, -7.0))), goal="spots",
                        heading="fixed", heading_yaw=1.2, target="fixed", target_yaw=-2.5, pick="random", count=3),
        ),
        goals=(
            GoalRegion(name="east", area=Rectangle(center=(7.0, 0.0), half_size=(1.0, 1.5), yaw=-0.2)),
            GoalRegion(name="around", area=Annulus(center=(-7.0, 0.0), outer_radius=3.5, inner_radius=1.0),
                       goal_point="nearest"),
            GoalRegion(name="spots", area=PointSet(points=((0.0, 7.0), (1.0, 7.0), (2.0, 7.0)), radius=0.4)),
        ),
        horizon=25.0, target_speed=1.25, max_robots=40, default_robots=12, eval_counts=(6, 12),
    )
    fields.update(overrides)
    return Scene(**fields)


# --------------------------------------------------------------------------------------------------------------
# committed scenes


def test_committed_scenes_exist():
    expected = {"forest_crossing", "grove_path", "bridge_crossing", "fence_escape", "circular_fence", "maze",
                "position_exchange", "fence_exit_radial", "cylinder_crossing", "bush", "pavilion", "cluttered_room",
                *(f"gap_{w:.1f}" for w in (0.5, 0.6, 0.7, 0.8, 0.9, 1.0))}
    assert expected <= set(COMMITTED)


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_scene_loads_and_spawns_default(name):
    scene = load_scene(find_scene(name))
    assert scene.name == name
    assert 1 <= scene.default_robots <= scene.max_robots
    episode = scene.sample_episode(scene.default_robots, np.random.default_rng(7))
    assert episode.n_robots == scene.default_robots
    if episode.n_robots > 1:
        assert _min_pair_distance(episode.spawn_xy) >= SPAWN_SPACING - 1e-9
    assert scene.clearance(episode.spawn_xy).min() >= SPAWN_CLEARANCE - 1e-9
    for g, spawn in enumerate(scene.spawns):
        rows = episode.group == g
        if isinstance(spawn.area, PointSet):
            assert np.isin(episode.slot[rows], np.arange(len(spawn.area.points))).all()
        else:
            assert spawn.area.contains(episode.spawn_xy[rows]).all()
    assert scene.in_goal(episode.goal_xy, episode.group).all()
    assert not scene.in_goal(episode.spawn_xy, episode.group).any()
    assert np.allclose(np.linalg.norm(episode.target_dir, axis=1), 1.0)


def test_committed_scenes_match_generators(tmp_path):
    generators = load_script(scenes_dir() / "generate.py", "scene_generators")
    assert set(generators.SCENES) == set(COMMITTED)
    for path in generators.build(None, tmp_path):
        assert load_scene(path).allclose(load_scene(find_scene(path.stem))), path.stem


@pytest.mark.parametrize("name, radius, exits, wall", [("ring_exits_wide", 5.5, (-35.0, 35.0), 4.9),
                                                      ("ring_exits_skew", 5.0, (-45.0, 15.0), 3.2)])
def test_ring_exit_scenes_have_a_wide_wall_between_their_exits(name, radius, exits, wall):
    scene = load_scene(find_scene(name))
    r = np.linspace(0.0, radius + 1.0, 400)

    def ray_clearance(deg):
        a = math.radians(deg)
        return scene.clearance(np.stack([r * math.cos(a), r * math.sin(a)], axis=1)).min()

    for deg in exits:  # a robot (0.3 m half-width) walks straight out through each exit's centre
        assert ray_clearance(deg) > 0.3, deg
    blocked = [deg for deg in np.arange(exits[0], exits[1], 0.5) if ray_clearance(deg) < 0.05]
    arc = radius * math.radians(max(blocked) - min(blocked))
    assert abs(arc - wall) < 0.25, arc
    assert ray_clearance(180.0) < 0.05 and ray_clearance(0.5 * (exits[0] + exits[1])) < 0.05


def test_paper_figures():
    fence = load_scene(find_scene("circular_fence"))
    assert fence.horizon == 36.0 and fence.eval_counts == (24, 48, 72, 96)
    segments = [o for o in fence.obstacles if isinstance(o, Box)]
    radii = [np.hypot(*b.center[:2]) for b in segments]
    assert np.allclose(radii, 5.9, atol=0.02)  # 11.8 m diameter
    maze = load_scene(find_scene("maze"))
    assert maze.horizon == 300.0 and maze.default_robots == 512
    maze.sample_episode(512, np.random.default_rng(0))
    gaps = {name: load_scene(find_scene(name)) for name in COMMITTED if name.startswith("gap_")}
    for name, scene in gaps.items():
        left, right = sorted(scene.obstacles, key=lambda b: b.center[1])
        width = (right.center[1] - right.half_extents[1]) - (left.center[1] + left.half_extents[1])
        assert width == pytest.approx(float(name[4:]), abs=1e-9)
        assert scene.default_robots == 5
        line = scene.spawns[0].area.array
        assert np.allclose(np.diff(line[:, 0]), -1.5)


# --------------------------------------------------------------------------------------------------------------
# USD round trip and unit / up-axis handling


def test_round_trip(tmp_path):
    scene = _api_scene()
    scene.validate()
    write_scene(scene, tmp_path / "api.usda")
    loaded = load_scene(tmp_path / "api.usda")
    assert loaded.allclose(scene, atol=1e-6)
    assert [type(o) for o in loaded.obstacles] == [type(o) for o in scene.obstacles]
    assert [o.name for o in loaded.obstacles] == [o.name for o in scene.obstacles]
    assert loaded.spawns[2].count == 3 and loaded.spawns[1].count is None
    # a real difference is detected
    moved = _api_scene(horizon=25.1)
    assert not loaded.allclose(moved)
    stage = Usd.Stage.Open(str(tmp_path / "api.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == "Z" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    crate = stage.GetPrimAtPath("/World/Obstacles/Crates/crate_0")
    assert crate.IsA(UsdGeom.Cube) and crate.HasAPI(UsdPhysics.CollisionAPI)
    assert stage.GetPrimAtPath("/World/Obstacles/tree").IsA(UsdGeom.Cylinder)
    assert stage.GetPrimAtPath("/World/Obstacles/Rocks/octa").IsA(UsdGeom.Mesh)
    rel = stage.GetPrimAtPath("/World/Spawns/west").GetRelationship("warpswarm:goal")
    assert [str(t) for t in rel.GetTargets()] == ["/World/Goals/east"]


def test_y_up_centimetre_stage_equals_z_up_metre_stage(tmp_path):
    scene = _api_scene()
    write_scene(scene, tmp_path / "zm.usda")
    write_scene(scene, tmp_path / "ycm.usda", up_axis="Y", meters_per_unit=0.01)
    stage = Usd.Stage.Open(str(tmp_path / "ycm.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    # the file really is in Y-up centimetres: the tree (center z = 1.5 m) sits at stage y = 150
    translate = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Obstacles/tree")).GetOrderedXformOps()[0].Get()
    assert np.allclose(translate, (200.0, 150.0, 0.0))
    zm, ycm = load_scene(tmp_path / "zm.usda"), load_scene(tmp_path / "ycm.usda")
    assert ycm.allclose(zm, atol=1e-6)
    assert ycm.allclose(scene, atol=1e-6)


def test_hand_authored_nested_transforms(tmp_path):
    """A Y-up stage in millimetres with nested, rotated and scaled xforms and a Y-axis cylinder."""
    stage = Usd.Stage.CreateNew(str(tmp_path / "hand.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.001)
    root = UsdGeom.Xform.Define(stage, "/Env").GetPrim()
    stage.SetDefaultPrim(root)
    root.CreateAttribute("warpswarm:maxRobots", Sdf.ValueTypeNames.Int).Set(4)
    root.CreateAttribute("warpswarm:defaultRobots", Sdf.ValueTypeNames.Int).Set(2)
    group = UsdGeom.Xform.Define(stage, "/Env/Group")
    group.AddTranslateOp().Set(Gf.Vec3d(1000.0, 0.0, -2000.0))  # world (1, 2, 0) m
    group.AddRotateYOp().Set(90.0)  # +90 deg about up = +90 deg yaw
    cube = UsdGeom.Cube.Define(stage, "/Env/Group/block")
    cube.CreateSizeAttr(1.0)
    cube.AddTranslateOp().Set(Gf.Vec3d(0.0, 250.0, 0.0))  # 0.25 m up
    cube.AddScaleOp().Set(Gf.Vec3f(400.0, 500.0, 200.0))  # local x 0.4, up 0.5, local z 0.2 m
    UsdPhysics.CollisionAPI.Apply(cube.GetPrim())
    pole = UsdGeom.Cylinder.Define(stage, "/Env/pole")
    pole.CreateAxisAttr("Y")  # Y is up in this stage
    pole.CreateRadiusAttr(100.0)
    pole.CreateHeightAttr(2000.0)
    pole.AddTranslateOp().Set(Gf.Vec3d(-3000.0, 1000.0, 0.0))
    UsdPhysics.CollisionAPI.Apply(pole.GetPrim())
    goal = UsdGeom.Xform.Define(stage, "/Env/finish")
    goal.AddTranslateOp().Set(Gf.Vec3d(6000.0, 0.0, 0.0))
    goal.GetPrim().CreateAttribute("warpswarm:region", Sdf.ValueTypeNames.Token).Set("goal")
    goal.GetPrim().CreateAttribute("warpswarm:kind", Sdf.ValueTypeNames.Token).Set("disc")
    goal.GetPrim().CreateAttribute("warpswarm:outerRadius", Sdf.ValueTypeNames.Double).Set(1000.0)
    spawn = UsdGeom.Xform.Define(stage, "/Env/start")
    spawn.AddTranslateOp().Set(Gf.Vec3d(-6000.0, 0.0, 0.0))
    spawn.AddRotateYOp().Set(30.0)
    spawn.GetPrim().CreateAttribute("warpswarm:region", Sdf.ValueTypeNames.Token).Set("spawn")
    spawn.GetPrim().CreateAttribute("warpswarm:kind", Sdf.ValueTypeNames.Token).Set("rectangle")
    spawn.GetPrim().CreateAttribute("warpswarm:halfSize", Sdf.ValueTypeNames.Double2).Set(Gf.Vec2d(1000.0, 500.0))
    spawn.GetPrim().CreateRelationship("warpswarm:goal").SetTargets(["/Env/finish"])
    stage.Save()

    scene = load_scene(tmp_path / "hand.usda")
    block = next(o for o in scene.obstacles if o.name == "Group/block")
    assert np.allclose(block.center, (1.0, 2.0, 0.25))
    rot = quat_to_matrix(block.quat)
    assert np.allclose(rot @ [1, 0, 0], [0, 1, 0], atol=1e-9)  # yawed by +90 deg
    assert np.allclose(rot @ [0, 1, 0], [0, 0, 1], atol=1e-9)  # the cube's local y is the stage's up axis
    assert np.allclose(block.half_extents, (0.2, 0.25, 0.1))  # along the cube's own axes
    pole_obstacle = next(o for o in scene.obstacles if o.name == "pole")
    assert np.allclose(pole_obstacle.center, (-3.0, 0.0, 1.0))
    assert np.allclose(quat_to_matrix(pole_obstacle.quat)[:, 2], [0, 0, 1], atol=1e-9)
    assert pole_obstacle.radius == pytest.approx(0.1) and pole_obstacle.half_height == pytest.approx(1.0)
    start = scene.spawns[0].area
    assert np.allclose(start.center, (-6.0, 0.0)) and start.yaw == pytest.approx(math.radians(30.0))
    assert np.allclose(start.half_size, (1.0, 0.5))
    assert scene.goals[0].area.outer_radius == pytest.approx(1.0)
    assert scene.name == "hand" and scene.horizon == 20.0


# --------------------------------------------------------------------------------------------------------------
# validation errors


def _write_and_edit(tmp_path: Path, scene: Scene, edit) -> Path:
    path = tmp_path / "edited.usda"
    write_scene(scene, path)
    stage = Usd.Stage.Open(str(path))
    edit(stage)
    stage.Save()
    return path


def test_error_no_spawn_region(tmp_path):
    path = _write_and_edit(tmp_path, _api_scene(), lambda s: s.RemovePrim("/World/Spawns"))
    with pytest.raises(SceneError, match="no spawn region") as info:
        load_scene(path)
    assert str(path) in str(info.value)


def test_error_no_goal_region(tmp_path):
    path = _write_and_edit(tmp_path, _api_scene(), lambda s: s.RemovePrim("/World/Goals"))
    with pytest.raises(SceneError, match="no goal region"):
        load_scene(path)
    with pytest.raises(SceneError, match="no goal region"):
        _api_scene(goals=())
    with pytest.raises(SceneError, match="no spawn region"):
        _api_scene(spawns=())


def test_error_spawn_overlaps_geometry(tmp_path):
    crate = Box(name="Clutter/crate", center=(-7.5, 0.5, 0.3), half_extents=(0.2, 0.2, 0.3))
    scene = _api_scene(obstacles=_api_scene().obstacles + (crate,))
    write_scene(scene, tmp_path / "overlap.usda")
    with pytest.raises(SceneError, match="overlaps static geometry") as info:
        load_scene(tmp_path / "overlap.usda")
    message = str(info.value)
    assert "/World/Spawns/west" in message and "/World/Obstacles/Clutter/crate" in message
    # the margin counts too: an obstacle 0.2 m outside the region edge is still too close
    near = Cylinder(name="near", center=(9.0, 2.2, 0.5), radius=0.1, half_height=0.5)
    with pytest.raises(SceneError, match=r"spawn region 'ring'.*obstacle 'near'"):
        _api_scene(obstacles=(near,)).validate()
    _api_scene(obstacles=(Cylinder(name="far", center=(9.0, 2.5, 0.5), radius=0.1, half_height=0.5),)).validate()


def test_error_too_many_robots(tmp_path):
    small = _api_scene(spawns=(SpawnRegion(name="box", area=Rectangle(center=(-7.0, 0.0), half_size=(1.0, 1.0)),
                                           goal="east"),), max_robots=10, default_robots=5, eval_counts=())
    capacity = small.spawn_capacity()["box"]
    assert 9 <= capacity < 40  # 2 x 2 m at 0.7 m spacing
    write_scene(dataclass_replace(small, max_robots=60), tmp_path / "crowded.usda")
    with pytest.raises(SceneError, match=rf"asked for 60 robots but its spawn regions hold only {capacity}"):
        load_scene(tmp_path / "crowded.usda")
    write_scene(small, tmp_path / "small.usda")
    load_scene(tmp_path / "small.usda", n_robots=capacity if capacity <= 10 else 10)
    with pytest.raises(SceneError, match="asked for 11 robots but maxRobots is 10"):
        load_scene(tmp_path / "small.usda", n_robots=11)
    with pytest.raises(SceneError, match="maxRobots is 10"):
        small.sample_episode(11, np.random.default_rng(0))
    with pytest.raises(SceneError, match=r"defaultRobots \(12\) <= maxRobots \(10\)"):
        _api_scene(max_robots=10)


def test_error_pinned_counts_and_bad_points():
    scene = _api_scene()
    with pytest.raises(SceneError, match="pin 3 robots"):
        scene.allocate(2)
    tight = _api_scene(spawns=(SpawnRegion(name="pair", area=PointSet(points=((0.0, -7.0), (0.5, -7.0))),
                                           goal="east"),), default_robots=2, max_robots=2, eval_counts=())
    with pytest.raises(SceneError, match="points 0 and 1 are 0.500 m apart"):
        tight.validate()
    with pytest.raises(SceneError, match="unknown goal region 'nowhere'"):
        _api_scene(spawns=(SpawnRegion(name="s", area=Rectangle(center=(0, 0), half_size=(1, 1)), goal="nowhere"),))


def test_error_messages_from_files(tmp_path):
    def retarget(stage):
        stage.GetPrimAtPath("/World/Spawns/west").GetRelationship("warpswarm:goal").SetTargets([])

    with pytest.raises(SceneError, match="/World/Spawns/west: relationship warpswarm:goal"):
        load_scene(_write_and_edit(tmp_path, _api_scene(), retarget))

    def sphere(stage):
        UsdPhysics.CollisionAPI.Apply(UsdGeom.Sphere.Define(stage, "/World/Obstacles/ball").GetPrim())

    with pytest.raises(SceneError, match="unsupported collision prim type 'Sphere'"):
        load_scene(_write_and_edit(tmp_path, _api_scene(), sphere))
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "missing.usda")


def test_unknown_scene_name():
    with pytest.raises(SceneError, match="unknown scene 'no_such_scene'") as info:
        find_scene("no_such_scene")
    assert "circular_fence" in str(info.value) and "maze" in str(info.value)
    assert find_scene("gap_0.7").name == "gap_0.7.usda"
    assert find_scene(str(find_scene("maze"))) == find_scene("maze")


# --------------------------------------------------------------------------------------------------------------
# spawning


def _open_field(n_cylinders: int = 40) -> Scene:
    rng = np.random.default_rng(3)
    cylinders = tuple(Cylinder(name=f"c{i}", center=(x, y, 1.0), radius=0.3, half_height=1.0)
                      for i, (x, y) in enumerate(rng.uniform(-14, 14, size=(n_cylinders, 2))))
    return Scene(name="field", obstacles=cylinders,
                 spawns=(SpawnRegion(name="all", area=Rectangle(center=(0.0, 0.0), half_size=(15.0, 15.0)),
                                     goal="edge"),),
                 goals=(GoalRegion(name="edge", area=Annulus(center=(0.0, 0.0), outer_radius=30, inner_radius=22)),),
                 max_robots=4096, default_robots=512)


def test_spawn_spacing_clearance_and_speed():
    scene = _open_field()
    scene.spawn_capacity()  # capacity is cached with the scene; sampling time is measured without it
    start = time.perf_counter()
    episode = scene.sample_episode(512, np.random.default_rng(0))
    elapsed = time.perf_counter() - start
    assert elapsed < 1.0, f"sampling 512 robots took {elapsed:.2f} s"
    assert _min_pair_distance(episode.spawn_xy) >= SPAWN_SPACING - 1e-9
    assert scene.clearance(episode.spawn_xy).min() >= SPAWN_CLEARANCE - 1e-9
    assert scene.spawns[0].area.contains(episode.spawn_xy).all()
    # the spawns are spread over the region, not packed in a corner
    assert np.abs(episode.spawn_xy.mean(axis=0)).max() < 2.0


def test_spawn_up_to_capacity():
    """Dense requests fall back to lattices and still respect the spacing; one more robot is an error."""
    scene = load_scene(find_scene("fence_escape"))
    scene = dataclass_replace(scene, max_robots=scene.spawn_capacity()["inside"] + 1)
    capacity = scene.spawn_capacity()["inside"]
    for n in (int(0.6 * capacity), capacity):
        episode = scene.sample_episode(n, np.random.default_rng(n))
        assert episode.n_robots == n
        assert _min_pair_distance(episode.spawn_xy) >= SPAWN_SPACING - 1e-9
        assert scene.clearance(episode.spawn_xy).min() >= SPAWN_CLEARANCE - 1e-9
    with pytest.raises(SceneError, match=f"asked for {capacity + 1} robots but its spawn regions hold only"):
        scene.sample_episode(capacity + 1, np.random.default_rng(0))


def test_sampling_is_deterministic_and_varies_with_seed():
    scene = load_scene(find_scene("circular_fence"))
    a = scene.sample_episode(48, np.random.default_rng(5))
    b = scene.sample_episode(48, np.random.default_rng(5))
    c = scene.sample_episode(48, np.random.default_rng(6))
    assert np.array_equal(a.spawn_xy, b.spawn_xy) and np.array_equal(a.goal_xy, b.goal_xy)
    assert not np.allclose(a.spawn_xy, c.spawn_xy)


def test_allocation_and_rules():
    scene = _api_scene()
    assert scene.allocate(12).tolist() == [6, 3, 3]  # 3 pinned, 9 split 2:1
    episode = scene.sample_episode(12, np.random.default_rng(1))
    assert episode.group.tolist() == [0] * 6 + [1] * 3 + [2] * 3
    line = episode.group == 2
    assert sorted(episode.slot[line].tolist()) == [0, 1, 2]
    assert np.allclose(episode.spawn_yaw[line], 1.2)
    assert episode.target_fixed[line].all()
    assert np.allclose(episode.target_dir[line], [math.cos(-2.5), math.sin(-2.5)])
    # point-set goal paired with a point-set spawn of equal length: robot k goes to goal point k
    assert np.allclose(episode.goal_xy[line], np.array(scene.goals[2].area.points)[episode.slot[line]])
    west = episode.group == 0
    toward = episode.goal_xy[west] - episode.spawn_xy[west]
    assert np.allclose(episode.spawn_yaw[west], np.arctan2(toward[:, 1], toward[:, 0]))
    assert not episode.target_fixed[west].any()
    ring = episode.group == 1
    assert episode.target_fixed[ring].all()  # "initial": frozen spawn -> goal direction
    nearest = scene.goals[1].area.nearest(episode.spawn_xy[ring], 0.5)
    assert np.allclose(episode.goal_xy[ring], nearest)
    # live vs frozen target directions after moving
    moved = episode.spawn_xy + 1.0
    direction = episode.target_direction(moved)
    live = (episode.goal_xy[west] - moved[west]) / np.linalg.norm(episode.goal_xy[west] - moved[west], axis=1)[:, None]
    assert np.allclose(direction[west], live)
    assert np.allclose(direction[ring], episode.target_dir[ring])


def test_resample():
    scene = load_scene(find_scene("cylinder_crossing"))
    rng = np.random.default_rng(2)
    episode = scene.sample_episode(32, rng)
    current = episode.spawn_xy + rng.normal(0.0, 0.05, size=episode.spawn_xy.shape)
    reset = np.array([0, 5, 17, 31])
    new = scene.resample(episode, reset, np.random.default_rng(3), current)
    keep = np.setdiff1d(np.arange(32), reset)
    assert np.array_equal(new.spawn_xy[keep], episode.spawn_xy[keep])
    assert np.array_equal(new.goal_xy[keep], episode.goal_xy[keep])
    assert not np.allclose(new.spawn_xy[reset], episode.spawn_xy[reset])
    to_others = np.linalg.norm(new.spawn_xy[reset][:, None] - current[keep][None], axis=-1)
    assert to_others.min() >= SPAWN_SPACING - 1e-9
    assert _min_pair_distance(new.spawn_xy[reset]) >= SPAWN_SPACING - 1e-9
    assert scene.clearance(new.spawn_xy[reset]).min() >= SPAWN_CLEARANCE - 1e-9
    assert scene.in_goal(new.goal_xy[reset], new.group[reset]).all()
    # a point-set robot keeps its point when it is free, and moves to another free point when it is not
    gap = load_scene(find_scene("gap_0.8"))
    ep = gap.sample_episode(5, np.random.default_rng(0))
    same = gap.resample(ep, [2], np.random.default_rng(0), ep.spawn_xy)
    assert same.slot[2] == ep.slot[2]
    blocked = ep.spawn_xy.copy()
    blocked[0] = ep.spawn_xy[2] + 0.1  # robot 0 walked next to robot 2's start
    moved = gap.resample(ep, [2], np.random.default_rng(0), blocked)
    assert moved.slot[2] == ep.slot[0]  # robot 0's own point is the free one
    # every point taken (robots standing on the starts, as in a full position exchange): the reset robots go to
    # distinct spawn points instead of failing the episode
    crowd = np.concatenate([ep.spawn_xy, [[50.0, 50.0]]])  # not one row per robot: every point is taken
    packed = gap.resample(ep, [1, 2], np.random.default_rng(0), crowd)
    points = gap.spawns[ep.group[1]].area.array
    assert packed.slot[1] != packed.slot[2]
    np.testing.assert_allclose(packed.spawn_xy[[1, 2]], points[packed.slot[[1, 2]]])
    swap = load_scene(find_scene("position_exchange"))
    full = swap.sample_episode(16, np.random.default_rng(1))
    standing = np.concatenate([full.spawn_xy, full.spawn_xy])
    again = swap.resample(full, np.arange(16), np.random.default_rng(1), standing)
    assert np.isfinite(again.spawn_xy).all() and swap.in_goal(again.goal_xy, again.group).all()


def test_in_goal_vectorised():
    scene = _api_scene()
    xy = np.array([[7.0, 0.0], [7.9, 1.4], [7.0 + 1.05 * math.cos(-0.2), 1.05 * math.sin(-0.2)],  # east rect
                   [-7.0, 2.0], [-7.0, 0.5], [-3.6, 0.0],  # annulus 1..3.5 around (-7, 0)
                   [1.0, 7.3], [1.0, 7.5]])  # points, radius 0.4
    group = np.array([0, 0, 0, 1, 1, 1, 2, 2])
    rect = scene.goals[0].area
    inside_rect = (np.abs(rect.to_local(xy[:3])) <= rect.half_size).all(axis=1)
    assert inside_rect.tolist() == [True, False, False]
    assert scene.in_goal(xy, group).tolist() == [True, False, False, True, False, True, True, False]
    # the same point counts for one group and not for another
    assert scene.in_goal(np.array([[7.0, 0.0]] * 3), np.array([0, 1, 2])).tolist() == [True, False, False]
    big = np.random.default_rng(0).uniform(-10, 10, size=(20000, 2))
    groups = np.random.default_rng(1).integers(0, 3, size=20000)
    result = scene.in_goal(big, groups)
    expected = np.zeros(20000, dtype=bool)
    for g, goal in enumerate(scene.goals):
        expected[groups == g] = goal.area.contains(big[groups == g])
    assert np.array_equal(result, expected) and 0 < result.sum() < 20000


def test_static_primitives_and_bounds():
    scene = _api_scene()
    prims = scene.static_primitives()
    assert prims.box_centers.shape == (2, 3) and prims.box_quats.shape == (2, 4)
    assert prims.box_half_extents.dtype == np.float32
    assert prims.cylinder_radii.tolist() == pytest.approx([0.2, 0.2])
    assert prims.cylinder_half_heights.tolist() == pytest.approx([1.5, 1.0])
    assert prims.mesh_vertices.shape == (6, 3) and prims.mesh_indices.shape == (24,)
    assert prims.mesh_indices.dtype == np.int32 and prims.mesh_indices.max() == 5
    two = _api_scene(obstacles=(_octahedron((0, 0, 0), 1.0), dataclass_replace(_octahedron((5, 0, 0), 1.0),
                                                                                  name="second")))
    merged = two.static_primitives()
    assert merged.mesh_vertices.shape == (12, 3) and merged.mesh_indices[24:].min() == 6
    lo, hi = scene.bounds()
    assert lo[0] == pytest.approx(-10.5) and hi[0] == pytest.approx(11.0)  # annuli of 3.5 and 2 m radius
    assert lo[2] <= 0.0 and hi[2] == pytest.approx(3.0)


def test_clearance_geometry():
    scene = _api_scene()
    # 0.5 m from the tree trunk (radius 0.2 at (2, 0)); inside the trunk; next to the tilted log's end
    d = scene.clearance(np.array([[2.7, 0.0], [2.0, 0.05], [20.0, 20.0]]))
    assert d[0] == pytest.approx(0.5) and d[1] == 0.0 and d[2] == 2.0
    # inside the octahedron mesh (winding number) and beside it
    d_mesh = scene.clearance(np.array([[-2.0, 1.0], [-2.0, 2.5]]))
    assert d_mesh[0] == 0.0 and 0.7 < d_mesh[1] < 0.9  # the nearest vertex is 0.9 m away


# --------------------------------------------------------------------------------------------------------------
# command line and plot


def test_cli_check_list_plot(tmp_path, capsys):
    assert cli(["check", "gap_0.7"]) == 0
    assert "gap_0.7" in capsys.readouterr().out
    write_scene(_api_scene(max_robots=400), tmp_path / "crowded.usda")
    assert cli(["check", str(tmp_path / "crowded.usda")]) == 1
    assert "asked for 400 robots" in capsys.readouterr().err
    assert cli(["check", "not_a_scene"]) == 1
    assert "known scenes" in capsys.readouterr().err
    assert cli(["list"]) == 0
    listing = capsys.readouterr().out
    assert all(name in listing for name in COMMITTED)
    out = tmp_path / "pavilion.png"
    assert cli(["plot", "pavilion", "--out", str(out), "--n", "6"]) == 0
    assert out.stat().st_size > 10_000


def test_plot_tracks(tmp_path):
    from warpswarm.scenes.plot import plot_scene

    scene = _api_scene()
    episode = scene.sample_episode(12, np.random.default_rng(0))
    tracks = episode.spawn_xy[None] + np.linspace(0, 1, 20)[:, None, None] * (episode.goal_xy - episode.spawn_xy)
    path = plot_scene(scene, tmp_path / "tracks.png", episode, tracks)
    import matplotlib.image

    image = matplotlib.image.imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 300


def dataclass_replace(obj, **changes):
    import dataclasses

    return dataclasses.replace(obj, **changes)
