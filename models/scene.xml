<!--
  The vsplan scene template. sim/scene.py fills it in from a scenario: the eye camera's
  intrinsics and image size, the target's pose and one marker sphere per target point (each of its
  own colour, so that the detector knows which point it sees), the backdrop's pose and the
  outside camera. Lengths in m.

  - camera_rig: a mocap body carrying the eye camera. Its frame is MuJoCo's camera frame
    (x right, y up, looking along -z); the episode moves it by the commanded twist.
  - The rig's own geometry is in geom group 3, which the eye does not render.
  - There is no light: every material is emissive, so each renders as a flat colour (MuJoCo 4.0
    scales it by emission + 0.3), and every marker as a uniformly coloured disc of the hue the
    detector knows. Emission 0.5 keeps every channel below 1, so hues are exact.
-->
<mujoco model="vsplan">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" integrator="Euler"/>
  <visual>
    <global offwidth="512" offheight="512"/>
    <quality offsamples="0" shadowsize="0"/>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.001" zfar="100"/>
    <rgba haze="0 0 0 0"/>
  </visual>
  <asset>
    <material name="backdrop" rgba="0.75 0.75 0.75 1" emission="0.5" specular="0" shininess="0"/>
    <material name="rig" rgba="0.3 0.3 0.36 1" emission="0.5" specular="0"/>
    <material name="lens" rgba="0.05 0.05 0.05 1" emission="0.5" specular="0"/>
  </asset>
  <worldbody>
    <body name="camera_rig" mocap="true">
      <camera name="eye" pos="0 0 0"/>
      <geom name="rig_body" type="box" size="0.04 0.03 0.03" pos="0 0 0.05" material="rig" group="3" contype="0" conaffinity="0"/>
      <geom name="rig_lens" type="cylinder" size="0.018 0.012" pos="0 0 0.008" material="lens" group="3" contype="0" conaffinity="0"/>
    </body>
    <body name="target"/>
    <geom name="backdrop" type="box" size="1 1 0.005" material="backdrop" contype="0" conaffinity="0"/>
    <camera name="outside" pos="0 0 0" fovy="50"/>
  </worldbody>
</mujoco>
