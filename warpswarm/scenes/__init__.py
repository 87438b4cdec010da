# SPDX-License-Identifier: Apache-2.0
"""Scene schema, USD authoring/loading and validation.

A scene is static collision geometry on flat ground plus spawn regions, each pointing at a goal region
(schema: ``scenes/README.md``). ``load_scene(find_scene("maze"))`` gives a validated :class:`Scene`;
``scene.sample_episode(n, rng)`` spawns robots; ``scene.static_primitives()`` gives arrays for kernels.
``pxr`` is imported only by :mod:`warpswarm.scenes.usd` and only when a stage is read or written.
"""

from __future__ import annotations

import os
from pathlib import Path

from warpswarm.scenes.schema import (
    GOAL_INSET,
    SPAWN_CLEARANCE,
    SPAWN_SPACING,
    Annulus,
    Area,
    Box,
    Cylinder,
    Episode,
    GoalRegion,
    MeshObstacle,
    Obstacle,
    PointSet,
    Rectangle,
    Scene,
    SceneError,
    SpawnRegion,
    StaticPrimitives,
)
from warpswarm.scenes.usd import load_scene, write_scene

SCENE_SUFFIXES = (".usda", ".usd", ".usdc")

__all__ = [
    "GOAL_INSET",
    "SPAWN_CLEARANCE",
    "SPAWN_SPACING",
    "Annulus",
    "Area",
    "Box",
    "Cylinder",
    "Episode",
    "GoalRegion",
    "MeshObstacle",
    "Obstacle",
    "PointSet",
    "Rectangle",
    "Scene",
    "SceneError",
    "SpawnRegion",
    "StaticPrimitives",
    "find_scene",
    "load_scene",
    "scene_names",
    "scenes_dir",
    "write_scene",
]


def scenes_dir() -> Path:
    """Folder of the committed scenes.

    Looked up in order: ``$WARPSWARM_SCENES_DIR``; the repository's ``scenes/`` folder (source checkout or
    editable install); ``warpswarm/scenes/data/`` inside an installed package.

    Raises:
        SceneError: none of them exists.
    """
    override = os.environ.get("WARPSWARM_SCENES_DIR")
    candidates = [Path(override)] if override else []
    here = Path(__file__).resolve().parent
    candidates += [here.parents[1] / "scenes", here / "data"]
    for candidate in candidates:
        if candidate.is_dir() and any(candidate.glob("*.usda")):
            return candidate
    raise SceneError(f"no scenes folder found (looked in {', '.join(str(c) for c in candidates)})")


def scene_names() -> list[str]:
    """Names (file stems) of the committed scenes, sorted."""
    return sorted(p.stem for p in scenes_dir().iterdir() if p.suffix in SCENE_SUFFIXES)


def find_scene(name_or_path: str | os.PathLike) -> Path:
    """Resolve a committed scene name (``"maze"``, ``"gap_0.7"``) or a file path to a scene file.

    Raises:
        SceneError: neither an existing file nor a known name; the message lists the known names.
    """
    candidate = Path(name_or_path)
    if candidate.is_file():
        return candidate
    folder = scenes_dir()
    for suffix in ("", *SCENE_SUFFIXES):
        path = folder / f"{name_or_path}{suffix}"
        if path.is_file() and path.suffix in SCENE_SUFFIXES:
            return path
    raise SceneError(f"unknown scene {str(name_or_path)!r}; known scenes: {', '.join(scene_names())}")

