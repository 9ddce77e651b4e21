<!-- A calibration bay for the camera-LiDAR extrinsic (the paper's section 4.1): a dark 10 m x 8 m room
     and a 0.9 m x 0.7 m bright board (mocap body "calib_board", 3 mm thick, no stand, so its edges
     stand free in both sensors) that `tandem calibrate` holds still at each pose of the scenario.
     The drone and the UGV are parked out of the rig's view. World frame: room centre on the floor.
     Open it with: python -m mujoco.viewer --mjcf=scenes/calibration_room.xml -->
<mujoco model="calibration_room">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <headlight ambient="0.30 0.30 0.30" diffuse="0.5 0.5 0.5"/>
  </visual>

  <include file="models/f330.xml"/>
  <include file="models/scout_mini.xml"/>
  <include file="models/sensor_head.xml"/>

  <asset>
    <texture name="calib_sky" type="skybox" builtin="flat" rgb1="0.08 0.08 0.09" rgb2="0.08 0.08 0.09"
             width="32" height="32"/>
    <material name="calib_floor" rgba="0.14 0.14 0.15 1"/>
    <material name="calib_wall" rgba="0.16 0.16 0.18 1"/>
    <material name="calib_board" rgba="0.95 0.95 0.93 1" specular="0.05"/>
  </asset>

  <worldbody>
    <light name="calib_key" directional="true" pos="0 0 5" dir="0.4 0.1 -1" diffuse="0.6 0.6 0.6"
           specular="0.1 0.1 0.1" castshadow="false"/>
    <geom name="floor" type="plane" size="5 4 0.1" material="calib_floor"/>
    <geom name="wall_north" type="box" size="5.1 0.05 1.5" pos="0 4.05 1.5" material="calib_wall"/>
    <geom name="wall_south" type="box" size="5.1 0.05 1.5" pos="0 -4.05 1.5" material="calib_wall"/>
    <geom name="wall_east" type="box" size="0.05 4 1.5" pos="5.05 0 1.5" material="calib_wall"/>
    <geom name="wall_west" type="box" size="0.05 4 1.5" pos="-5.05 0 1.5" material="calib_wall"/>

    <body name="calib_board" mocap="true" pos="2 0 1.2">
      <!-- Board frame: x along its width, y along its height, z its normal. -->
      <geom name="calib_board" type="box" size="0.45 0.35 0.0015" material="calib_board"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
