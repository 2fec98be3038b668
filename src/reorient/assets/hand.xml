<!--
  The manipulation system of Yashima's section V: a three-fingered hand and a sphere.

  Frames: the world frame is the base (palm) frame {U}: z up, gravity 9.81 m/s^2 along -z.
  Finger i (i = 0, 1, 2) lies at azimuth 120*i deg. In each finger's own frame x is radial
  (outward), z is up and y = z x x is horizontal, tangential; joints 2 and 3 turn about +y,
  so a positive angle tilts the distal links outward (away from the vertical axis).

  Zero angles (qpos0): link 1 at its finger's azimuth, link 2 and the plate vertical.
  The initial grasp is the keyframe "init" (docs/model.md derives its numbers):
    sphere centre on the axis at z = 0.29774637809446836 m,
    q2 = -0.44763710848653626 rad (-25.648 deg, link 2 leans inward),
    q3 =  0.97123588408483510 rad ( 55.648 deg, the plate rises outward at 30 deg),
  so that each plate's face is tangent to the sphere at the plate's centre, 30 deg below the
  sphere's equator (contact normal at elevation -30 deg).

  Plate geoms f{i}_plate: local x along the link (0.15 m), y the width (0.07 m), z the plate
  normal; the face that touches the sphere is the +z face, at local z = +0.005 m.

  Joint ranges and torque limits are not in the paper; docs/model.md gives the reasons.
-->
<mujoco model="yashima_three_finger_hand">
  <compiler angle="degree" autolimits="true"/>
  <option gravity="0 0 -9.81"/>

  <default>
    <!-- MuJoCo combines the friction of a geom pair by max: 0.8 on every geom gives 0.8 on
         every contact. -->
    <geom friction="0.8 0.005 0.0001"/>
    <!-- Joint ranges [deg] (docs/model.md): joint 1 +-60 about its initial 0; joint 2
         [-70, 20] and joint 3 [10, 100], each about 45 deg either side of the initial grasp
         (-25.6 and 55.6). -->
    <joint type="hinge" limited="true"/>
    <motor gear="1"/>
  </default>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <worldbody>
    <light name="key" pos="0.4 -0.6 1.2" dir="-0.3 0.5 -1" directional="true"/>
    <light name="fill" pos="-0.5 0.5 1.0" dir="0.4 -0.4 -1" directional="true" diffuse="0.3 0.3 0.3"/>
    <!-- The palm: drawn only, it takes part in no collision. -->
    <geom name="palm" type="cylinder" pos="0 0 -0.025" size="0.17 0.01" contype="0"
          conaffinity="0" rgba="0.55 0.55 0.6 1"/>

    <!-- Finger 0, azimuth 0 deg. -->
    <body name="f0_link1" euler="0 0 0">
      <joint name="f0_j1" axis="0 0 1" range="-60 60"/>
      <inertial pos="0.07 0 0" mass="0.5" diaginertia="5.625e-05 8.4479e-04 8.4479e-04"/>
      <geom name="f0_link1" type="capsule" fromto="0 0 0 0.14 0 0" size="0.015" rgba="0.8 0.3 0.3 1"/>
      <body name="f0_link2" pos="0.14 0 0">
        <joint name="f0_j2" axis="0 1 0" range="-70 20"/>
        <inertial pos="0 0 0.1" mass="0.5" diaginertia="1.69479e-03 1.69479e-03 5.625e-05"/>
        <geom name="f0_link2" type="capsule" fromto="0 0 0 0 0 0.2" size="0.015" rgba="0.8 0.3 0.3 1"/>
        <body name="f0_link3" pos="0 0 0.2">
          <joint name="f0_j3" axis="0 1 0" range="10 100"/>
          <inertial pos="0 0 0.075" mass="0.5" diaginertia="1.141667e-03 9.41667e-04 2.08333e-04"/>
          <geom name="f0_plate" type="box" pos="0 0 0.075" euler="0 -90 0"
                size="0.075 0.035 0.005" rgba="0.95 0.55 0.45 1"/>
        </body>
      </body>
    </body>

    <!-- Finger 1, azimuth 120 deg. -->
    <body name="f1_link1" euler="0 0 120">
      <joint name="f1_j1" axis="0 0 1" range="-60 60"/>
      <inertial pos="0.07 0 0" mass="0.5" diaginertia="5.625e-05 8.4479e-04 8.4479e-04"/>
      <geom name="f1_link1" type="capsule" fromto="0 0 0 0.14 0 0" size="0.015" rgba="0.3 0.65 0.3 1"/>
      <body name="f1_link2" pos="0.14 0 0">
        <joint name="f1_j2" axis="0 1 0" range="-70 20"/>
        <inertial pos="0 0 0.1" mass="0.5" diaginertia="1.69479e-03 1.69479e-03 5.625e-05"/>
        <geom name="f1_link2" type="capsule" fromto="0 0 0 0 0 0.2" size="0.015" rgba="0.3 0.65 0.3 1"/>
        <body name="f1_link3" pos="0 0 0.2">
          <joint name="f1_j3" axis="0 1 0" range="10 100"/>
          <inertial pos="0 0 0.075" mass="0.5" diaginertia="1.141667e-03 9.41667e-04 2.08333e-04"/>
          <geom name="f1_plate" type="box" pos="0 0 0.075" euler="0 -90 0"
                size="0.075 0.035 0.005" rgba="0.5 0.85 0.5 1"/>
        </body>
      </body>
    </body>

    <!-- Finger 2, azimuth 240 deg. -->
    <body name="f2_link1" euler="0 0 240">
      <joint name="f2_j1" axis="0 0 1" range="-60 60"/>
      <inertial pos="0.07 0 0" mass="0.5" diaginertia="5.625e-05 8.4479e-04 8.4479e-04"/>
      <geom name="f2_link1" type="capsule" fromto="0 0 0 0.14 0 0" size="0.015" rgba="0.3 0.4 0.85 1"/>
      <body name="f2_link2" pos="0.14 0 0">
        <joint name="f2_j2" axis="0 1 0" range="-70 20"/>
        <inertial pos="0 0 0.1" mass="0.5" diaginertia="1.69479e-03 1.69479e-03 5.625e-05"/>
        <geom name="f2_link2" type="capsule" fromto="0 0 0 0 0 0.2" size="0.015" rgba="0.3 0.4 0.85 1"/>
        <body name="f2_link3" pos="0 0 0.2">
          <joint name="f2_j3" axis="0 1 0" range="10 100"/>
          <inertial pos="0 0 0.075" mass="0.5" diaginertia="1.141667e-03 9.41667e-04 2.08333e-04"/>
          <geom name="f2_plate" type="box" pos="0 0 0.075" euler="0 -90 0"
                size="0.075 0.035 0.005" rgba="0.5 0.6 0.95 1"/>
        </body>
      </body>
    </body>

    <!-- The object: a solid sphere, r = 0.1 m, m = 1 kg, I = 2/5 m r^2 = 0.004 kg m^2. Its body
         frame is its centre of mass (the paper's object frame {O}). -->
    <body name="object" pos="0 0 0.29774637809446836">
      <joint name="object_free" type="free" limited="false"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.004 0.004 0.004"/>
      <geom name="object_geom" type="sphere" size="0.1" rgba="0.9 0.8 0.3 1"/>
    </body>
  </worldbody>

  <contact>
    <!-- All three joint-1 hinges sit at the palm origin, so the link-1 capsules overlap there
         by construction. Parent-child pairs are excluded by MuJoCo's default filter. -->
    <exclude body1="f0_link1" body2="f1_link1"/>
    <exclude body1="f0_link1" body2="f2_link1"/>
    <exclude body1="f1_link1" body2="f2_link1"/>
  </contact>

  <actuator>
    <!-- Torque limits [N m] (docs/model.md): about 2.5 x the worst static grasp torque with the
         contact anywhere on the plate (joint 2: 1.27, joint 3: 1.17; joint 1 carries no
         gravity and at most 0.85 from full friction across the plate). -->
    <motor name="f0_m1" joint="f0_j1" ctrlrange="-2 2" forcerange="-2 2"/>
    <motor name="f0_m2" joint="f0_j2" ctrlrange="-3 3" forcerange="-3 3"/>
    <motor name="f0_m3" joint="f0_j3" ctrlrange="-3 3" forcerange="-3 3"/>
    <motor name="f1_m1" joint="f1_j1" ctrlrange="-2 2" forcerange="-2 2"/>
    <motor name="f1_m2" joint="f1_j2" ctrlrange="-3 3" forcerange="-3 3"/>
    <motor name="f1_m3" joint="f1_j3" ctrlrange="-3 3" forcerange="-3 3"/>
    <motor name="f2_m1" joint="f2_j1" ctrlrange="-2 2" forcerange="-2 2"/>
    <motor name="f2_m2" joint="f2_j2" ctrlrange="-3 3" forcerange="-3 3"/>
    <motor name="f2_m3" joint="f2_j3" ctrlrange="-3 3" forcerange="-3 3"/>
  </actuator>

  <keyframe>
    <key name="init"
         qpos="0 -0.44763710848653626 0.9712358840848351
               0 -0.44763710848653626 0.9712358840848351
               0 -0.44763710848653626 0.9712358840848351
               0 0 0.29774637809446836 1 0 0 0"/>
  </keyframe>
</mujoco>
