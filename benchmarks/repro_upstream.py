# SPDX-License-Identifier: Apache-2.0
"""Minimal reproductions of the two upstream scaling problems warpswarm works around or is bounded by.

1. Newton 1.8 ``SolverMuJoCo`` construction: ``_find_body_collision_filter_pairs`` enumerates every body pair of
   the world and ``_convert_to_mjc`` calls ``spec.add_exclude`` per filtered pair, each call rebuilding the
   ``spec.bodies`` list: super-quadratic in robots. warpswarm's ``SwarmSolverMuJoCo`` searches pairs per
   articulation and drops parent-child pairs (MuJoCo filters them itself).
2. MuJoCo-Warp 3.17 ``put_model``: ``np.triu_indices(ngeom)`` over every geom pair plus a Python list
   comprehension over the kept pairs (``io.py``, ``geom_trid_index``): quadratic time and memory in geoms of one
   world, which bounds how many robots one MuJoCo-Warp world can hold.

Usage: ``python benchmarks/repro_upstream.py newton 8 16 24`` or ``... put_model 500 1000 2000``.
"""

import sys
import time

import numpy as np


def newton_build(n: int, fixed: bool, self_collisions: bool = True) -> float:
    import newton
    import warp as wp

    from warpswarm.world import GO2_MJCF, _make_solver_class

    robot = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(robot)
    robot.add_mjcf(str(GO2_MJCF), enable_self_collisions=self_collisions)
    b = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    for i in range(n):
        b.add_builder(robot, xform=wp.transform((i * 1.0, 0.0, 0.4), wp.quat_identity()))
    b.add_ground_plane()
    model = b.finalize(device="cpu")
    cls = _make_solver_class() if fixed else newton.solvers.SolverMuJoCo
    t = time.perf_counter()
    cls(model, use_mujoco_cpu=True)
    return time.perf_counter() - t


def put_model_time(ngeom: int) -> float:
    import mujoco
    import mujoco_warp

    spheres = "".join(f'<body pos="{i * 0.3} 0 1"><freejoint/><geom type="sphere" size="0.1"/></body>'
                      for i in range(ngeom))
    m = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{spheres}</worldbody></mujoco>")
    t = time.perf_counter()
    mujoco_warp.put_model(m)
    return time.perf_counter() - t


if __name__ == "__main__":
    import warp as wp

    wp.config.quiet = True
    what, sizes = sys.argv[1], [int(x) for x in sys.argv[2:]]
    for s in sizes:
        if what == "newton":
            off = newton_build(s, False, False)
            print(f"robots={s:5d}  stock SolverMuJoCo build: self-collisions off {off:8.2f} s, "
                  f"on {newton_build(s, False, True):8.2f} s;  SwarmSolverMuJoCo (on) {newton_build(s, True):8.2f} s",
                  flush=True)
        else:
            print(f"geoms={s:6d}  mujoco_warp.put_model {put_model_time(s):8.2f} s  "
                  f"({s * (s - 1) // 2:,} geom pairs)", flush=True)
    np.set_printoptions()
