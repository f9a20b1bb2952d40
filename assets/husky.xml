<!-- A four-wheel skid-steer UGV the size of a Clearpath Husky (about 1.0 x 0.7 m, 50 kg).
     Frame: FLU (x forward, y left, z up); the base origin is at wheel-axle height.
     Every geom is in group 3, which the LiDAR masks out, so the robot never sees itself. -->
<mujoco model="husky">
  <default>
    <default class="robot">
      <geom group="3" contype="1" conaffinity="1" friction="0.7 0.02 0.001" solref="0.01 1"/>
      <default class="wheel">
        <geom type="sphere" size="0.165" mass="2.0" rgba="0.1 0.1 0.1 1"/>
        <joint type="hinge" axis="0 1 0" damping="0.05" armature="0.01"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" mass="0"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="base" childclass="robot">
      <freejoint name="root"/>
      <geom name="chassis" type="box" size="0.45 0.2 0.11" pos="0 0 0.07" mass="42"
            rgba="0.9 0.75 0.1 1"/>
      <geom name="bumper_front" class="visual" type="box" size="0.045 0.2 0.03" pos="0.45 0 0.02"
            rgba="0.15 0.15 0.15 1"/>
      <geom name="bumper_rear" class="visual" type="box" size="0.045 0.2 0.03" pos="-0.45 0 0.02"
            rgba="0.15 0.15 0.15 1"/>
      <geom name="lidar_mount" class="visual" type="cylinder" size="0.05 0.06" pos="0 0 0.24"
            rgba="0.2 0.2 0.2 1"/>
      <site name="lidar" pos="0 0 0.45" size="0.03"/>
      <site name="imu" pos="0 0 0.07" size="0.02"/>
      <body name="wheel_fl" pos="0.256 0.2775 0">
        <joint name="wheel_fl" class="wheel"/>
        <geom name="wheel_fl" class="wheel"/>
      </body>
      <body name="wheel_fr" pos="0.256 -0.2775 0">
        <joint name="wheel_fr" class="wheel"/>
        <geom name="wheel_fr" class="wheel"/>
      </body>
      <body name="wheel_rl" pos="-0.256 0.2775 0">
        <joint name="wheel_rl" class="wheel"/>
        <geom name="wheel_rl" class="wheel"/>
      </body>
      <body name="wheel_rr" pos="-0.256 -0.2775 0">
        <joint name="wheel_rr" class="wheel"/>
        <geom name="wheel_rr" class="wheel"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="wheel_fl" joint="wheel_fl" kv="50" ctrlrange="-30 30" forcerange="-60 60"/>
    <velocity name="wheel_fr" joint="wheel_fr" kv="50" ctrlrange="-30 30" forcerange="-60 60"/>
    <velocity name="wheel_rl" joint="wheel_rl" kv="50" ctrlrange="-30 30" forcerange="-60 60"/>
    <velocity name="wheel_rr" joint="wheel_rr" kv="50" ctrlrange="-30 30" forcerange="-60 60"/>
  </actuator>
</mujoco>
