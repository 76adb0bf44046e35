<!--
  Franka Emika Panda, written from Franka's published data (FCI documentation, "Robot and
  interface specifications"); the same numbers as vsplan/robot/panda.py, and
  tests/test_robot.py checks that this model's forward kinematics equal the DH table's.

  Kinematics: modified DH (Craig), T_i = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(q_i) TransZ(d_i).
  Since RotZ and TransZ commute, body i sits at pos = (a, -d sin(alpha), d cos(alpha)) with
  quat = RotX(alpha) in its parent, its hinge about its own z axis through its origin:

    joint   a [m]     d [m]   alpha [rad]      range [rad]          max speed [rad/s]
    1       0         0.333   0                -2.8973 .. 2.8973    2.175
    2       0         0       -pi/2            -1.7628 .. 1.7628    2.175
    3       0         0.316   pi/2             -2.8973 .. 2.8973    2.175
    4       0.0825    0       pi/2             -3.0718 .. -0.0698   2.175
    5       -0.0825   0.384   -pi/2            -2.8973 .. 2.8973    2.61
    6       0         0       pi/2             -0.0175 .. 3.7525    2.61
    7       0.088     0       pi/2             -2.8973 .. 2.8973    2.61
    flange  0         0.107   0

  Dynamics: link masses from the identified model of Gaz et al. (IEEE RA-L 2019); inertias from
  the capsule geometry (simple shapes, no meshes); armature 0.1 kg m^2 per joint (the reflected
  rotor inertia, which also keeps the light wrist stable at the 2 ms physics step). Gravity acts
  and every link is gravity-compensated (gravcomp), as Franka's controller does. Torques are
  limited to 87 Nm (joints 1-4) and 12 Nm (5-7). No collisions are simulated.

  Actuators: per joint a position servo (kp) and a velocity servo (kv) on the same joint, so
  that the torque is tau = kp (q_ref - q) + kv (dq_ref - dq): a joint impedance controller
  tracking the reference that the differential IK integrates (sim/rigs/panda.py). Gains as in
  MuJoCo Menagerie's Panda: kp 4500/3500/2000, kv 450/350/200 [Nm/rad, Nm s/rad].
-->
<mujoco model="panda">
  <compiler angle="radian"/>
  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="0"/>
      <geom contype="0" conaffinity="0" group="1" material="panda"/>
    </default>
  </default>
  <asset>
    <material name="panda" rgba="0.92 0.92 0.94 1" emission="0.3" specular="0.2"/>
  </asset>
  <worldbody>
    <body name="link0" childclass="panda">
      <geom name="link0" type="cylinder" size="0.07 0.05" pos="0 0 0.05" mass="2.9"/>
      <body name="link1" pos="0 0 0.333" quat="1 0 0 0" gravcomp="1">
        <joint name="joint1" range="-2.8973 2.8973" actuatorfrcrange="-87 87"/>
        <geom name="link1" type="capsule" fromto="0 0 -0.233 0 0 0" size="0.06" mass="4.970684"/>
        <body name="link2" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0" gravcomp="1">
          <joint name="joint2" range="-1.7628 1.7628" actuatorfrcrange="-87 87"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0 -0.316 0" size="0.06" mass="0.646926"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071067812 0.7071067812 0 0" gravcomp="1">
            <joint name="joint3" range="-2.8973 2.8973" actuatorfrcrange="-87 87"/>
            <geom name="link3" type="capsule" fromto="0 0 0 0.0825 0 0" size="0.06" mass="3.228604"/>
            <body name="link4" pos="0.0825 0 0" quat="0.7071067812 0.7071067812 0 0" gravcomp="1">
              <joint name="joint4" range="-3.0718 -0.0698" actuatorfrcrange="-87 87"/>
              <geom name="link4" type="capsule" fromto="0 0 0 -0.0825 0.384 0" size="0.055" mass="3.587895"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067812 -0.7071067812 0 0" gravcomp="1">
                <joint name="joint5" range="-2.8973 2.8973" actuatorfrcrange="-12 12"/>
                <geom name="link5" type="capsule" fromto="0 0 -0.05 0 0 0.05" size="0.055" mass="1.225946"/>
                <body name="link6" pos="0 0 0" quat="0.7071067812 0.7071067812 0 0" gravcomp="1">
                  <joint name="joint6" range="-0.0175 3.7525" actuatorfrcrange="-12 12"/>
                  <geom name="link6" type="capsule" fromto="0 0 0 0.088 0 0" size="0.05" mass="1.666555"/>
                  <body name="link7" pos="0.088 0 0" quat="0.7071067812 0.7071067812 0 0" gravcomp="1">
                    <joint name="joint7" range="-2.8973 2.8973" actuatorfrcrange="-12 12"/>
                    <geom name="link7" type="capsule" fromto="0 0 0 0 0 0.1" size="0.045" mass="0.735522"/>
                    <body name="flange" pos="0 0 0.107" gravcomp="1">
                      <geom name="flange" type="cylinder" size="0.035 0.005" pos="0 0 -0.005" mass="0.2"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="q1" joint="joint1" kp="4500" ctrlrange="-2.8973 2.8973"/>
    <position name="q2" joint="joint2" kp="4500" ctrlrange="-1.7628 1.7628"/>
    <position name="q3" joint="joint3" kp="3500" ctrlrange="-2.8973 2.8973"/>
    <position name="q4" joint="joint4" kp="3500" ctrlrange="-3.0718 -0.0698"/>
    <position name="q5" joint="joint5" kp="2000" ctrlrange="-2.8973 2.8973"/>
    <position name="q6" joint="joint6" kp="2000" ctrlrange="-0.0175 3.7525"/>
    <position name="q7" joint="joint7" kp="2000" ctrlrange="-2.8973 2.8973"/>
    <velocity name="dq1" joint="joint1" kv="450" ctrlrange="-2.175 2.175"/>
    <velocity name="dq2" joint="joint2" kv="450" ctrlrange="-2.175 2.175"/>
    <velocity name="dq3" joint="joint3" kv="350" ctrlrange="-2.175 2.175"/>
    <velocity name="dq4" joint="joint4" kv="350" ctrlrange="-2.175 2.175"/>
    <velocity name="dq5" joint="joint5" kv="200" ctrlrange="-2.61 2.61"/>
    <velocity name="dq6" joint="joint6" kv="200" ctrlrange="-2.61 2.61"/>
    <velocity name="dq7" joint="joint7" kv="200" ctrlrange="-2.61 2.61"/>
  </actuator>
</mujoco>
