<!--
  MO-Hopper-v2 and MO-Hopper-v3 (diffmorl model file).

  PGMORL's hopper, which differs from stock Gym's: actuator ranges ±2, ±2, ±4 with gears
  200/200/300, joint damping 40 and armature 1, no joint limits; RK4, timestep 0.002.
  Written in local coordinates (MuJoCo 3 no longer accepts the published file's global
  ones); the torso starts 1.25 m up and the rootz slide has ref 1.25, so qpos[1] is the
  torso height. Joints (qpos order): rootx, rootz (slides), rooty, thigh, leg, foot.
-->
<mujoco model="diffmorl-hopper">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>
  <default>
    <joint limited="false" armature="1" damping="40"/>
    <geom contype="1" conaffinity="1" condim="1" margin="0.001" solref=".02 1" solimp=".8 .8 .01" friction="0.9 0.005 0.0001" rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-.4 .4"/>
  </default>
  <worldbody>
    <light directional="true" pos="0 0 1.3" dir="0 0 -1" diffuse="1 1 1" specular=".1 .1 .1" cutoff="100" exponent="1"/>
    <geom name="floor" type="plane" size="80 80 80" condim="3" density="1" friction="1 0.005 0.0001" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 1.25">
      <camera name="track" mode="trackcom" pos="0 -3 -0.25" xyaxes="1 0 0 0 0 1"/>
      <joint name="rootx" type="slide" axis="1 0 0" pos="0 0 -1.25" armature="0" damping="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" pos="0 0 -1.25" ref="1.25" armature="0" damping="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" pos="0 0 0" armature="0" damping="0"/>
      <geom name="torso_geom" type="capsule" size="0.05 0.2"/>
      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh_joint" type="hinge" axis="0 -1 0" pos="0 0 0"/>
        <geom name="thigh_geom" type="capsule" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="leg" pos="0 0 -0.7">
          <joint name="leg_joint" type="hinge" axis="0 -1 0" pos="0 0 0.25"/>
          <geom name="leg_geom" type="capsule" size="0.04 0.25"/>
          <body name="foot" pos="0.065 0 -0.25">
            <joint name="foot_joint" type="hinge" axis="0 -1 0" pos="-0.065 0 0"/>
            <geom name="foot_geom" type="capsule" size="0.06 0.195" quat="0.707107 0 -0.707107 0" friction="2 0.005 0.0001"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="thigh_joint" ctrlrange="-2 2" gear="200"/>
    <motor joint="leg_joint" ctrlrange="-2 2" gear="200"/>
    <motor joint="foot_joint" ctrlrange="-4 4" gear="300"/>
  </actuator>
</mujoco>
