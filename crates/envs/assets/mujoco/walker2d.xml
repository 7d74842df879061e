<!--
  MO-Walker2d-v2 (diffmorl model file).

  PGMORL's walker, which differs from stock Gym's in joint damping 3 (stock 0.1) and geom
  density 1500 (stock 1000); gears 100, actuator range ±1, RK4, timestep 0.002. Written
  in local coordinates (MuJoCo 3 no longer accepts the published file's global ones);
  the torso starts 1.25 m up and the rootz slide has ref 1.25, so qpos[1] is the torso
  height. Joints (qpos order): rootx, rootz (slides), rooty, then right thigh, leg, foot
  and left thigh, leg, foot.
-->
<mujoco model="diffmorl-walker2d">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>
  <default>
    <joint limited="true" armature="0.01" damping="3"/>
    <geom contype="1" conaffinity="0" condim="3" density="1500" friction="0.9 0.1 0.1" rgba="0.8 0.6 .4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="100"/>
  </default>
  <worldbody>
    <light directional="true" pos="0 0 1.3" dir="0 0 -1" diffuse="1 1 1" specular=".1 .1 .1" cutoff="100" exponent="1"/>
    <geom name="floor" type="plane" size="40 40 40" conaffinity="1" condim="3" friction=".7 .1 .1" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 1.25">
      <camera name="track" mode="trackcom" pos="0 -3 -0.25" xyaxes="1 0 0 0 0 1"/>
      <joint name="rootx" type="slide" axis="1 0 0" pos="0 0 -1.25" limited="false" armature="0" damping="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" pos="0 0 -1.25" ref="1.25" limited="false" armature="0" damping="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" pos="0 0 0" limited="false" armature="0" damping="0"/>
      <geom name="torso_geom" type="capsule" size="0.05 0.2"/>
      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh_joint" type="hinge" axis="0 -1 0" pos="0 0 0" range="-150 0"/>
        <geom name="thigh_geom" type="capsule" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="leg" pos="0 0 -0.7">
          <joint name="leg_joint" type="hinge" axis="0 -1 0" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_geom" type="capsule" size="0.04 0.25"/>
          <body name="foot" pos="0.1 0 -0.25">
            <joint name="foot_joint" type="hinge" axis="0 -1 0" pos="-0.1 0 0" range="-45 45"/>
            <geom name="foot_geom" type="capsule" size="0.06 0.1" quat="0.707107 0 -0.707107 0"/>
          </body>
        </body>
      </body>
      <body name="thigh_left" pos="0 0 -0.2">
        <joint name="thigh_left_joint" type="hinge" axis="0 -1 0" pos="0 0 0" range="-150 0"/>
        <geom name="thigh_left_geom" type="capsule" pos="0 0 -0.225" size="0.05 0.225" rgba=".7 .3 .6 1"/>
        <body name="leg_left" pos="0 0 -0.7">
          <joint name="leg_left_joint" type="hinge" axis="0 -1 0" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_left_geom" type="capsule" size="0.04 0.25" rgba=".7 .3 .6 1"/>
          <body name="foot_left" pos="0.1 0 -0.25">
            <joint name="foot_left_joint" type="hinge" axis="0 -1 0" pos="-0.1 0 0" range="-45 45"/>
            <geom name="foot_left_geom" type="capsule" size="0.06 0.1" quat="0.707107 0 -0.707107 0" friction="1.9 0.1 0.1" rgba=".7 .3 .6 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="thigh_joint"/>
    <motor joint="leg_joint"/>
    <motor joint="foot_joint"/>
    <motor joint="thigh_left_joint"/>
    <motor joint="leg_left_joint"/>
    <motor joint="foot_left_joint"/>
  </actuator>
</mujoco>
