<!-- The paper's indoor test room: a 7 m x 7 m motion-capture (VICON) room with 2.5 m walls, a
     textured floor (1 m grid, as in the paper's Figures 12-13), furniture-sized boxes along the
     walls and the VICON cameras on their tripods/wall mounts. World frame: origin at the room
     centre on the floor, z up. Open it with: python -m mujoco.viewer --mjcf=scenes/indoor_vicon.xml -->
<mujoco model="indoor_vicon">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <quality shadowsize="2048"/>
  </visual>

  <include file="models/f330.xml"/>
  <include file="models/scout_mini.xml"/>
  <include file="models/sensor_head.xml"/>

  <asset>
    <texture name="indoor_sky" type="skybox" builtin="gradient" rgb1="0.85 0.87 0.90" rgb2="0.55 0.57 0.60"
             width="256" height="256"/>
    <texture name="indoor_floor" type="2d" builtin="checker" rgb1="0.42 0.43 0.45" rgb2="0.36 0.37 0.39"
             mark="edge" markrgb="0.85 0.85 0.85" width="512" height="512"/>
    <material name="indoor_floor" texture="indoor_floor" texrepeat="7 7" reflectance="0.05"/>
    <material name="indoor_wall" rgba="0.86 0.85 0.80 1"/>
    <material name="indoor_wood" rgba="0.55 0.38 0.22 1" specular="0.2"/>
    <material name="indoor_cabinet" rgba="0.30 0.33 0.40 1" specular="0.3"/>
    <material name="indoor_box" rgba="0.72 0.58 0.38 1"/>
    <material name="indoor_black" rgba="0.08 0.08 0.08 1"/>
    <material name="indoor_mat" rgba="0.15 0.35 0.55 1"/>
  </asset>

  <worldbody>
    <light name="indoor_sun" directional="true" pos="0 0 5" dir="0.3 0.2 -1" diffuse="0.7 0.7 0.7"
           specular="0.2 0.2 0.2" castshadow="false"/>
    <light name="indoor_fill" directional="true" pos="0 0 5" dir="-0.3 -0.4 -1" diffuse="0.3 0.3 0.3"
           specular="0 0 0" castshadow="false"/>
    <!-- 7 m x 7 m: the plane's half size is 3.5 m; texrepeat 7 gives a 1 m grid. -->
    <geom name="floor" type="plane" size="3.5 3.5 0.1" material="indoor_floor"/>
    <geom name="wall_north" type="box" size="3.6 0.05 1.25" pos="0 3.55 1.25" material="indoor_wall"/>
    <geom name="wall_south" type="box" size="3.6 0.05 1.25" pos="0 -3.55 1.25" material="indoor_wall"/>
    <geom name="wall_east" type="box" size="0.05 3.5 1.25" pos="3.55 0 1.25" material="indoor_wall"/>
    <geom name="wall_west" type="box" size="0.05 3.5 1.25" pos="-3.55 0 1.25" material="indoor_wall"/>

    <!-- Furniture along the walls. -->
    <geom name="table_top" type="box" size="0.8 0.4 0.02" pos="-2.5 3.0 0.74" material="indoor_wood"/>
    <geom name="table_leg_1" type="cylinder" size="0.025 0.36" pos="-3.2 3.3 0.36" material="indoor_black"/>
    <geom name="table_leg_2" type="cylinder" size="0.025 0.36" pos="-1.8 3.3 0.36" material="indoor_black"/>
    <geom name="table_leg_3" type="cylinder" size="0.025 0.36" pos="-3.2 2.7 0.36" material="indoor_black"/>
    <geom name="table_leg_4" type="cylinder" size="0.025 0.36" pos="-1.8 2.7 0.36" material="indoor_black"/>
    <geom name="cabinet_1" type="box" size="0.3 0.5 0.9" pos="3.2 2.5 0.9" material="indoor_cabinet"/>
    <geom name="cabinet_2" type="box" size="0.3 0.5 0.6" pos="3.2 1.3 0.6" material="indoor_cabinet"/>
    <geom name="crate_1" type="box" size="0.3 0.3 0.3" pos="-3.1 -3.1 0.3" euler="0 0 10" material="indoor_box"/>
    <geom name="crate_2" type="box" size="0.25 0.25 0.2" pos="-3.1 -3.1 0.8" euler="0 0 35" material="indoor_box"/>
    <geom name="crate_3" type="box" size="0.4 0.3 0.25" pos="2.9 -3.0 0.25" material="indoor_box"/>
    <geom name="bin" type="cylinder" size="0.2 0.35" pos="-3.1 -1.8 0.35" material="indoor_black"/>
    <geom name="safety_mat" type="box" size="1.0 0.6 0.01" pos="0 -2.6 0.01" material="indoor_mat"/>
    <geom name="ball" type="sphere" size="0.11" pos="-2.9 0.5 0.11" rgba="0.95 0.85 0.10 1"/>
    <geom name="stool" type="capsule" size="0.15 0.2" pos="2.9 -1.5 0.35" rgba="0.6 0.1 0.1 1"/>
    <geom name="helmet" type="ellipsoid" size="0.15 0.12 0.1" pos="3.2 2.5 1.9" rgba="0.9 0.9 0.2 1"/>

    <!-- VICON cameras high on the walls, looking into the room. -->
    <geom name="vicon_1" type="box" size="0.08 0.06 0.06" pos="3.4 3.4 2.4" material="indoor_black"/>
    <geom name="vicon_2" type="box" size="0.08 0.06 0.06" pos="-3.4 3.4 2.4" material="indoor_black"/>
    <geom name="vicon_3" type="box" size="0.08 0.06 0.06" pos="3.4 -3.4 2.4" material="indoor_black"/>
    <geom name="vicon_4" type="box" size="0.08 0.06 0.06" pos="-3.4 -3.4 2.4" material="indoor_black"/>
    <geom name="vicon_5" type="box" size="0.06 0.08 0.06" pos="0 3.45 2.4" material="indoor_black"/>
    <geom name="vicon_6" type="box" size="0.06 0.08 0.06" pos="0 -3.45 2.4" material="indoor_black"/>
  </worldbody>
</mujoco>
