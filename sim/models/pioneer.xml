<!--
  A Pioneer 2-DX sized differential-drive base with a front two-paddle gripper on a lift,
  a 180-degree laser on top and a forward camera. Included by every world (sim/robot.py
  merges its sections into the world's MJCF); the world places it through the free joint.

  Frame: the chassis origin sits on the wheel axle, midway between the wheels, at axle
  height; x forward, y left. Geom groups: 2 = robot visual, 3 = robot collision. The laser
  and camera rays only look at groups 0 (walls, obstacles) and 1 (boxes), so the robot
  never sees itself.
-->
<mujoco model="pioneer">
  <default>
    <default class="robot">
      <default class="robot_visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
      </default>
      <default class="robot_collision">
        <geom group="3" contype="1" conaffinity="1" density="0"/>
      </default>
      <default class="wheel">
        <!-- A sphere is the cheapest robust rolling contact with the floor plane. -->
        <geom type="sphere" size="0.0975" group="3" friction="1.2 0.01 0.001" density="0"
              solref="0.01 1"/>
        <joint type="hinge" axis="0 1 0" damping="0.05" armature="0.01"/>
      </default>
      <default class="paddle">
        <geom type="box" size="0.11 0.01 0.09" group="3" friction="1.5 0.02 0.001" density="0"
              rgba="0.2 0.2 0.2 1"/>
        <joint type="slide" range="0 0.165" damping="20" armature="0.05" limited="true"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="chassis" childclass="robot" pos="0 0 0.0975">
      <freejoint name="base"/>
      <!-- Mass centre a little behind the axle, as on the real robot (batteries), so it
           rests on the rear caster and never tips onto the gripper when braking. -->
      <inertial pos="-0.08 0 0.06" mass="9" diaginertia="0.12 0.17 0.22"/>
      <geom name="chassis" class="robot_collision" type="box" size="0.22 0.17 0.08"
            pos="0 0 0.07"/>
      <geom class="robot_visual" type="box" size="0.22 0.17 0.08" pos="0 0 0.07"
            rgba="0.75 0.1 0.1 1"/>
      <geom class="robot_visual" type="box" size="0.2 0.16 0.01" pos="-0.02 0 0.16"
            rgba="0.15 0.15 0.15 1"/>
      <!-- Rear caster: frictionless (condim 1), it only carries weight; priority makes its
           condim win over the floor's (MuJoCo otherwise takes the larger of the two). -->
      <geom name="caster" class="robot_collision" type="sphere" size="0.04"
            pos="-0.18 0 -0.0575" condim="1" priority="1"/>
      <!-- Laser above the axle centre, so scan ranges are measured from the robot's pose. -->
      <geom class="robot_visual" type="cylinder" size="0.05 0.04" pos="0 0 0.205"
            rgba="0.1 0.3 0.8 1"/>
      <site name="laser" pos="0 0 0.2225" size="0.01"/>
      <site name="camera" pos="0.12 0 0.26" size="0.01"/>
      <geom class="robot_visual" type="box" size="0.02 0.03 0.02" pos="0.12 0 0.26"
            rgba="0.1 0.1 0.1 1"/>

      <body name="wheel_left" pos="0 0.165 0">
        <joint name="wheel_left" class="wheel"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.0012 0.0024 0.0012"/>
        <geom name="wheel_left" class="wheel"/>
        <geom class="robot_visual" type="cylinder" size="0.0975 0.02" euler="90 0 0"
              rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="wheel_right" pos="0 -0.165 0">
        <joint name="wheel_right" class="wheel"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.0012 0.0024 0.0012"/>
        <geom name="wheel_right" class="wheel"/>
        <geom class="robot_visual" type="cylinder" size="0.0975 0.02" euler="90 0 0"
              rgba="0.1 0.1 0.1 1"/>
      </body>

      <!-- Gripper carriage: slides up on the lift; the back plate stops a box at the
           grasp point, 0.34 m ahead of the axle. -->
      <body name="lift" pos="0.22 0 0.0025">
        <joint name="lift" type="slide" axis="0 0 1" range="0 0.07" damping="40"
               armature="0.2" limited="true"/>
        <inertial pos="0.05 0 0" mass="0.6" diaginertia="0.004 0.004 0.004"/>
        <geom name="backplate" class="robot_collision" type="box" size="0.005 0.19 0.09"
              pos="0.005 0 0"/>
        <geom class="robot_visual" type="box" size="0.005 0.19 0.09" pos="0.005 0 0"
              rgba="0.3 0.3 0.3 1"/>
        <site name="grasp" pos="0.12 0 0" size="0.01"/>
        <body name="paddle_left" pos="0.11 0.18 0">
          <joint name="paddle_left" class="paddle" axis="0 -1 0"/>
          <inertial pos="0 0 0" mass="0.15" diaginertia="0.0005 0.0005 0.0005"/>
          <geom name="paddle_left" class="paddle"/>
        </body>
        <body name="paddle_right" pos="0.11 -0.18 0">
          <joint name="paddle_right" class="paddle" axis="0 1 0"/>
          <inertial pos="0 0 0" mass="0.15" diaginertia="0.0005 0.0005 0.0005"/>
          <geom name="paddle_right" class="paddle"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The paddles are grandchildren of the chassis, so MuJoCo's parent-child filter does
         not keep them from colliding with it where the paddles meet the front bumper. -->
    <exclude body1="chassis" body2="paddle_left"/>
    <exclude body1="chassis" body2="paddle_right"/>
  </contact>

  <actuator>
    <!-- Wheel velocity servos: ctrl is wheel speed in rad/s (12.3 rad/s = 1.2 m/s); the
         torque limit gives the base a realistic ~2 m/s^2 of acceleration at most. -->
    <velocity name="wheel_left" joint="wheel_left" kv="4" ctrlrange="-12.5 12.5"
              forcelimited="true" forcerange="-2 2"/>
    <velocity name="wheel_right" joint="wheel_right" kv="4" ctrlrange="-12.5 12.5"
              forcelimited="true" forcerange="-2 2"/>
    <!-- Gripper servos: ctrl is a joint position; the controller ramps it so the paddles
         and the lift move at motor speed, and the force limit sets the squeeze. -->
    <position name="lift" joint="lift" kp="2000" ctrlrange="0 0.07" forcelimited="true"
              forcerange="-60 60"/>
    <position name="paddle_left" joint="paddle_left" kp="600" ctrlrange="0 0.165"
              forcelimited="true" forcerange="-15 15"/>
    <position name="paddle_right" joint="paddle_right" kp="600" ctrlrange="0 0.165"
              forcelimited="true" forcerange="-15 15"/>
  </actuator>
</mujoco>
