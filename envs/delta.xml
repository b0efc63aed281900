<!--
  Delta haptic device for haptic_gym (issue 3).

  Three R-(U)-(S) legs at 0, 120, 240 degrees hang below a horizontal base: an actuated base
  hinge (torque motor behind a capstan), an upper arm, a two-hinge (universal) elbow, a forearm
  whose end is tied to the platform by an <equality><connect> (a ball joint). The platform only
  translates (three world-aligned slide joints), as the parallelogram forearms of a real Delta
  guarantee. 3 slides + 9 hinges - 9 equality rows = 3 DoF.

  Geometry, masses and the actuator figures are documented (with sources and assumptions) in
  haptic_gym/device/model.py; this file is the single source of truth for the numbers: the
  closed-form kinematics reads R, r, L_a, L_b back from the compiled model.

  The virtual wall is drawn (geom "wall", moved at run time) but never collides: every geom has
  contype = conaffinity = 0 and contacts are disabled; the wall force comes from the haptic loop.
  The operator's hand is the body "hand" (its mass rides on the handle; gravity-compensated, as
  the operator carries their own arm) plus the stiffness and damping of the platform slides,
  whose spring reference (qpos_spring) is the hand target. timestep, integrator, slide
  stiffness/damping, joint friction, gravity compensation and the torque ranges are overwritten
  at run time by haptic_gym (defaults: RK4, one 0.2 ms step per tick, from the convergence study).
-->
<mujoco model="delta_haptic">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.0002" integrator="RK4" solver="Newton" iterations="10" ls_iterations="10"
          tolerance="1e-10" jacobian="dense" gravity="0 0 -9.81">
    <flag contact="disable" autoreset="disable" island="disable" eulerdamp="disable"/>
  </option>
  <size memory="1M"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" density="0"/>
    <equality solref="0.0004 1" solimp="0.99 0.999 0.0001 0.5 2"/>
    <default class="actuated">
      <!-- armature: motor rotor inertia reflected through the capstan (1.4e-5 kg m^2 x 10^2);
           damping: bearing + capstan viscous loss; range: mechanical stops; friction rows (used
           when the sensing options add Coulomb friction) as stiff as the loop closures, so a
           torque below the friction level creeps less than a tenth of an encoder count per s -->
      <joint type="hinge" axis="0 1 0" range="-50 95" armature="0.0014" damping="0.005"
             solreffriction="0.0004 1" solimpfriction="0.99 0.999 0.0001 0.5 2"/>
    </default>
    <default class="elbow">
      <joint type="hinge" damping="0.0001"/>
    </default>
    <default class="upper_arm">
      <geom type="capsule" size="0.008" mass="0.08" rgba="0.75 0.75 0.78 1"/>
    </default>
    <default class="capstan">
      <geom type="cylinder" size="0.035 0.004" mass="0.0" rgba="0.35 0.35 0.38 1"/>
    </default>
    <default class="forearm">
      <geom type="capsule" size="0.005" mass="0.04" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="slide">
      <joint type="slide" stiffness="0" damping="0" armature="0"/>
    </default>
    <site size="0.003" rgba="1 0.5 0 1" group="3"/>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>

  <worldbody>
    <light pos="0.3 -0.3 0.4" dir="-0.5 0.5 -1" diffuse="0.8 0.8 0.8" castshadow="false"/>
    <light pos="-0.3 0.3 0.4" dir="0.5 -0.5 -1" diffuse="0.4 0.4 0.4" castshadow="false"/>
    <!-- "front": 25 degrees above the horizon, 60 degrees round from -y, 0.65 m from the middle
         of the scene; at 480x480 (fovy 45) it frames the whole device and the wall plate, with
         about 6% margin, for every handle position of the target box and wall heights -0.27 to
         -0.11 m (tests/test_video.py projects their outlines into the frame) -->
    <camera name="front" pos="0.305 -0.528 0.163" xyaxes="0.8660 0.5 0 -0.2113 0.3660 0.9063"
            fovy="45"/>
    <geom name="floor" type="plane" pos="0 0 -0.32" size="0.4 0.4 0.01" material="grid"/>
    <geom name="base" type="cylinder" pos="0 0 0.006" size="0.11 0.006" rgba="0.3 0.3 0.35 1"/>
    <geom name="wall" type="box" pos="0 0 -0.17" size="0.12 0.12 0.0005"
          rgba="0.2 0.6 1.0 0.35"/>
    <body name="hand_target" mocap="true" pos="0 0 -0.15">
      <geom name="hand_target" type="sphere" size="0.006" rgba="1 0.2 0.2 0.6"/>
    </body>
    <body name="upper_0" pos="0.09 0 0" euler="0 0 0">
      <joint name="base_0" class="actuated"/>
      <geom name="upper_0" class="upper_arm" fromto="0 0 0 0.12 0 0"/>
      <geom name="capstan_0" class="capstan" pos="0 0 0" zaxis="0 1 0"/>
      <body name="fore_0" pos="0.12 0 0">
        <joint name="elbow_0_a" class="elbow" axis="0 1 0"/>
        <joint name="elbow_0_b" class="elbow" axis="1 0 0"/>
        <geom name="fore_0" class="forearm" fromto="0 0 0 0 0 -0.2"/>
        <site name="fore_end_0" pos="0 0 -0.2"/>
      </body>
    </body>
    <body name="upper_1" pos="-0.045 0.077942286341 0" euler="0 0 120">
      <joint name="base_1" class="actuated"/>
      <geom name="upper_1" class="upper_arm" fromto="0 0 0 0.12 0 0"/>
      <geom name="capstan_1" class="capstan" pos="0 0 0" zaxis="0 1 0"/>
      <body name="fore_1" pos="0.12 0 0">
        <joint name="elbow_1_a" class="elbow" axis="0 1 0"/>
        <joint name="elbow_1_b" class="elbow" axis="1 0 0"/>
        <geom name="fore_1" class="forearm" fromto="0 0 0 0 0 -0.2"/>
        <site name="fore_end_1" pos="0 0 -0.2"/>
      </body>
    </body>
    <body name="upper_2" pos="-0.045 -0.077942286341 0" euler="0 0 240">
      <joint name="base_2" class="actuated"/>
      <geom name="upper_2" class="upper_arm" fromto="0 0 0 0.12 0 0"/>
      <geom name="capstan_2" class="capstan" pos="0 0 0" zaxis="0 1 0"/>
      <body name="fore_2" pos="0.12 0 0">
        <joint name="elbow_2_a" class="elbow" axis="0 1 0"/>
        <joint name="elbow_2_b" class="elbow" axis="1 0 0"/>
        <geom name="fore_2" class="forearm" fromto="0 0 0 0 0 -0.2"/>
        <site name="fore_end_2" pos="0 0 -0.2"/>
      </body>
    </body>
    <body name="platform" pos="0 0 -0.15">
      <joint name="slide_x" class="slide" axis="1 0 0"/>
      <joint name="slide_y" class="slide" axis="0 1 0"/>
      <joint name="slide_z" class="slide" axis="0 0 1"/>
      <geom name="platform" type="cylinder" size="0.035 0.004" mass="0.05"
            rgba="0.75 0.75 0.78 1"/>
      <geom name="handle" type="capsule" fromto="0 0 -0.004 0 0 -0.05" size="0.008" mass="0.02"
            rgba="0.9 0.5 0.1 1"/>
      <site name="handle" pos="0 0 0"/>
      <site name="attach_0" pos="0.03 0 0"/>
      <site name="attach_1" pos="-0.015 0.025980762114 0"/>
      <site name="attach_2" pos="-0.015 -0.025980762114 0"/>
      <body name="hand" pos="0 0 -0.03" gravcomp="1">
        <inertial pos="0 0 0" mass="0.5" diaginertia="1e-4 1e-4 1e-4"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <connect name="loop_0" site1="fore_end_0" site2="attach_0"/>
    <connect name="loop_1" site1="fore_end_1" site2="attach_1"/>
    <connect name="loop_2" site1="fore_end_2" site2="attach_2"/>
  </equality>

  <actuator>
    <motor name="motor_0" joint="base_0" gear="1" ctrlrange="-2.24 2.24"/>
    <motor name="motor_1" joint="base_1" gear="1" ctrlrange="-2.24 2.24"/>
    <motor name="motor_2" joint="base_2" gear="1" ctrlrange="-2.24 2.24"/>
  </actuator>
</mujoco>
