# SPDX-License-Identifier: Apache-2.0
"""Session 45's probe, kept with its records: a benchmark (``fence_crowd`` or ``exit_flow``) in a world where the
robots' legs (thigh, calf and foot geoms) do not touch other robots' legs. Legs still touch trunks (their own and
other robots'), obstacles and the ground; trunks, heads and hips touch everything as before. Asks whether legs
catching on each other hold the crowd at the exits.

``python results/nav/leg_contacts_probe/probe.py fence_crowd --n 96 --seed S --device cpu --json J``
``python results/nav/leg_contacts_probe/probe.py exit_flow --n 48 --seed S [--controller straight] --json J``

MuJoCo's C engine only (the benchmarks' CPU backend): it re-masks ``geom_contype`` / ``geom_conaffinity`` of the
model Newton converted. MuJoCo collides two geoms when ``contype_a & conaffinity_b`` or ``contype_b & conaffinity_a``
is non-zero; the masks below give obstacles (1, 3), robot bodies (5, 3) and legs (2, 4): leg-leg 0, leg-body 4,
leg-obstacle 2, body-body 1, body-obstacle 1. (Within one robot the legs then no longer touch each other.)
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
OBSTACLE, BODY, LEG = (1, 3), (5, 3), (2, 4)
TOOLS = ("fence_crowd", "exit_flow")
_init = W.SwarmWorld.__init__


def init_without_leg_contacts(self, *args, **kwargs):
    _init(self, *args, **kwargs)
    if self.backend != "mujoco_cpu":
        raise SystemExit(f"error: the probe re-masks MuJoCo's C model; backend {self.backend!r} has none")
    m = self.solver.mj_model
    counts = {"leg": 0, "body": 0, "other": 0}
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith("go2_"):  # the robots' geoms: go2_warpswarm/worldbody/trunk/.../FL_calf_6
            kind = "leg" if any(s in name.rsplit("/", 1)[-1] for s in LEG_GEOMS) else "body"
        else:
            kind = "other"
        m.geom_contype[g], m.geom_conaffinity[g] = {"leg": LEG, "body": BODY, "other": OBSTACLE}[kind]
        counts[kind] += 1
    if counts["leg"] != 20 * self.n_robots:  # 4 legs x (thigh, calf, calflower, calflower1, foot)
        raise SystemExit(f"error: expected 20 leg geoms per robot, found {counts['leg']} for {self.n_robots} robots")
    print(f"[leg_contacts_probe] re-masked {counts}", file=sys.stderr)


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in TOOLS:
        sys.exit(f"usage: probe.py {{{','.join(TOOLS)}}} ARGS...")
    W.SwarmWorld.__init__ = init_without_leg_contacts
    tool = sys.argv[1]
    sys.argv = [str(ROOT / "benchmarks" / f"{tool}.py")] + sys.argv[2:]
    runpy.run_path(sys.argv[0], run_name="__main__")
