<!--
  MO-Swimmer-v2 (diffmorl model file).

  PGMORL's swimmer: three capsule links in a viscous medium (density 4000, viscosity 0.1),
  motor gear 300 (stock 150), RK4, timestep 0.01. The published file's
  `collision="predefined"` (with no pairs defined: no contacts at all) is not accepted by
  MuJoCo 3; contacts are disabled instead, which is the same physics. Joints (qpos
  order): slider1 (x), slider2 (y), rot, rot2, rot3.
-->
<mujoco model="diffmorl-swimmer">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.01" integrator="RK4" density="4000" viscosity="0.1">
    <flag contact="disable"/>
  </option>
  <default>
    <joint armature="0.1"/>
    <geom contype="1" conaffinity="1" condim="1" density="1000" rgba="0.8 0.6 .4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="300"/>
  </default>
  <worldbody>
    <light directional="true" pos="0 0 1.3" dir="0 0 -1.3" diffuse="1 1 1" specular=".1 .1 .1" cutoff="100" exponent="1"/>
    <geom name="floor" type="plane" pos="0 0 -0.1" size="40 40 0.1" condim="3" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 0">
      <camera name="track" mode="trackcom" pos="0 -3 3" xyaxes="1 0 0 0 1 1"/>
      <geom type="capsule" pos="1 0 0" quat="0.707107 0 0.707107 0" size="0.1 0.5"/>
      <joint name="slider1" type="slide" axis="1 0 0" pos="0 0 0"/>
      <joint name="slider2" type="slide" axis="0 1 0" pos="0 0 0"/>
      <joint name="rot" type="hinge" axis="0 0 1" pos="0 0 0"/>
      <body name="mid" pos="0.5 0 0">
        <geom type="capsule" pos="-0.5 0 0" quat="0.707107 0 0.707107 0" size="0.1 0.5"/>
        <joint name="rot2" type="hinge" axis="0 0 1" pos="0 0 0" limited="true" range="-100 100"/>
        <body name="back" pos="-1 0 0">
          <geom type="capsule" pos="-0.5 0 0" quat="0.707107 0 0.707107 0" size="0.1 0.5"/>
          <joint name="rot3" type="hinge" axis="0 0 1" pos="0 0 0" limited="true" range="-100 100"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="rot2"/>
    <motor joint="rot3"/>
  </actuator>
</mujoco>
