<!-- The paper's outdoor following test: a large grass field with trees, a building with a gable roof
     (a mesh), parked objects and a few rocks. World frame: origin at the field centre, z up.
     Open it with: python -m mujoco.viewer --mjcf=scenes/outdoor_field.xml -->
<mujoco model="outdoor_field">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.4 0.4 0.4"/>
    <quality shadowsize="4096"/>
    <map zfar="300"/>
  </visual>
  <statistic center="0 0 1" extent="20"/>

  <include file="models/f330.xml"/>
  <include file="models/scout_mini.xml"/>
  <include file="models/sensor_head.xml"/>

  <asset>
    <texture name="outdoor_sky" type="skybox" builtin="gradient" rgb1="0.45 0.65 0.92" rgb2="0.90 0.94 1.0"
             width="256" height="256"/>
    <texture name="outdoor_grass" type="2d" builtin="checker" rgb1="0.30 0.48 0.20" rgb2="0.26 0.42 0.17"
             width="512" height="512"/>
    <material name="outdoor_grass" texture="outdoor_grass" texrepeat="100 100"/>
    <texture name="outdoor_path" type="2d" builtin="flat" rgb1="0.62 0.58 0.50" width="64" height="64"/>
    <material name="outdoor_path" texture="outdoor_path" rgba="1 1 1 1"/>
    <material name="outdoor_bark" rgba="0.36 0.25 0.15 1"/>
    <material name="outdoor_leaves" rgba="0.18 0.40 0.14 1"/>
    <material name="outdoor_leaves_dark" rgba="0.12 0.30 0.12 1"/>
    <material name="outdoor_brick" rgba="0.62 0.32 0.24 1"/>
    <material name="outdoor_roof" rgba="0.30 0.30 0.34 1"/>
    <material name="outdoor_window" rgba="0.25 0.35 0.45 1" specular="0.8" shininess="0.8"/>
    <material name="outdoor_rock" rgba="0.50 0.50 0.48 1"/>
    <material name="outdoor_car" rgba="0.15 0.25 0.60 1" specular="0.7" shininess="0.7"/>
    <material name="outdoor_orange" rgba="0.95 0.45 0.05 1"/>
    <!-- Gable roof of the building: a triangular prism, 12 m x 8 m footprint, 2.5 m high. -->
    <mesh name="outdoor_roof" vertex="-6 -4 0  6 -4 0  6 4 0  -6 4 0  -6 0 2.5  6 0 2.5"/>
  </asset>

  <!-- Daylight in the near infrared, in units of the D435i emitter's dots at 1 m (indoors, without
       this, 0.02): the sun washes the dots out beyond a metre or two (docs/SENSORS.md). -->
  <custom>
    <numeric name="ir_ambient" data="2.0"/>
  </custom>

  <worldbody>
    <light name="outdoor_sun" directional="true" pos="0 0 50" dir="-0.4 0.3 -0.85" diffuse="0.85 0.85 0.8"
           specular="0.3 0.3 0.3" castshadow="false"/>
    <geom name="ground" type="plane" size="100 100 0.1" material="outdoor_grass"/>
    <geom name="path" type="box" size="30 1.2 0.005" pos="0 -4 0.005" material="outdoor_path"/>

    <!-- Building 20 m north-east. -->
    <body name="building" pos="18 14 0">
      <geom name="building_walls" type="box" size="6 4 2" pos="0 0 2" material="outdoor_brick"/>
      <geom name="building_roof" type="mesh" mesh="outdoor_roof" pos="0 0 4" material="outdoor_roof"/>
      <geom name="building_door" type="box" size="0.02 0.5 1.0" pos="-6.01 0 1.0" material="outdoor_roof"/>
      <geom name="building_window_1" type="box" size="0.02 0.6 0.5" pos="-6.01 -2.4 2.2" material="outdoor_window"/>
      <geom name="building_window_2" type="box" size="0.02 0.6 0.5" pos="-6.01 2.4 2.2" material="outdoor_window"/>
    </body>

    <!-- Trees: trunk cylinders with ellipsoid or sphere canopies. -->
    <geom name="tree_1_trunk" type="cylinder" size="0.15 1.5" pos="12 -6 1.5" material="outdoor_bark"/>
    <geom name="tree_1_crown" type="ellipsoid" size="1.6 1.6 2.0" pos="12 -6 4.2" material="outdoor_leaves"/>
    <geom name="tree_2_trunk" type="cylinder" size="0.2 1.8" pos="-10 8 1.8" material="outdoor_bark"/>
    <geom name="tree_2_crown" type="sphere" size="2.2" pos="-10 8 5.2" material="outdoor_leaves_dark"/>
    <geom name="tree_3_trunk" type="cylinder" size="0.12 1.2" pos="20 -15 1.2" material="outdoor_bark"/>
    <geom name="tree_3_crown" type="ellipsoid" size="1.2 1.2 1.8" pos="20 -15 3.6" material="outdoor_leaves"/>
    <geom name="tree_4_trunk" type="cylinder" size="0.18 1.6" pos="-18 -12 1.6" material="outdoor_bark"/>
    <geom name="tree_4_crown" type="sphere" size="2.0" pos="-18 -12 4.6" material="outdoor_leaves"/>
    <geom name="tree_5_trunk" type="cylinder" size="0.15 1.4" pos="6 18 1.4" material="outdoor_bark"/>
    <geom name="tree_5_crown" type="ellipsoid" size="1.8 1.5 1.6" pos="6 18 4.0" material="outdoor_leaves_dark"/>
    <geom name="tree_6_trunk" type="cylinder" size="0.16 1.5" pos="30 2 1.5" material="outdoor_bark"/>
    <geom name="tree_6_crown" type="sphere" size="1.9" pos="30 2 4.3" material="outdoor_leaves"/>

    <!-- Scattered objects: a parked car, traffic cones, barrels, a bench, rocks. The car's body
         reaches down to its sills, 0.2 m up: what the Scout-mini (0.245 m high) meets side-on is
         the car's flank, not a gap it slides under. -->
    <geom name="car_body" type="box" size="2.2 0.9 0.5" pos="8 10 0.7" euler="0 0 20" material="outdoor_car"/>
    <geom name="car_cabin" type="box" size="1.2 0.8 0.35" pos="7.8 9.93 1.5" euler="0 0 20" material="outdoor_window"/>
    <geom name="cone_1" type="capsule" size="0.12 0.2" pos="4 -2 0.3" material="outdoor_orange"/>
    <geom name="cone_2" type="capsule" size="0.12 0.2" pos="6 -2 0.3" material="outdoor_orange"/>
    <geom name="cone_3" type="capsule" size="0.12 0.2" pos="8 -2 0.3" material="outdoor_orange"/>
    <geom name="barrel_1" type="cylinder" size="0.3 0.45" pos="-6 -8 0.45" material="outdoor_orange"/>
    <geom name="barrel_2" type="cylinder" size="0.3 0.45" pos="-6.7 -8.3 0.45" material="outdoor_roof"/>
    <geom name="bench_seat" type="box" size="0.9 0.25 0.03" pos="-4 6 0.45" material="outdoor_bark"/>
    <geom name="bench_leg_1" type="box" size="0.04 0.22 0.21" pos="-4.8 6 0.21" material="outdoor_roof"/>
    <geom name="bench_leg_2" type="box" size="0.04 0.22 0.21" pos="-3.2 6 0.21" material="outdoor_roof"/>
    <geom name="rock_1" type="ellipsoid" size="0.6 0.45 0.3" pos="15 3 0.15" euler="0 0 30" material="outdoor_rock"/>
    <geom name="rock_2" type="ellipsoid" size="0.4 0.5 0.25" pos="-12 -3 0.1" material="outdoor_rock"/>
    <geom name="rock_3" type="sphere" size="0.35" pos="3 12 0.1" material="outdoor_rock"/>
  </worldbody>
</mujoco>
