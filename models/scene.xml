<!--
  The vsplan scene template. sim/scene.py fills it in from a scenario: the eye camera's
  intrinsics and image size, the target's pose and one marker sphere per target point (each of its
  own colour, so that the detector knows which point it sees), the backdrop's pose and the
  outside camera. Lengths in m.

  - camera_rig: a mocap body carrying the eye camera. Its frame is MuJoCo's camera frame
    (x right, y up, looking along -z); the episode moves it by the commanded twist.
  - The model has no degrees of freedom (nq = nv = 0): the rig is kinematic, a mocap body set
    to the integrated pose each control period. mj_step integrates nothing and applies no
    gravity (there is nothing to act on); it advances data.time, the episode's one clock, by
    the timestep (= the control period) and updates the camera's pose.
  - The rig's own geometry is in geom group 3, which the eye does not render. The backdrop is
    scenery, in group 2: the eye renders it only for images people look at (videos), since
    the detector ignores unsaturated pixels and a grey board filling the image doubled the
    software renderer's time per frame.
  - Markers are emissive and lit only by one soft directional light without shadows (the
    headlight is off). Lighting scales a marker's colour by at most 1.3 here, and the builder
    gives markers colours of at most 0.7 (sim/scene.py), so no channel saturates: every pixel of
    a marker has exactly its hue, which the detector knows (shading changes only brightness).
  - An AprilTag target (sim/scene.py) replaces the spheres by a thin plate whose front face
    carries the tag's texture, emissive as the markers and grey (at most 190 of 255), so that
    the same light never saturates its white either.
-->
<mujoco model="vsplan">
  <compiler angle="radian"/>
  <option timestep="0.01"/>
  <visual>
    <global offwidth="512" offheight="512"/>
    <quality offsamples="0" shadowsize="0"/>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.001" zfar="100"/>
    <rgba haze="0 0 0 0"/>
  </visual>
  <asset>
    <material name="backdrop" rgba="0.62 0.62 0.62 1" emission="0.5" specular="0" shininess="0"/>
    <material name="rig" rgba="0.3 0.3 0.36 1" emission="0.5" specular="0"/>
    <material name="lens" rgba="0.05 0.05 0.05 1" emission="0.5" specular="0"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 10" dir="0.3 0.2 -1" castshadow="false" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
    <body name="camera_rig" mocap="true">
      <camera name="eye" pos="0 0 0"/>
      <geom name="rig_body" type="box" size="0.04 0.03 0.03" pos="0 0 0.05" material="rig" group="3" contype="0" conaffinity="0"/>
      <geom name="rig_lens" type="cylinder" size="0.018 0.012" pos="0 0 0.008" material="lens" group="3" contype="0" conaffinity="0"/>
    </body>
    <body name="target"/>
    <geom name="backdrop" type="box" size="1 1 0.005" material="backdrop" group="2" contype="0" conaffinity="0"/>
    <camera name="outside" pos="0 0 0" fovy="50"/>
  </worldbody>
</mujoco>
