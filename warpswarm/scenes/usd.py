# SPDX-License-Identifier: Apache-2.0
"""Read and write scenes as USD stages (schema: ``scenes/README.md``).

Static geometry is ``UsdGeom.Cube`` / ``Cylinder`` / ``Mesh`` prims with ``UsdPhysics.CollisionAPI``; spawn and
goal regions are ``Xform`` prims carrying ``warpswarm:`` attributes in their local frame; scene figures sit on the
default prim. Loading converts any ``upAxis`` / ``metersPerUnit`` to the warpswarm world (Z-up, meters).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from warpswarm.scenes.geometry import matrix_to_quat, quat_to_matrix, yaw_quat
from warpswarm.scenes.schema import (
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
)

SCHEMA_VERSION = 1
NS = "warpswarm:"
ROOT = "World"
OBSTACLES, SPAWNS, GOALS = "Obstacles", "Spawns", "Goals"
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # stage (x, y, z) -> (x, -z, y)


def _pxr():
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt

    return Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt


def _stage_to_world(up_axis: str) -> np.ndarray:
    if up_axis == "Z":
        return np.eye(3)
    if up_axis == "Y":
        return _Y_UP_TO_Z_UP
    raise SceneError(f"unsupported upAxis {up_axis!r} (Y or Z)")


# --------------------------------------------------------------------------------------------------------------
# writing


def write_scene(scene: Scene, path: str | Path, *, up_axis: str = "Z", meters_per_unit: float = 1.0) -> None:
    """Write a scene as a USD stage (``.usda`` text for that suffix).

    Args:
        scene: the scene (not validated here; call ``scene.validate()`` first for committed files).
        path: output file.
        up_axis: stage up axis, ``"Z"`` or ``"Y"``.
        meters_per_unit: stage unit [m] (0.01 writes centimeters).
    """
    Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt = _pxr()
    to_stage = _stage_to_world(up_axis).T  # inverse of a rotation
    unit = float(meters_per_unit)
    if not unit > 0:
        raise SceneError(f"meters_per_unit must be > 0, got {meters_per_unit}")
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis == "Z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, unit)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    root_path = Sdf.Path(f"/{ROOT}")
    root = UsdGeom.Xform.Define(stage, root_path).GetPrim()
    stage.SetDefaultPrim(root)
    root.SetDocumentation(scene.description)
    for attr, type_name, value in (
        ("schemaVersion", Sdf.ValueTypeNames.Int, SCHEMA_VERSION),
        ("name", Sdf.ValueTypeNames.String, scene.name),
        ("description", Sdf.ValueTypeNames.String, scene.description),
        ("horizon", Sdf.ValueTypeNames.Double, scene.horizon),
        ("targetSpeed", Sdf.ValueTypeNames.Double, scene.target_speed),
        ("maxRobots", Sdf.ValueTypeNames.Int, scene.max_robots),
        ("defaultRobots", Sdf.ValueTypeNames.Int, scene.default_robots),
        ("evalCounts", Sdf.ValueTypeNames.IntArray, Vt.IntArray(list(scene.eval_counts))),
    ):
        root.CreateAttribute(NS + attr, type_name, custom=True).Set(value)
    physics = UsdPhysics.Scene.Define(stage, root_path.AppendChild("PhysicsScene"))
    physics.CreateGravityDirectionAttr(Gf.Vec3f(*(to_stage @ np.array([0.0, 0.0, -1.0])).tolist()))
    physics.CreateGravityMagnitudeAttr(9.81 / unit)
    for scope in (OBSTACLES, SPAWNS, GOALS):
        UsdGeom.Scope.Define(stage, root_path.AppendChild(scope))

    def parents(prim_path: Sdf.Path) -> Sdf.Path:
        """Defines missing ancestors as Xforms (Define alone would leave them typeless)."""
        for parent in prim_path.GetParentPath().GetPrefixes():
            if not stage.GetPrimAtPath(parent):
                UsdGeom.Xform.Define(stage, parent)
        return prim_path

    def place(prim_path: Sdf.Path, center: np.ndarray, rot: np.ndarray, scale: np.ndarray | None):
        xformable = UsdGeom.Xformable(stage.GetPrimAtPath(prim_path))
        q = matrix_to_quat(to_stage @ rot)
        xformable.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*(to_stage @ center / unit).tolist()))
        xformable.AddOrientOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Quatd(float(q[3]), *q[:3].tolist()))
        if scale is not None:
            xformable.AddScaleOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*(scale / unit).tolist()))

    obstacles_path = root_path.AppendChild(OBSTACLES)
    for obstacle in scene.obstacles:
        prim_path = parents(obstacles_path.AppendPath(Sdf.Path(obstacle.name)))
        if isinstance(obstacle, Box):
            cube = UsdGeom.Cube.Define(stage, prim_path)
            cube.CreateSizeAttr(2.0)
            cube.CreateExtentAttr([Gf.Vec3f(-1.0), Gf.Vec3f(1.0)])
            place(prim_path, np.array(obstacle.center), quat_to_matrix(obstacle.quat), np.array(obstacle.half_extents))
            prim = cube.GetPrim()
        elif isinstance(obstacle, Cylinder):
            cyl = UsdGeom.Cylinder.Define(stage, prim_path)
            r, h = obstacle.radius / unit, 2.0 * obstacle.half_height / unit
            cyl.CreateRadiusAttr(r)
            cyl.CreateHeightAttr(h)
            cyl.CreateAxisAttr(UsdGeom.Tokens.z)
            cyl.CreateExtentAttr([Gf.Vec3f(-r, -r, -0.5 * h), Gf.Vec3f(r, r, 0.5 * h)])
            place(prim_path, np.array(obstacle.center), quat_to_matrix(obstacle.quat), None)
            prim = cyl.GetPrim()
        elif isinstance(obstacle, MeshObstacle):
            mesh = UsdGeom.Mesh.Define(stage, prim_path)
            # points relative to the mesh centroid keep float32 exact to ~1e-7 m far from the origin
            centroid = obstacle.vertices.mean(axis=0)
            local = (obstacle.vertices - centroid) / unit
            points = Vt.Vec3fArray.FromNumpy(local.astype(np.float32))
            mesh.CreatePointsAttr(points)
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * (len(obstacle.indices) // 3)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(obstacle.indices.tolist()))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(points))
            place(prim_path, centroid, np.eye(3), None)
            prim = mesh.GetPrim()
            UsdPhysics.MeshCollisionAPI.Apply(prim).CreateApproximationAttr(UsdPhysics.Tokens.none)
        else:
            raise SceneError(f"unknown obstacle type {type(obstacle).__name__}")
        UsdPhysics.CollisionAPI.Apply(prim)

    def region(prim_path: Sdf.Path, role: str, area) -> object:
        prim = UsdGeom.Xform.Define(stage, parents(prim_path)).GetPrim()
        UsdGeom.Imageable(prim).CreatePurposeAttr(UsdGeom.Tokens.guide)
        prim.CreateAttribute(NS + "region", Sdf.ValueTypeNames.Token, custom=True).Set(role)
        if isinstance(area, Rectangle):
            center, yaw = area.center, area.yaw
            prim.CreateAttribute(NS + "kind", Sdf.ValueTypeNames.Token, custom=True).Set("rectangle")
            prim.CreateAttribute(NS + "halfSize", Sdf.ValueTypeNames.Double2, custom=True).Set(
                Gf.Vec2d(area.half_size[0] / unit, area.half_size[1] / unit))
        elif isinstance(area, Annulus):
            center, yaw = area.center, 0.0
            prim.CreateAttribute(NS + "kind", Sdf.ValueTypeNames.Token, custom=True).Set("annulus")
            prim.CreateAttribute(NS + "outerRadius", Sdf.ValueTypeNames.Double, custom=True).Set(
                area.outer_radius / unit)
            prim.CreateAttribute(NS + "innerRadius", Sdf.ValueTypeNames.Double, custom=True).Set(
                area.inner_radius / unit)
        else:
            center, yaw = (0.0, 0.0), 0.0
            prim.CreateAttribute(NS + "kind", Sdf.ValueTypeNames.Token, custom=True).Set("points")
            prim.CreateAttribute(NS + "points", Sdf.ValueTypeNames.Double2Array, custom=True).Set(
                Vt.Vec2dArray([Gf.Vec2d(x / unit, y / unit) for x, y in area.points]))
            prim.CreateAttribute(NS + "pointRadius", Sdf.ValueTypeNames.Double, custom=True).Set(area.radius / unit)
        # the region's 2-D frame follows the stage's up axis: yaw about the stage up axis, plane = local ground plane
        place(prim_path, np.array([center[0], center[1], 0.0]), quat_to_matrix(yaw_quat(yaw)) @ to_stage.T, None)
        return prim

    goals_path = root_path.AppendChild(GOALS)
    for goal in scene.goals:
        prim = region(goals_path.AppendPath(Sdf.Path(goal.name)), "goal", goal.area)
        prim.CreateAttribute(NS + "goalPoint", Sdf.ValueTypeNames.Token, custom=True).Set(goal.goal_point)
    spawns_path = root_path.AppendChild(SPAWNS)
    for spawn in scene.spawns:
        prim = region(spawns_path.AppendPath(Sdf.Path(spawn.name)), "spawn", spawn.area)
        prim.CreateRelationship(NS + "goal", custom=True).SetTargets([goals_path.AppendPath(Sdf.Path(spawn.goal))])
        for attr, type_name, value in (
            ("share", Sdf.ValueTypeNames.Double, spawn.share),
            ("heading", Sdf.ValueTypeNames.Token, spawn.heading),
            ("headingYaw", Sdf.ValueTypeNames.Double, spawn.heading_yaw),
            ("target", Sdf.ValueTypeNames.Token, spawn.target),
            ("targetYaw", Sdf.ValueTypeNames.Double, spawn.target_yaw),
            ("pick", Sdf.ValueTypeNames.Token, spawn.pick),
        ):
            prim.CreateAttribute(NS + attr, type_name, custom=True).Set(value)
        if spawn.count is not None:
            prim.CreateAttribute(NS + "count", Sdf.ValueTypeNames.Int, custom=True).Set(spawn.count)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not stage.GetRootLayer().Export(str(path)):
        raise SceneError(f"could not write {path}")


# --------------------------------------------------------------------------------------------------------------
# loading


def _frame(xform_cache, prim, to_world: np.ndarray, unit: float, region: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Local-to-world (A [3, 3], t [3]) of a prim in the warpswarm world (Z-up, meters), column convention.

    For a region, the local frame is read in the stage's up-axis convention too (its 2-D coordinates (u, v) are
    the local point ``to_world^T (u, v, 0)``: the local XZ plane of a Y-up stage), so that an unrotated region
    lies flat in any stage.
    """
    m = np.array(xform_cache.GetLocalToWorldTransform(prim))
    a = unit * to_world @ m[:3, :3].T
    if region:
        a = a @ to_world.T
    return a, unit * to_world @ m[3, :3]


def _rotation_scale(a: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    scale = np.linalg.norm(a, axis=0)
    if scale.min() <= 0:
        raise SceneError(f"{what}: degenerate (zero) scale")
    rot = a / scale
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6):
        raise SceneError(f"{what}: sheared transforms are not supported")
    if np.linalg.det(rot) < 0:
        raise SceneError(f"{what}: mirrored (negative-scale) transforms are not supported")
    return rot, scale


def _get(prim, name: str, default=None, required: bool = False):
    attr = prim.GetAttribute(NS + name)
    if attr and attr.HasAuthoredValue():
        return attr.Get()
    if required:
        raise SceneError(f"prim {prim.GetPath()} lacks attribute {NS}{name}")
    return default


def _relative(path, scope) -> str:
    """Name of a prim: its path relative to its scope (``Obstacles``, ...), else relative to the root prim."""
    return str(path.MakeRelativePath(scope if path.HasPrefix(scope) else scope.GetParentPath()))


def _area(prim, a: np.ndarray, t: np.ndarray, unit: float):
    what = f"region prim {prim.GetPath()}"
    rot, scale = _rotation_scale(a, what)
    if not np.allclose(rot[:, 2], [0.0, 0.0, 1.0], atol=1e-6):
        raise SceneError(f"{what}: its local +Z must point up (regions lie in the ground plane)")
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    kind = _get(prim, "kind", required=True)
    isotropic = abs(scale[0] - scale[1]) <= 1e-9 * max(scale[0], scale[1])
    if kind == "rectangle":
        half = np.array(_get(prim, "halfSize", required=True), dtype=np.float64) * scale[:2]
        return Rectangle(center=(t[0], t[1]), half_size=tuple(half), yaw=yaw)
    if kind in ("annulus", "disc"):
        if not isotropic:
            raise SceneError(f"{what}: an annulus needs equal x and y scale")
        outer = float(_get(prim, "outerRadius", required=True)) * scale[0]
        inner = float(_get(prim, "innerRadius", 0.0)) * scale[0]
        return Annulus(center=(t[0], t[1]), outer_radius=outer, inner_radius=inner)
    if kind == "points":
        if not isotropic:
            raise SceneError(f"{what}: a point set needs equal x and y scale")
        local = np.array(_get(prim, "points", required=True), dtype=np.float64).reshape(-1, 2)
        world = np.concatenate([local, np.zeros((len(local), 1))], axis=1) @ a.T + t
        radius = float(_get(prim, "pointRadius", 0.5 / unit)) * scale[0]
        return PointSet(points=tuple(map(tuple, world[:, :2])), radius=radius)
    raise SceneError(f"{what}: unknown {NS}kind {kind!r} (rectangle, annulus, points)")


def load_scene(path: str | Path, n_robots: int | None = None) -> Scene:
    """Load and validate a scene from a USD file.

    Args:
        path: ``.usda`` / ``.usd`` / ``.usdc`` file.
        n_robots: also check that this many robots can be spawned.

    Returns:
        The scene in the warpswarm world frame (Z-up, meters).

    Raises:
        SceneError: a malformed file or a scene that fails validation; the message names the file and prims.
    """
    _, Sdf, Usd, UsdGeom, UsdPhysics, _ = _pxr()
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: no such scene file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # pxr raises Tf.ErrorException
        raise SceneError(f"{path}: not a USD stage ({exc})") from None
    try:
        scene, labels = _read(stage, path, Sdf, Usd, UsdGeom, UsdPhysics)
        scene.validate(n_robots, labels=labels)
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None
    return scene


def _read(stage, path: Path, Sdf, Usd, UsdGeom, UsdPhysics) -> tuple[Scene, dict[str, str]]:
    root = stage.GetDefaultPrim()
    if not root:
        raise SceneError("the stage has no defaultPrim")
    up = str(UsdGeom.GetStageUpAxis(stage))
    to_world = _stage_to_world(up)
    unit = float(UsdGeom.GetStageMetersPerUnit(stage))
    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    root_path = root.GetPath()
    scopes = {k: root_path.AppendChild(k) for k in (OBSTACLES, SPAWNS, GOALS)}
    obstacles, spawn_prims, goal_prims, labels = [], [], [], {}
    for prim in Usd.PrimRange(root, Usd.TraverseInstanceProxies()):
        if prim.HasAPI(UsdPhysics.CollisionAPI):
            if prim.IsA(UsdGeom.Plane):
                continue  # the ground is implicit
            name = _relative(prim.GetPath(), scopes[OBSTACLES])
            obstacles.append(_obstacle(prim, name, cache, to_world, unit, UsdGeom))
            if f"obstacle:{name}" in labels:
                raise SceneError(f"two obstacles resolve to the name {name!r}: {labels[f'obstacle:{name}']} and "
                                 f"prim {prim.GetPath()}")
            labels[f"obstacle:{name}"] = f"prim {prim.GetPath()}"
        role = _get(prim, "region")
        if role == "spawn":
            spawn_prims.append(prim)
        elif role == "goal":
            goal_prims.append(prim)
        elif role is not None:
            raise SceneError(f"prim {prim.GetPath()}: {NS}region must be 'spawn' or 'goal', got {role!r}")
    if not spawn_prims:
        raise SceneError(f"no spawn region (a prim with {NS}region = \"spawn\") under {root_path}")
    if not goal_prims:
        raise SceneError(f"no goal region (a prim with {NS}region = \"goal\") under {root_path}")
    goals, goal_names = [], {}
    for prim in goal_prims:
        name = _relative(prim.GetPath(), scopes[GOALS])
        a, t = _frame(cache, prim, to_world, unit, region=True)
        goal_point = str(_get(prim, "goalPoint", "random"))
        goals.append(GoalRegion(name=name, area=_area(prim, a, t, unit), goal_point=goal_point))
        goal_names[prim.GetPath()] = name
        labels[f"goal:{name}"] = f"prim {prim.GetPath()}"
    spawns = []
    for prim in spawn_prims:
        name = _relative(prim.GetPath(), scopes[SPAWNS])
        rel = prim.GetRelationship(NS + "goal")
        targets = rel.GetTargets() if rel else []
        if len(targets) != 1 or targets[0] not in goal_names:
            raise SceneError(f"spawn region prim {prim.GetPath()}: relationship {NS}goal must target one goal "
                             f"region prim, got {[str(t) for t in targets]}")
        a, t = _frame(cache, prim, to_world, unit, region=True)
        count = _get(prim, "count")
        spawns.append(SpawnRegion(
            name=name, area=_area(prim, a, t, unit), goal=goal_names[targets[0]],
            share=float(_get(prim, "share", 1.0)), count=None if count is None else int(count),
            heading=str(_get(prim, "heading", "goal")), heading_yaw=float(_get(prim, "headingYaw", 0.0)),
            target=str(_get(prim, "target", "goal")), target_yaw=float(_get(prim, "targetYaw", 0.0)),
            pick=str(_get(prim, "pick", "first"))))
        labels[f"spawn:{name}"] = f"prim {prim.GetPath()}"
    for attr in ("maxRobots", "defaultRobots"):
        if _get(root, attr) is None:
            raise SceneError(f"the default prim {root_path} lacks {NS}{attr}")
    scene = Scene(
        name=str(_get(root, "name", path.stem)),
        description=str(_get(root, "description", "")),
        obstacles=tuple(obstacles), spawns=tuple(spawns), goals=tuple(goals),
        horizon=float(_get(root, "horizon", 20.0)), target_speed=float(_get(root, "targetSpeed", 1.0)),
        max_robots=int(_get(root, "maxRobots")), default_robots=int(_get(root, "defaultRobots")),
        eval_counts=tuple(int(c) for c in (_get(root, "evalCounts") or ())),
    )
    return scene, labels


_AXIS_TO_Z = {  # rotation taking the local Z axis to the cylinder's authored axis
    "X": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    "Y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "Z": np.eye(3),
}


def _obstacle(prim, name: str, cache, to_world: np.ndarray, unit: float, UsdGeom):
    what = f"collision prim {prim.GetPath()}"
    a, t = _frame(cache, prim, to_world, unit)
    if prim.IsA(UsdGeom.Cube):
        rot, scale = _rotation_scale(a, what)
        size = float(UsdGeom.Cube(prim).GetSizeAttr().Get())
        return Box(name=name, center=tuple(t), quat=tuple(matrix_to_quat(rot)), half_extents=tuple(0.5 * size * scale))
    if prim.IsA(UsdGeom.Cylinder):
        cyl = UsdGeom.Cylinder(prim)
        axis = _AXIS_TO_Z[str(cyl.GetAxisAttr().Get())]
        rot, scale = _rotation_scale(a @ axis, what)
        if abs(scale[0] - scale[1]) > 1e-9 * max(scale[0], scale[1]):
            raise SceneError(f"{what}: a cylinder needs equal scale across its axis")
        return Cylinder(name=name, center=tuple(t), quat=tuple(matrix_to_quat(rot)),
                        radius=float(cyl.GetRadiusAttr().Get()) * scale[0],
                        half_height=0.5 * float(cyl.GetHeightAttr().Get()) * scale[2])
    if prim.IsA(UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(prim)
        points = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64).reshape(-1, 3)
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
        indices = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
        if len(counts) == 0 or counts.min() < 3 or counts.sum() != len(indices):
            raise SceneError(f"{what}: faceVertexCounts must be >= 3 and sum to the number of indices")
        starts = np.cumsum(counts) - counts
        fan = [np.stack([indices[s] * np.ones(c - 2, dtype=np.int64), indices[s + 1:s + c - 1], indices[s + 2:s + c]],
                        axis=1) for s, c in zip(starts, counts)]
        return MeshObstacle(name=name, vertices=points @ a.T + t, indices=np.concatenate(fan).reshape(-1))
    raise SceneError(f"{what}: unsupported collision prim type {prim.GetTypeName()!r} (Cube, Cylinder, Mesh)")
