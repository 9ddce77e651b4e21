<!-- A training scene for the detector (`tandem dataset`): a 24 m x 14 m warehouse hall, 6 m high,
     with pallet racks, pillars, stacked crates, a forklift-sized block, hanging lamps and high
     windows, long enough indoors for drones 12 m away. It holds the hard negative the paper trained
     beside the drone, a yellow ball (mocap body "distractor"), which the dataset places in view.
     World frame: hall centre on the floor, z up.
     Open it with: python -m mujoco.viewer --mjcf=scenes/warehouse.xml -->
<mujoco model="warehouse">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <headlight ambient="0.28 0.28 0.30" diffuse="0.45 0.45 0.45"/>
    <map zfar="100"/>
  </visual>

  <include file="models/f330.xml"/>
  <include file="models/scout_mini.xml"/>
  <include file="models/sensor_head.xml"/>

  <asset>
    <texture name="wh_sky" type="skybox" builtin="flat" rgb1="0.55 0.56 0.58" rgb2="0.55 0.56 0.58" width="32" height="32"/>
    <texture name="wh_floor" type="2d" builtin="checker" rgb1="0.52 0.52 0.50" rgb2="0.47 0.47 0.46"
             mark="random" random="0.02" markrgb="0.30 0.30 0.30" width="512" height="512"/>
    <material name="wh_floor" texture="wh_floor" texrepeat="12 7" reflectance="0.08"/>
    <material name="wh_wall" rgba="0.70 0.72 0.74 1"/>
    <material name="wh_ceiling" rgba="0.40 0.42 0.45 1"/>
    <material name="wh_rack" rgba="0.15 0.30 0.65 1" specular="0.4"/>
    <material name="wh_beam" rgba="0.95 0.50 0.10 1" specular="0.4"/>
    <material name="wh_pallet" rgba="0.62 0.48 0.30 1"/>
    <material name="wh_carton" rgba="0.70 0.55 0.35 1"/>
    <material name="wh_wrap" rgba="0.85 0.86 0.88 1" specular="0.6"/>
    <material name="wh_pillar" rgba="0.75 0.75 0.72 1"/>
    <material name="wh_stripe" rgba="0.95 0.85 0.10 1"/>
    <material name="wh_window" rgba="0.80 0.88 0.95 1" emission="0.6"/>
    <material name="wh_lamp" rgba="1 1 0.95 1" emission="1"/>
    <material name="wh_dark" rgba="0.10 0.10 0.11 1"/>
  </asset>

  <worldbody>
    <light name="wh_key" directional="true" pos="0 0 6" dir="0.2 0.3 -1" diffuse="0.6 0.6 0.58" specular="0.2 0.2 0.2" castshadow="false"/>
    <light name="wh_fill" directional="true" pos="0 0 6" dir="-0.4 -0.2 -1" diffuse="0.25 0.25 0.28" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="12 7 0.1" material="wh_floor"/>
    <geom name="wall_north" type="box" size="12.1 0.1 3" pos="0 7.1 3" material="wh_wall"/>
    <geom name="wall_south" type="box" size="12.1 0.1 3" pos="0 -7.1 3" material="wh_wall"/>
    <geom name="wall_east" type="box" size="0.1 7 3" pos="12.1 0 3" material="wh_wall"/>
    <geom name="wall_west" type="box" size="0.1 7 3" pos="-12.1 0 3" material="wh_wall"/>
    <geom name="ceiling" type="box" size="12.2 7.2 0.1" pos="0 0 6.1" material="wh_ceiling"/>
    <geom name="window_1" type="box" size="2 0.02 0.5" pos="-6 7.0 4.6" material="wh_window"/>
    <geom name="window_2" type="box" size="2 0.02 0.5" pos="0 7.0 4.6" material="wh_window"/>
    <geom name="window_3" type="box" size="2 0.02 0.5" pos="6 7.0 4.6" material="wh_window"/>
    <geom name="door" type="box" size="0.02 1.8 2" pos="-12.0 -3 2" material="wh_dark"/>

    <!-- Two pallet racks along the north wall: uprights, orange beams, loaded pallets. -->
    <geom name="rack_1_up_1" type="box" size="0.05 0.05 2.2" pos="-9 5.6 2.2" material="wh_rack"/>
    <geom name="rack_1_up_2" type="box" size="0.05 0.05 2.2" pos="-6 5.6 2.2" material="wh_rack"/>
    <geom name="rack_1_up_3" type="box" size="0.05 0.05 2.2" pos="-3 5.6 2.2" material="wh_rack"/>
    <geom name="rack_1_up_4" type="box" size="0.05 0.05 2.2" pos="-9 6.6 2.2" material="wh_rack"/>
    <geom name="rack_1_up_5" type="box" size="0.05 0.05 2.2" pos="-6 6.6 2.2" material="wh_rack"/>
    <geom name="rack_1_up_6" type="box" size="0.05 0.05 2.2" pos="-3 6.6 2.2" material="wh_rack"/>
    <geom name="rack_1_beam_1" type="box" size="3 0.6 0.05" pos="-6 6.1 1.4" material="wh_beam"/>
    <geom name="rack_1_beam_2" type="box" size="3 0.6 0.05" pos="-6 6.1 2.9" material="wh_beam"/>
    <geom name="rack_1_load_1" type="box" size="0.6 0.5 0.5" pos="-8.2 6.1 0.5" material="wh_wrap"/>
    <geom name="rack_1_load_2" type="box" size="0.6 0.5 0.45" pos="-4.5 6.1 0.45" material="wh_carton"/>
    <geom name="rack_1_load_3" type="box" size="0.6 0.5 0.55" pos="-7.0 6.1 2.0" material="wh_carton"/>
    <geom name="rack_1_load_4" type="box" size="0.6 0.5 0.5" pos="-3.8 6.1 3.45" material="wh_wrap"/>
    <geom name="rack_2_up_1" type="box" size="0.05 0.05 2.2" pos="3 5.6 2.2" material="wh_rack"/>
    <geom name="rack_2_up_2" type="box" size="0.05 0.05 2.2" pos="6 5.6 2.2" material="wh_rack"/>
    <geom name="rack_2_up_3" type="box" size="0.05 0.05 2.2" pos="9 5.6 2.2" material="wh_rack"/>
    <geom name="rack_2_up_4" type="box" size="0.05 0.05 2.2" pos="3 6.6 2.2" material="wh_rack"/>
    <geom name="rack_2_up_5" type="box" size="0.05 0.05 2.2" pos="6 6.6 2.2" material="wh_rack"/>
    <geom name="rack_2_up_6" type="box" size="0.05 0.05 2.2" pos="9 6.6 2.2" material="wh_rack"/>
    <geom name="rack_2_beam_1" type="box" size="3 0.6 0.05" pos="6 6.1 1.4" material="wh_beam"/>
    <geom name="rack_2_beam_2" type="box" size="3 0.6 0.05" pos="6 6.1 2.9" material="wh_beam"/>
    <geom name="rack_2_load_1" type="box" size="0.6 0.5 0.5" pos="4 6.1 0.5" material="wh_carton"/>
    <geom name="rack_2_load_2" type="box" size="0.6 0.5 0.5" pos="7.6 6.1 2.0" material="wh_wrap"/>
    <geom name="rack_2_load_3" type="box" size="0.6 0.5 0.4" pos="5.2 6.1 3.35" material="wh_carton"/>

    <!-- Pillars with a yellow safety stripe, a row down the middle. -->
    <geom name="pillar_1" type="box" size="0.2 0.2 3" pos="-6 0 3" material="wh_pillar"/>
    <geom name="pillar_1_stripe" type="box" size="0.21 0.21 0.4" pos="-6 0 0.4" material="wh_stripe"/>
    <geom name="pillar_2" type="box" size="0.2 0.2 3" pos="6 0 3" material="wh_pillar"/>
    <geom name="pillar_2_stripe" type="box" size="0.21 0.21 0.4" pos="6 0 0.4" material="wh_stripe"/>

    <!-- Floor clutter: crates, pallets, a forklift-sized block, a drum, hanging lamps. -->
    <geom name="pallet_1" type="box" size="0.6 0.5 0.07" pos="2 -5.5 0.07" material="wh_pallet"/>
    <geom name="crate_1" type="box" size="0.5 0.4 0.4" pos="2 -5.5 0.54" euler="0 0 8" material="wh_carton"/>
    <geom name="crate_2" type="box" size="0.35 0.35 0.3" pos="2.1 -5.4 1.24" euler="0 0 30" material="wh_carton"/>
    <geom name="crate_3" type="box" size="0.6 0.6 0.6" pos="-9.5 -5.2 0.6" material="wh_wrap"/>
    <geom name="forklift_body" type="box" size="1.1 0.6 0.7" pos="8.5 -4.5 0.7" euler="0 0 -20" material="wh_beam"/>
    <geom name="forklift_mast" type="box" size="0.05 0.5 1.4" pos="9.6 -4.9 1.4" euler="0 0 -20" material="wh_dark"/>
    <geom name="drum" type="cylinder" size="0.3 0.45" pos="-2 -6.2 0.45" material="wh_rack"/>
    <geom name="lamp_1" type="cylinder" size="0.3 0.05" pos="-6 -3 5.4" material="wh_lamp"/>
    <geom name="lamp_2" type="cylinder" size="0.3 0.05" pos="0 -3 5.4" material="wh_lamp"/>
    <geom name="lamp_3" type="cylinder" size="0.3 0.05" pos="6 -3 5.4" material="wh_lamp"/>

    <!-- The hard negative: a yellow ball the size of the paper's, moved by `tandem dataset`. -->
    <body name="distractor" mocap="true" pos="0 0 -50">
      <geom name="distractor_ball" type="sphere" size="0.11" rgba="0.95 0.85 0.10 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
