<!-- A held-out scene for the detector: never in its training set (`tandem dataset --scene
     scenes/courtyard.xml` renders it for evaluation only). A paved 40 m x 30 m courtyard closed by
     buildings of white render and glass, lawns, hedges, lamp posts, a parked van and an evening sky;
     colours and shapes the training scenes do not have. It holds the yellow ball (mocap body
     "distractor"). World frame: courtyard centre on the ground, z up.
     Open it with: python -m mujoco.viewer --mjcf=scenes/courtyard.xml -->
<mujoco model="courtyard">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <headlight ambient="0.25 0.24 0.24" diffuse="0.35 0.33 0.32"/>
    <map zfar="300"/>
  </visual>

  <include file="models/f330.xml"/>
  <include file="models/scout_mini.xml"/>
  <include file="models/sensor_head.xml"/>

  <asset>
    <texture name="cy_sky" type="skybox" builtin="gradient" rgb1="0.95 0.70 0.50" rgb2="0.35 0.45 0.70" width="256" height="256"/>
    <texture name="cy_paving" type="2d" builtin="checker" rgb1="0.60 0.57 0.55" rgb2="0.52 0.50 0.49"
             mark="edge" markrgb="0.40 0.38 0.37" width="512" height="512"/>
    <material name="cy_paving" texture="cy_paving" texrepeat="40 30"/>
    <material name="cy_render" rgba="0.90 0.89 0.85 1"/>
    <material name="cy_glass" rgba="0.20 0.28 0.35 1" specular="0.9" shininess="0.9"/>
    <material name="cy_lawn" rgba="0.35 0.55 0.25 1"/>
    <material name="cy_hedge" rgba="0.14 0.32 0.16 1"/>
    <material name="cy_metal" rgba="0.25 0.25 0.27 1" specular="0.6"/>
    <material name="cy_van" rgba="0.85 0.85 0.86 1" specular="0.7"/>
    <material name="cy_red" rgba="0.70 0.12 0.10 1"/>
  </asset>

  <!-- Daylight in the near infrared, in units of the D435i emitter's dots at 1 m (indoors, without
       this, 0.02): the sun washes the dots out beyond a metre or two (docs/SENSORS.md). -->
  <custom>
    <numeric name="ir_ambient" data="2.0"/>
  </custom>

  <worldbody>
    <light name="cy_sun" directional="true" pos="0 0 40" dir="0.6 -0.3 -0.6" diffuse="0.85 0.72 0.60" specular="0.3 0.3 0.3" castshadow="false"/>
    <light name="cy_sky_fill" directional="true" pos="0 0 40" dir="-0.3 0.4 -1" diffuse="0.25 0.28 0.35" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="20 15 0.1" material="cy_paving"/>
    <!-- Buildings on all four sides, with window bands. -->
    <geom name="block_north" type="box" size="21 2 6" pos="0 17 6" material="cy_render"/>
    <geom name="block_north_glass" type="box" size="18 0.02 0.8" pos="0 14.99 3.5" material="cy_glass"/>
    <geom name="block_north_glass_2" type="box" size="18 0.02 0.8" pos="0 14.99 7.5" material="cy_glass"/>
    <geom name="block_south" type="box" size="21 2 4" pos="0 -17 4" material="cy_render"/>
    <geom name="block_south_glass" type="box" size="18 0.02 1.0" pos="0 -14.99 2.6" material="cy_glass"/>
    <geom name="block_east" type="box" size="2 15 8" pos="22 0 8" material="cy_glass"/>
    <geom name="block_west" type="box" size="2 15 5" pos="-22 0 5" material="cy_red"/>
    <geom name="block_west_door" type="box" size="0.02 1.2 1.3" pos="-19.99 4 1.3" material="cy_metal"/>
    <!-- Lawns and hedges, lamp posts, benches, a van. -->
    <geom name="lawn_1" type="box" size="5 3 0.03" pos="-9 6 0.03" material="cy_lawn"/>
    <geom name="lawn_2" type="box" size="5 3 0.03" pos="9 -6 0.03" material="cy_lawn"/>
    <geom name="hedge_1" type="box" size="5 0.4 0.5" pos="-9 9.4 0.5" material="cy_hedge"/>
    <geom name="hedge_2" type="box" size="0.4 3 0.5" pos="14.4 -6 0.5" material="cy_hedge"/>
    <geom name="tree_trunk" type="cylinder" size="0.2 2" pos="-9 6 2" material="cy_metal"/>
    <geom name="tree_crown" type="ellipsoid" size="2.2 2.2 1.8" pos="-9 6 5" material="cy_hedge"/>
    <geom name="lamp_1" type="cylinder" size="0.06 2.2" pos="-3 -3 2.2" material="cy_metal"/>
    <geom name="lamp_1_head" type="sphere" size="0.22" pos="-3 -3 4.5" rgba="1 0.95 0.8 1"/>
    <geom name="lamp_2" type="cylinder" size="0.06 2.2" pos="4 5 2.2" material="cy_metal"/>
    <geom name="lamp_2_head" type="sphere" size="0.22" pos="4 5 4.5" rgba="1 0.95 0.8 1"/>
    <geom name="bench_1" type="box" size="1.0 0.3 0.04" pos="0 -9 0.45" material="cy_metal"/>
    <geom name="bench_1_base" type="box" size="0.9 0.2 0.2" pos="0 -9 0.2" material="cy_render"/>
    <geom name="van_body" type="box" size="2.6 1.0 1.0" pos="12 9 1.2" euler="0 0 -10" material="cy_van"/>
    <geom name="van_cabin_glass" type="box" size="0.02 0.9 0.35" pos="14.6 8.55 1.7" euler="0 0 -10" material="cy_glass"/>
    <geom name="bollard_1" type="cylinder" size="0.1 0.45" pos="-6 -6 0.45" material="cy_red"/>
    <geom name="bollard_2" type="cylinder" size="0.1 0.45" pos="-4 -6 0.45" material="cy_red"/>
    <geom name="bollard_3" type="cylinder" size="0.1 0.45" pos="-2 -6 0.45" material="cy_red"/>
    <geom name="planter" type="cylinder" size="0.6 0.4" pos="6 -1 0.4" material="cy_render"/>
    <geom name="planter_bush" type="sphere" size="0.6" pos="6 -1 1.1" material="cy_hedge"/>

    <body name="distractor" mocap="true" pos="0 0 -50">
      <geom name="distractor_ball" type="sphere" size="0.11" rgba="0.95 0.85 0.10 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
