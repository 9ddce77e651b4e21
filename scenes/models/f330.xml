<!-- DJI F330 quadrotor (X configuration), built from primitives at real dimensions.
     330 mm motor-to-motor diagonal, 8045 propellers, 3S 2200 mAh battery, Pixhawk, ~1.0 kg all-up.
     Rotor numbering and spin follow PX4's quad X: 1 front-right CCW, 2 rear-left CCW,
     3 front-left CW, 4 rear-right CW. Body frame: x forward, y left, z up.
     Thrust: 0..7 N per rotor (hover ≈ 35 % throttle), first-order motor lag τ = 30 ms (filter
     dynamics), yaw reaction torque 0.016 N·m per N of thrust. Linear drag coefficients
     (N per m/s along body x, y, z) are in the numeric "f330_linear_drag"; the simulator applies them. -->
<mujoco>
  <default>
    <default class="f330">
      <geom contype="1" conaffinity="1" condim="3" friction="0.8 0.005 0.0001" group="1"/>
      <default class="f330_visual">
        <geom contype="0" conaffinity="0" group="1"/>
      </default>
      <default class="f330_rotor">
        <general dyntype="filter" dynprm="0.03" gaintype="fixed" gainprm="7.0" biastype="none"
                 ctrllimited="true" ctrlrange="0 1" actlimited="false"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="f330_red" rgba="0.80 0.08 0.06 1" specular="0.3" shininess="0.4"/>
    <material name="f330_white" rgba="0.92 0.92 0.90 1" specular="0.3" shininess="0.4"/>
    <material name="f330_plate" rgba="0.12 0.30 0.15 1" specular="0.2"/>
    <material name="f330_motor" rgba="0.15 0.15 0.17 1" specular="0.6" shininess="0.7"/>
    <material name="f330_prop" rgba="0.05 0.05 0.05 0.55"/>
    <material name="f330_battery" rgba="0.20 0.35 0.75 1" specular="0.2"/>
    <material name="f330_avionics" rgba="0.85 0.85 0.88 1" specular="0.5"/>
    <material name="f330_gear" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <custom>
    <numeric name="f330_linear_drag" data="0.25 0.25 0.35"/>
  </custom>

  <worldbody>
    <body name="f330" pos="0 0 1" childclass="f330">
      <freejoint name="f330_free"/>
      <site name="f330_center" pos="0 0 0" size="0.01" group="5"/>
      <!-- Box enclosing the airframe with propeller discs and landing gear: the detector's label. -->
      <site name="f330_bbox" type="box" pos="0 0 -0.0185" size="0.2183 0.2183 0.0805" group="5"
            rgba="1 1 0 0.2"/>

      <!-- Centre plates (glass-fibre PCB), top and bottom. -->
      <geom name="f330_plate_top" type="box" size="0.052 0.052 0.0015" pos="0 0 0.016" mass="0.085"
            material="f330_plate"/>
      <geom name="f330_plate_bottom" type="box" size="0.052 0.052 0.0015" pos="0 0 -0.012" mass="0.115"
            material="f330_plate"/>
      <!-- Arms (with ESCs), front ones red as on the real frame. Centre of each at 0.100 m. -->
      <geom name="f330_arm_fr" type="box" size="0.066 0.015 0.012" pos="0.0707 -0.0707 0.002" euler="0 0 -45"
            mass="0.065" material="f330_red"/>
      <geom name="f330_arm_fl" type="box" size="0.066 0.015 0.012" pos="0.0707 0.0707 0.002" euler="0 0 45"
            mass="0.065" material="f330_red"/>
      <geom name="f330_arm_rl" type="box" size="0.066 0.015 0.012" pos="-0.0707 0.0707 0.002" euler="0 0 135"
            mass="0.065" material="f330_white"/>
      <geom name="f330_arm_rr" type="box" size="0.066 0.015 0.012" pos="-0.0707 -0.0707 0.002" euler="0 0 -135"
            mass="0.065" material="f330_white"/>
      <!-- Motors at 0.165 m from the centre (330 mm diagonal). -->
      <geom name="f330_motor_1" type="cylinder" size="0.014 0.012" pos="0.11667 -0.11667 0.026" mass="0.055"
            material="f330_motor"/>
      <geom name="f330_motor_2" type="cylinder" size="0.014 0.012" pos="-0.11667 0.11667 0.026" mass="0.055"
            material="f330_motor"/>
      <geom name="f330_motor_3" type="cylinder" size="0.014 0.012" pos="0.11667 0.11667 0.026" mass="0.055"
            material="f330_motor"/>
      <geom name="f330_motor_4" type="cylinder" size="0.014 0.012" pos="-0.11667 -0.11667 0.026" mass="0.055"
            material="f330_motor"/>
      <!-- 8-inch propeller discs (visual only, they do not collide). -->
      <geom name="f330_prop_1" class="f330_visual" type="cylinder" size="0.1016 0.0015" pos="0.11667 -0.11667 0.041"
            mass="0.010" material="f330_prop"/>
      <geom name="f330_prop_2" class="f330_visual" type="cylinder" size="0.1016 0.0015" pos="-0.11667 0.11667 0.041"
            mass="0.010" material="f330_prop"/>
      <geom name="f330_prop_3" class="f330_visual" type="cylinder" size="0.1016 0.0015" pos="0.11667 0.11667 0.041"
            mass="0.010" material="f330_prop"/>
      <geom name="f330_prop_4" class="f330_visual" type="cylinder" size="0.1016 0.0015" pos="-0.11667 -0.11667 0.041"
            mass="0.010" material="f330_prop"/>
      <!-- 3S 2200 mAh LiPo strapped under the bottom plate. -->
      <geom name="f330_battery" type="box" size="0.0525 0.017 0.012" pos="0 0 -0.0255" mass="0.190"
            material="f330_battery"/>
      <!-- Pixhawk on the top plate, GPS puck on its mast. -->
      <geom name="f330_fc" type="box" size="0.041 0.025 0.008" pos="0 0 0.0255" mass="0.040"
            material="f330_avionics"/>
      <geom name="f330_gps_mast" class="f330_visual" type="capsule" size="0.004" fromto="-0.03 0 0.0175 -0.03 0 0.05"
            mass="0.008" material="f330_gear"/>
      <geom name="f330_gps" type="cylinder" size="0.025 0.007" pos="-0.03 0 0.055" mass="0.022"
            material="f330_gear"/>
      <!-- Landing gear: four splayed legs. -->
      <geom name="f330_leg_1" type="capsule" size="0.004" fromto="0.035 -0.035 -0.0135 0.07 -0.07 -0.095" mass="0.005"
            material="f330_gear"/>
      <geom name="f330_leg_2" type="capsule" size="0.004" fromto="-0.035 0.035 -0.0135 -0.07 0.07 -0.095" mass="0.005"
            material="f330_gear"/>
      <geom name="f330_leg_3" type="capsule" size="0.004" fromto="0.035 0.035 -0.0135 0.07 0.07 -0.095" mass="0.005"
            material="f330_gear"/>
      <geom name="f330_leg_4" type="capsule" size="0.004" fromto="-0.035 -0.035 -0.0135 -0.07 -0.07 -0.095" mass="0.005"
            material="f330_gear"/>

      <!-- Thrust acts at the propeller hubs, along body z. -->
      <site name="f330_rotor_1" pos="0.11667 -0.11667 0.041" size="0.005" group="5"/>
      <site name="f330_rotor_2" pos="-0.11667 0.11667 0.041" size="0.005" group="5"/>
      <site name="f330_rotor_3" pos="0.11667 0.11667 0.041" size="0.005" group="5"/>
      <site name="f330_rotor_4" pos="-0.11667 -0.11667 0.041" size="0.005" group="5"/>
    </body>
  </worldbody>

  <actuator>
    <!-- gear: force along site z, and the reaction torque about z (CCW rotor: -, CW rotor: +). -->
    <general name="f330_motor_1" class="f330_rotor" site="f330_rotor_1" gear="0 0 1 0 0 -0.016"/>
    <general name="f330_motor_2" class="f330_rotor" site="f330_rotor_2" gear="0 0 1 0 0 -0.016"/>
    <general name="f330_motor_3" class="f330_rotor" site="f330_rotor_3" gear="0 0 1 0 0 0.016"/>
    <general name="f330_motor_4" class="f330_rotor" site="f330_rotor_4" gear="0 0 1 0 0 0.016"/>
  </actuator>
</mujoco>
