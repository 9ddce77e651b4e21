<!-- The sensor head of the paper's Figure 2: an Intel RealSense D435i fixed above a Livox Avia on a
     small bracket, both facing forward. It is a mocap body: the simulator moves it each step, either
     to the Scout-mini's "scout_sensor_mount" site or along a hand-held path (the paper's indoor test).
     Origin = the Avia frame (x forward, y left, z up). The colour optical frame (OpenCV: x right,
     y down, z forward) is placed so that the LiDAR-to-camera extrinsic matches the authors' rig:
     LiDAR x -> camera z, LiDAR origin at (2.9, 3.0, -0.6) cm in the camera frame. -->
<mujoco>
  <asset>
    <material name="head_d435i" rgba="0.55 0.56 0.60 1" specular="0.6" shininess="0.6"/>
    <material name="head_lens" rgba="0.02 0.02 0.03 1" specular="0.9" shininess="0.9"/>
    <material name="head_avia" rgba="0.10 0.10 0.11 1" specular="0.3"/>
    <material name="head_window" rgba="0.05 0.08 0.12 1" specular="0.9" shininess="0.9"/>
    <material name="head_bracket" rgba="0.30 0.30 0.32 1"/>
  </asset>

  <worldbody>
    <body name="sensor_head" mocap="true" pos="0.245 0 0.412">
      <!-- Livox Avia, 91 x 61.2 x 64.8 mm; its window's centre is the LiDAR origin. -->
      <geom name="head_avia" type="box" size="0.0306 0.0455 0.0324" pos="-0.0306 0 -0.012"
            contype="0" conaffinity="0" group="1" material="head_avia"/>
      <geom name="head_avia_window" type="box" size="0.001 0.030 0.020" pos="0.0005 0 0"
            contype="0" conaffinity="0" group="1" material="head_window"/>
      <!-- Bracket holding the camera above the LiDAR. -->
      <geom name="head_bracket" type="box" size="0.012 0.045 0.002" pos="-0.010 0.029 0.0185"
            contype="0" conaffinity="0" group="1" material="head_bracket"/>
      <!-- D435i, 90 x 25 x 25 mm; the colour imager sits 29 mm left of the LiDAR axis here. -->
      <geom name="head_d435i" type="box" size="0.0125 0.045 0.0125" pos="-0.0065 0.014 0.033"
            contype="0" conaffinity="0" group="1" material="head_d435i"/>
      <geom name="head_d435i_lens" type="cylinder" size="0.004 0.0005" pos="0.0062 0.029 0.030" euler="0 90 0"
            contype="0" conaffinity="0" group="1" material="head_lens"/>

      <site name="livox_avia" pos="0 0 0" size="0.005" group="5"/>
      <site name="d435i_color_optical" pos="0.006 0.029 0.030" xyaxes="0 -1 0 0 0 -1" size="0.005" group="5"/>
      <!-- The same view for MuJoCo's viewer (its cameras look along -z with y up). -->
      <camera name="d435i_color" pos="0.006 0.029 0.030" xyaxes="0 -1 0 0 0 1" fovy="43.1"/>
    </body>
  </worldbody>
</mujoco>
