<!-- AgileX Scout-mini, four-wheel skid steer, built from primitives at real dimensions:
     612 x 580 x 245 mm overall, 175 mm wheels, wheelbase 440 mm, track 500 mm, ~23 kg with the
     sensor mast and onboard computer. Max speed 3 m/s. Body frame: x forward, y left, z up, origin on
     the ground below the chassis centre (at rest). The wheels collide as spheres (one contact point
     each, robust for skid steer); the cylinders are what is drawn.
     Wheel actuators are velocity servos (rad/s) with the hub motors' torque limit. -->
<mujoco>
  <default>
    <default class="scout">
      <geom contype="1" conaffinity="1" condim="3" group="1"/>
      <default class="scout_visual">
        <geom contype="0" conaffinity="0" group="1" mass="0"/>
      </default>
      <default class="scout_wheel_collision">
        <geom type="sphere" size="0.0875" friction="0.7 0.005 0.0001" group="3" rgba="0 0 0 0"/>
      </default>
      <default class="scout_wheel_drive">
        <velocity kv="30" forcelimited="true" forcerange="-12 12" ctrllimited="true" ctrlrange="-36 36"/>
      </default>
      <joint damping="0.05" armature="0.005"/>
    </default>
  </default>

  <asset>
    <material name="scout_body" rgba="0.80 0.80 0.82 1" specular="0.4" shininess="0.5"/>
    <material name="scout_dark" rgba="0.12 0.12 0.13 1" specular="0.2"/>
    <material name="scout_yellow" rgba="0.95 0.75 0.10 1" specular="0.3"/>
    <material name="scout_tyre" rgba="0.06 0.06 0.06 1" specular="0.1"/>
    <material name="scout_hub" rgba="0.55 0.55 0.58 1" specular="0.6"/>
  </asset>

  <worldbody>
    <body name="scout" pos="0 0 0" childclass="scout">
      <freejoint name="scout_free"/>
      <!-- Chassis between the wheels: 107 mm ground clearance, top at 245 mm. -->
      <geom name="scout_chassis" type="box" size="0.306 0.205 0.069" pos="0 0 0.176" mass="16.6"
            material="scout_body"/>
      <geom name="scout_bumper_front" type="box" size="0.012 0.19 0.03" pos="0.294 0 0.14" mass="0.3"
            material="scout_dark"/>
      <geom name="scout_bumper_rear" type="box" size="0.012 0.19 0.03" pos="-0.294 0 0.14" mass="0.3"
            material="scout_dark"/>
      <geom name="scout_top_plate" class="scout_visual" type="box" size="0.22 0.17 0.004" pos="0 0 0.249"
            material="scout_dark"/>
      <geom name="scout_stripe" class="scout_visual" type="box" size="0.307 0.206 0.008" pos="0 0 0.2"
            material="scout_yellow"/>
      <!-- Onboard computer (NUC) and the sensor mast at the front. -->
      <geom name="scout_nuc" type="box" size="0.058 0.056 0.026" pos="-0.08 0 0.279" mass="1.2"
            material="scout_dark"/>
      <geom name="scout_mast" type="box" size="0.015 0.03 0.0655" pos="0.215 0 0.3185" mass="0.4"
            material="scout_dark"/>
      <!-- Stand-in mass of the D435i and Avia, which ride the sensor head (a mocap body). -->
      <geom name="scout_sensor_mass" class="scout_visual" type="sphere" size="0.01" pos="0.225 0 0.4" mass="0.57"/>
      <!-- Where the sensor head's origin (the Avia frame) sits on the mast. -->
      <site name="scout_sensor_mount" pos="0.245 0 0.412" size="0.01" group="5"/>
      <site name="scout_center" pos="0 0 0.176" size="0.01" group="5"/>

      <body name="scout_wheel_fl" pos="0.22 0.25 0.0875">
        <joint name="scout_wheel_fl" type="hinge" axis="0 1 0"/>
        <geom class="scout_wheel_collision" mass="0.9"/>
        <geom class="scout_visual" type="cylinder" size="0.0875 0.04" euler="90 0 0" material="scout_tyre"/>
        <geom class="scout_visual" type="cylinder" size="0.05 0.041" euler="90 0 0" material="scout_hub"/>
      </body>
      <body name="scout_wheel_fr" pos="0.22 -0.25 0.0875">
        <joint name="scout_wheel_fr" type="hinge" axis="0 1 0"/>
        <geom class="scout_wheel_collision" mass="0.9"/>
        <geom class="scout_visual" type="cylinder" size="0.0875 0.04" euler="90 0 0" material="scout_tyre"/>
        <geom class="scout_visual" type="cylinder" size="0.05 0.041" euler="90 0 0" material="scout_hub"/>
      </body>
      <body name="scout_wheel_rl" pos="-0.22 0.25 0.0875">
        <joint name="scout_wheel_rl" type="hinge" axis="0 1 0"/>
        <geom class="scout_wheel_collision" mass="0.9"/>
        <geom class="scout_visual" type="cylinder" size="0.0875 0.04" euler="90 0 0" material="scout_tyre"/>
        <geom class="scout_visual" type="cylinder" size="0.05 0.041" euler="90 0 0" material="scout_hub"/>
      </body>
      <body name="scout_wheel_rr" pos="-0.22 -0.25 0.0875">
        <joint name="scout_wheel_rr" type="hinge" axis="0 1 0"/>
        <geom class="scout_wheel_collision" mass="0.9"/>
        <geom class="scout_visual" type="cylinder" size="0.0875 0.04" euler="90 0 0" material="scout_tyre"/>
        <geom class="scout_visual" type="cylinder" size="0.05 0.041" euler="90 0 0" material="scout_hub"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="scout_wheel_fl" class="scout_wheel_drive" joint="scout_wheel_fl"/>
    <velocity name="scout_wheel_fr" class="scout_wheel_drive" joint="scout_wheel_fr"/>
    <velocity name="scout_wheel_rl" class="scout_wheel_drive" joint="scout_wheel_rl"/>
    <velocity name="scout_wheel_rr" class="scout_wheel_drive" joint="scout_wheel_rr"/>
  </actuator>
</mujoco>
