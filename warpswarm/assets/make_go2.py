# SPDX-License-Identifier: Apache-2.0
"""Writes ``go2.xml`` (MJCF) from the Unitree Go2 figures (masses, inertias, joint origins, axes, limits,
efforts, collision primitives, camera mount) listed in ``shared/reference/go2/go2_description.urdf``.

The figures are transcribed here once; the MJCF is generated so that the four legs cannot drift apart.
Run ``python warpswarm/assets/make_go2.py`` to regenerate. Joint order everywhere in warpswarm:
FL, FR, RL, RR x (hip, thigh, calf).
"""

import math
from pathlib import Path

LEGS = ("FL", "FR", "RL", "RR")
JOINTS = ("hip", "thigh", "calf")

# URDF figures. Inertia as (ixx, iyy, izz, ixy, ixz, iyz) [kg m^2], positions [m], angles [rad].
TRUNK = dict(mass=6.921, com=(0.021112, 0.0, -0.005366),
             inertia=(0.02448, 0.098077, 0.107, 0.00012166, 0.0014849, -3.12e-05))
TRUNK_BOX = (0.3762, 0.0935, 0.114)
HEAD_UPPER = dict(pos=(0.285, 0.0, 0.01), radius=0.05, length=0.09)
HEAD_LOWER = dict(pos=(0.293, 0.0, -0.06), radius=0.047)  # Head_upper + (0.008, 0, -0.07)
CAMERA_POS = (0.33, 0.0, 0.04)  # front_camera: Head_upper + (0.045, 0, 0.03)
HIP_ORIGIN = {"FL": (0.1934, 0.0465), "FR": (0.1934, -0.0465), "RL": (-0.1934, 0.0465), "RR": (-0.1934, -0.0465)}
HIP_MASS = 0.678
THIGH_MASS = 1.152
CALF_MASS = 0.154
FOOT_MASS = 0.04
FOOT_RADIUS = 0.022
THIGH_LENGTH = 0.213
CALF_LENGTH = 0.213
HIP_OFFSET_Y = 0.0955
LIMITS = {
    "hip": (-1.0472, 1.0472),
    "thigh_front": (-1.5708, 3.4907),
    "thigh_rear": (-0.5236, 4.5379),
    "calf": (-2.7227, -0.83776),
}
EFFORT = {"hip": 23.7, "thigh": 23.7, "calf": 45.43}
VELOCITY = {"hip": 30.1, "thigh": 30.1, "calf": 15.70}
# PD gains: Unitree's RL setup uses kp=20, kd=0.5 (the policy then holds the stance actively); with a zero
# action that sags 2.6 cm in 10 s as the hips splay, so warpswarm uses kp=40, kd=1.0, between the RL gains and
# Unitree's SDK stand-up example (kp=60, kd=5). Rotor armature and joint damping as a Go2 MuJoCo model uses.
KP = 40.0
KD = 1.0
ARMATURE = 0.01
STANCE = {"hip": {"L": 0.1, "R": -0.1}, "thigh": {"F": 0.8, "R": 1.0}, "calf": -1.5}
STANCE_HEIGHT = 0.295  # settled base height at the stance pose under the PD gains below [m]


def _leg_inertials(leg: str):
    """Per-leg inertials; the URDF mirrors signs of y-terms for right legs and x-terms for rear hips."""
    sy = 1.0 if leg[1] == "L" else -1.0
    sx = 1.0 if leg[0] == "F" else -1.0
    hip = dict(com=(-0.0054 * sx, 0.00194 * sy, -0.000105),
               inertia=(0.00048, 0.000884, 0.000596, -3.01e-06 * sy * sx, 1.11e-06 * sx, -1.42e-06 * sy))
    thigh = dict(com=(-0.00374, -0.0223 * sy, -0.0327),
                 inertia=(0.00584, 0.0058, 0.00103, 8.72e-05 * sy, -0.000289, 0.000808 * sy))
    calf = dict(com=(0.00548, -0.000975 * sy, -0.115),
                inertia=(0.00108, 0.0011, 3.29e-05, 3.4e-07 * sy, 1.72e-05, 8.28e-06 * sy))
    return hip, thigh, calf


def _f(*v):
    return " ".join(f"{x:.7g}" for x in v)


def stance_pose() -> list[float]:
    """Stance joint angles in warpswarm joint order [rad]."""
    q = []
    for leg in LEGS:
        q += [STANCE["hip"][leg[1]], STANCE["thigh"][leg[0]], STANCE["calf"]]
    return q


def build_mjcf() -> str:
    bx, by, bz = (s / 2 for s in TRUNK_BOX)
    out = [
        '<mujoco model="go2_warpswarm">',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.004166667" integrator="implicitfast" cone="elliptic" impratio="10"/>',
        "  <default>",
        f'    <joint damping="0.1" armature="{ARMATURE}"/>',
        '    <geom friction="0.8 0.02 0.01" condim="3" solref="0.01 1"/>',
        "  </default>",
        "  <worldbody>",
        f'    <body name="trunk" pos="0 0 {STANCE_HEIGHT + 0.04}">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="{_f(*TRUNK["com"])}" mass="{TRUNK["mass"]}" fullinertia="{_f(*TRUNK["inertia"])}"/>',
        f'      <geom name="trunk" type="box" size="{_f(bx, by, bz)}"/>',
        f'      <geom name="head_upper" type="cylinder" size="{_f(HEAD_UPPER["radius"], HEAD_UPPER["length"] / 2)}" '
        f'pos="{_f(*HEAD_UPPER["pos"])}"/>',
        f'      <geom name="head_lower" type="sphere" size="{HEAD_LOWER["radius"]}" pos="{_f(*HEAD_LOWER["pos"])}"/>',
        f'      <site name="front_camera" pos="{_f(*CAMERA_POS)}"/>',
        f'      <camera name="front_camera" pos="{_f(*CAMERA_POS)}" xyaxes="0 -1 0 0 0 1" fovy="58"/>',
    ]
    for leg in LEGS:
        front = leg[0] == "F"
        sy = 1.0 if leg[1] == "L" else -1.0
        hip_i, thigh_i, calf_i = _leg_inertials(leg)
        hx, hy = HIP_ORIGIN[leg]
        thigh_range = LIMITS["thigh_front"] if front else LIMITS["thigh_rear"]
        # FL's calf collision cylinder is slightly thinner and more tilted than the other three in the URDF.
        calf_r, calf_x, calf_tilt = (0.012, 0.008, -0.21) if leg == "FL" else (0.013, 0.01, -0.2)
        # calflower (0.020, 0, -0.148) rot_y 0.05; calflower1 = calflower * ((-0.01, 0, -0.04), rot_y 0.48)
        c, s = math.cos(0.05), math.sin(0.05)
        cl1 = (0.020 + (-0.01) * c + (-0.04) * s, 0.0, -0.148 - (-0.01) * s + (-0.04) * c)
        out += [
            f'      <body name="{leg}_hip" pos="{_f(hx, hy, 0)}">',
            f'        <inertial pos="{_f(*hip_i["com"])}" mass="{HIP_MASS}" fullinertia="{_f(*hip_i["inertia"])}"/>',
            f'        <joint name="{leg}_hip_joint" type="hinge" axis="1 0 0" range="{_f(*LIMITS["hip"])}" '
            f'actuatorfrcrange="{_f(-EFFORT["hip"], EFFORT["hip"])}"/>',
            f'        <geom name="{leg}_hip" type="cylinder" size="0.046 0.02" pos="{_f(0, 0.08 * sy, 0)}" '
            f'euler="1.5707963 0 0"/>',
            f'        <body name="{leg}_thigh" pos="{_f(0, HIP_OFFSET_Y * sy, 0)}">',
            f'          <inertial pos="{_f(*thigh_i["com"])}" mass="{THIGH_MASS}" '
            f'fullinertia="{_f(*thigh_i["inertia"])}"/>',
            f'          <joint name="{leg}_thigh_joint" type="hinge" axis="0 1 0" range="{_f(*thigh_range)}" '
            f'actuatorfrcrange="{_f(-EFFORT["thigh"], EFFORT["thigh"])}"/>',
            f'          <geom name="{leg}_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" '
            f'euler="0 1.5707963 0"/>',
            f'          <body name="{leg}_calf" pos="0 0 {-THIGH_LENGTH}">',
            f'            <inertial pos="{_f(*calf_i["com"])}" mass="{CALF_MASS}" '
            f'fullinertia="{_f(*calf_i["inertia"])}"/>',
            f'            <joint name="{leg}_calf_joint" type="hinge" axis="0 1 0" range="{_f(*LIMITS["calf"])}" '
            f'actuatorfrcrange="{_f(-EFFORT["calf"], EFFORT["calf"])}"/>',
            f'            <geom name="{leg}_calf" type="cylinder" size="{_f(calf_r, 0.06)}" '
            f'pos="{_f(calf_x, 0, -0.06)}" '
            f'euler="{_f(0, calf_tilt, 0)}"/>',
            f'            <geom name="{leg}_calflower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" '
            f'euler="0 0.05 0"/>',
            f'            <geom name="{leg}_calflower1" type="cylinder" size="0.0155 0.015" pos="{_f(*cl1)}" '
            f'euler="0 0.53 0"/>',
            f'            <body name="{leg}_foot" pos="0 0 {-CALF_LENGTH}">',
            f'              <inertial pos="0 0 0" mass="{FOOT_MASS}" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>',
            f'              <geom name="{leg}_foot" type="sphere" size="{FOOT_RADIUS}" pos="-0.002 0 0" '
            'friction="1.0 0.02 0.01"/>',
            "            </body>",
            "          </body>",
            "        </body>",
            "      </body>",
        ]
    out += ["    </body>", "  </worldbody>", "  <actuator>"]
    for leg in LEGS:
        for j in JOINTS:
            out.append(f'    <position name="{leg}_{j}" joint="{leg}_{j}_joint" kp="{KP}" kv="{KD}" '
                       f'forcerange="{_f(-EFFORT[j], EFFORT[j])}"/>')
    out += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(out)


if __name__ == "__main__":
    path = Path(__file__).with_name("go2.xml")
    path.write_text(build_mjcf())
    print(f"wrote {path}")
