# SPDX-License-Identifier: Apache-2.0
"""Session 45's probe, kept with its records: a benchmark (``fence_crowd`` or ``exit_flow``) in a world where the
robots' legs (thigh, calf and foot geoms) lose one kind of contact. Asks whether legs catching on something hold the
crowd at the exits.

- ``no-leg-leg`` (the default): legs do not touch other robots' legs. They still touch trunks (their own and other
  robots'), obstacles and the ground.
- ``no-leg-obstacle``: legs do not touch the scene's obstacles (fences, posts). They still touch the ground and every
  robot geom. Trunks, heads and hips touch everything in both modes.

``python results/nav/leg_contacts_probe/probe.py [--mode M] fence_crowd --n 96 --seed S --device cpu --json J``
``python results/nav/leg_contacts_probe/probe.py [--mode M] exit_flow --n 48 --seed S [--controller straight] --json J``

MuJoCo's C engine only (the benchmarks' CPU backend): it re-masks ``geom_contype`` / ``geom_conaffinity`` of the
model Newton converted. MuJoCo collides two geoms when ``contype_a & conaffinity_b`` or ``contype_b & conaffinity_a``
is non-zero. ``no-leg-leg``: obstacles and ground (1, 3), robot bodies (5, 3), legs (2, 4): leg-leg 0, leg-body 4,
leg-obstacle 2, body-body 1, body-obstacle 1 (within one robot the legs then no longer touch each other).
``no-leg-obstacle``: ground (1, 3), obstacles (1, 1), bodies (5, 3), legs (2, 6): leg-obstacle 0, leg-ground 2,
leg-leg 2, leg-body 2, body-obstacle 1, body-body 1.
"""

import runpy
import sys
from pathlib import Path

import mujoco

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from warpswarm import world as W  # noqa: E402

LEG_GEOMS = ("_thigh", "_calf", "_foot")  # the Go2 model's geom names: FL_thigh, FL_calf, FL_calflower, FL_foot, ...
MASKS = {  # mode -> (contype, conaffinity) per geom kind
    "no-leg-leg": {"ground": (1, 3), "obstacle": (1, 3), "body": (5, 3), "leg": (2, 4)},
    "no-leg-obstacle": {"ground": (1, 3), "obstacle": (1, 1), "body": (5, 3), "leg": (2, 6)},
}
GROUND_PREFIX = "ground_plane"  # Newton's name for the ground plane's geom
TOOLS = ("fence_crowd", "exit_flow")
MODE = "no-leg-leg"
_init = W.SwarmWorld.__init__


def init_without_leg_contacts(self, *args, **kwargs):
    _init(self, *args, **kwargs)
    if self.backend != "mujoco_cpu":
        raise SystemExit(f"error: the probe re-masks MuJoCo's C model; backend {self.backend!r} has none")
    m = self.solver.mj_model
    masks = MASKS[MODE]
    counts = dict.fromkeys(masks, 0)
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith("go2_"):  # the robots' geoms: go2_warpswarm/worldbody/trunk/.../FL_calf_6
            kind = "leg" if any(s in name.rsplit("/", 1)[-1] for s in LEG_GEOMS) else "body"
        else:
            kind = "ground" if name.startswith(GROUND_PREFIX) else "obstacle"
        m.geom_contype[g], m.geom_conaffinity[g] = masks[kind]
        counts[kind] += 1
    if counts["leg"] != 20 * self.n_robots:  # 4 legs x (thigh, calf, calflower, calflower1, foot)
        raise SystemExit(f"error: expected 20 leg geoms per robot, found {counts['leg']} for {self.n_robots} robots")
    if counts["ground"] != 1:
        raise SystemExit(f"error: expected one ground geom named {GROUND_PREFIX}*, found {counts['ground']}")
    print(f"[leg_contacts_probe] {MODE}: re-masked {counts}", file=sys.stderr)


if __name__ == "__main__":
    argv = sys.argv[1:]
    if len(argv) >= 2 and argv[0] == "--mode":
        MODE, argv = argv[1], argv[2:]
    if MODE not in MASKS or not argv or argv[0] not in TOOLS:
        sys.exit(f"usage: probe.py [--mode {{{','.join(MASKS)}}}] {{{','.join(TOOLS)}}} ARGS...")
    W.SwarmWorld.__init__ = init_without_leg_contacts
    sys.argv = [str(ROOT / "benchmarks" / f"{argv[0]}.py")] + argv[1:]
    runpy.run_path(sys.argv[0], run_name="__main__")
