<mujoco model="go2_warpswarm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004166667" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <default>
    <joint damping="0.1" armature="0.01"/>
    <geom friction="0.8 0.02 0.01" condim="3" solref="0.01 1"/>
  </default>
  <worldbody>
    <body name="trunk" pos="0 0 0.33499999999999996">
      <freejoint name="root"/>
      <inertial pos="0.021112 0 -0.005366" mass="6.921" fullinertia="0.02448 0.098077 0.107 0.00012166 0.0014849 -3.12e-05"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057"/>
      <geom name="head_upper" type="cylinder" size="0.05 0.045" pos="0.285 0 0.01"/>
      <geom name="head_lower" type="sphere" size="0.047" pos="0.293 0 -0.06"/>
      <site name="front_camera" pos="0.33 0 0.04"/>
      <camera name="front_camera" pos="0.33 0 0.04" xyaxes="0 -1 0 0 0 1" fovy="58"/>
      <body name="FL_hip" pos="0.1934 0.0465 0">
        <inertial pos="-0.0054 0.00194 -0.000105" mass="0.678" fullinertia="0.00048 0.000884 0.000596 -3.01e-06 1.11e-06 -1.42e-06"/>
        <joint name="FL_hip_joint" type="hinge" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="FL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" euler="1.5707963 0 0"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" fullinertia="0.00584 0.0058 0.00103 8.72e-05 -0.000289 0.000808"/>
          <joint name="FL_thigh_joint" type="hinge" axis="0 1 0" range="-1.5708 3.4907" actuatorfrcrange="-23.7 23.7"/>
          <geom name="FL_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5707963 0"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00548 -0.000975 -0.115" mass="0.154" fullinertia="0.00108 0.0011 3.29e-05 3.4e-07 1.72e-05 8.28e-06"/>
            <joint name="FL_calf_joint" type="hinge" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="FL_calf" type="cylinder" size="0.012 0.06" pos="0.008 0 -0.06" euler="0 -0.21 0"/>
            <geom name="FL_calflower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="FL_calflower1" type="cylinder" size="0.0155 0.015" pos="0.008013331 0 -0.1874502" euler="0 0.53 0"/>
            <body name="FL_foot" pos="0 0 -0.213">
              <inertial pos="0 0 0" mass="0.04" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="FL_foot" type="sphere" size="0.022" pos="-0.002 0 0" friction="1.0 0.02 0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <inertial pos="-0.0054 -0.00194 -0.000105" mass="0.678" fullinertia="0.00048 0.000884 0.000596 3.01e-06 1.11e-06 1.42e-06"/>
        <joint name="FR_hip_joint" type="hinge" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="FR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" euler="1.5707963 0 0"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" fullinertia="0.00584 0.0058 0.00103 -8.72e-05 -0.000289 -0.000808"/>
          <joint name="FR_thigh_joint" type="hinge" axis="0 1 0" range="-1.5708 3.4907" actuatorfrcrange="-23.7 23.7"/>
          <geom name="FR_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5707963 0"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00548 0.000975 -0.115" mass="0.154" fullinertia="0.00108 0.0011 3.29e-05 -3.4e-07 1.72e-05 -8.28e-06"/>
            <joint name="FR_calf_joint" type="hinge" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="FR_calf" type="cylinder" size="0.013 0.06" pos="0.01 0 -0.06" euler="0 -0.2 0"/>
            <geom name="FR_calflower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="FR_calflower1" type="cylinder" size="0.0155 0.015" pos="0.008013331 0 -0.1874502" euler="0 0.53 0"/>
            <body name="FR_foot" pos="0 0 -0.213">
              <inertial pos="0 0 0" mass="0.04" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="FR_foot" type="sphere" size="0.022" pos="-0.002 0 0" friction="1.0 0.02 0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <inertial pos="0.0054 0.00194 -0.000105" mass="0.678" fullinertia="0.00048 0.000884 0.000596 3.01e-06 -1.11e-06 -1.42e-06"/>
        <joint name="RL_hip_joint" type="hinge" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="RL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" euler="1.5707963 0 0"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" fullinertia="0.00584 0.0058 0.00103 8.72e-05 -0.000289 0.000808"/>
          <joint name="RL_thigh_joint" type="hinge" axis="0 1 0" range="-0.5236 4.5379" actuatorfrcrange="-23.7 23.7"/>
          <geom name="RL_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5707963 0"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00548 -0.000975 -0.115" mass="0.154" fullinertia="0.00108 0.0011 3.29e-05 3.4e-07 1.72e-05 8.28e-06"/>
            <joint name="RL_calf_joint" type="hinge" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="RL_calf" type="cylinder" size="0.013 0.06" pos="0.01 0 -0.06" euler="0 -0.2 0"/>
            <geom name="RL_calflower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="RL_calflower1" type="cylinder" size="0.0155 0.015" pos="0.008013331 0 -0.1874502" euler="0 0.53 0"/>
            <body name="RL_foot" pos="0 0 -0.213">
              <inertial pos="0 0 0" mass="0.04" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="RL_foot" type="sphere" size="0.022" pos="-0.002 0 0" friction="1.0 0.02 0.01"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <inertial pos="0.0054 -0.00194 -0.000105" mass="0.678" fullinertia="0.00048 0.000884 0.000596 -3.01e-06 -1.11e-06 1.42e-06"/>
        <joint name="RR_hip_joint" type="hinge" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="RR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" euler="1.5707963 0 0"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" fullinertia="0.00584 0.0058 0.00103 -8.72e-05 -0.000289 -0.000808"/>
          <joint name="RR_thigh_joint" type="hinge" axis="0 1 0" range="-0.5236 4.5379" actuatorfrcrange="-23.7 23.7"/>
          <geom name="RR_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5707963 0"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00548 0.000975 -0.115" mass="0.154" fullinertia="0.00108 0.0011 3.29e-05 -3.4e-07 1.72e-05 -8.28e-06"/>
            <joint name="RR_calf_joint" type="hinge" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="RR_calf" type="cylinder" size="0.013 0.06" pos="0.01 0 -0.06" euler="0 -0.2 0"/>
            <geom name="RR_calflower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="RR_calflower1" type="cylinder" size="0.0155 0.015" pos="0.008013331 0 -0.1874502" euler="0 0.53 0"/>
            <body name="RR_foot" pos="0 0 -0.213">
              <inertial pos="0 0 0" mass="0.04" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="RR_foot" type="sphere" size="0.022" pos="-0.002 0 0" friction="1.0 0.02 0.01"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="FL_hip" joint="FL_hip_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="FL_thigh" joint="FL_thigh_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="FL_calf" joint="FL_calf_joint" kp="40.0" kv="1.0" forcerange="-45.43 45.43"/>
    <position name="FR_hip" joint="FR_hip_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="FR_thigh" joint="FR_thigh_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="FR_calf" joint="FR_calf_joint" kp="40.0" kv="1.0" forcerange="-45.43 45.43"/>
    <position name="RL_hip" joint="RL_hip_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="RL_thigh" joint="RL_thigh_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="RL_calf" joint="RL_calf_joint" kp="40.0" kv="1.0" forcerange="-45.43 45.43"/>
    <position name="RR_hip" joint="RR_hip_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="RR_thigh" joint="RR_thigh_joint" kp="40.0" kv="1.0" forcerange="-23.7 23.7"/>
    <position name="RR_calf" joint="RR_calf_joint" kp="40.0" kv="1.0" forcerange="-45.43 45.43"/>
  </actuator>
</mujoco>
