<!-- UR5 reacher of the HAC benchmark, written for sb3-hits (SPEC 3.4). The first three joints of a UR5
     (shoulder pan, shoulder lift, elbow) with the arm's published kinematic offsets and link inertias;
     links are capsules. Each joint is driven by a velocity servo: force = 10 ctrl - 10 qdot, clamped to
     +-150, on top of joint damping 10. At qpos = 0 the arm points horizontally along +x; negative
     shoulder-lift angles raise it. As in HAC's UR5 task the links collide with the floor and with each other
     (MuJoCo skips parent-child pairs), so the arm cannot swing through the floor or spin its elbow freely. -->
<mujoco model="ur5_reacher">
  <compiler angle="radian"/>
  <option timestep="0.002" gravity="0 0 -9.81" impratio="5" cone="elliptic"/>
  <visual>
    <global offwidth="800" offheight="800"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.55 0.55 0.55"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.5 0.58" rgb2="0.1 0.11 0.13" width="256"
             height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.38" rgb2="0.26 0.28 0.32" width="256"
             height="256"/>
    <material name="grid" texture="grid" texrepeat="6 6"/>
  </asset>
  <default>
    <joint type="hinge" damping="10"/>
    <geom condim="4" solref="0.01 1" solimp="0.99 0.99 0.01" rgba="0.7 0.72 0.75 1"/>
    <velocity kv="10" ctrllimited="true" forcelimited="true" forcerange="-150 150"/>
  </default>
  <worldbody>
    <!-- No shadows: they cost most of the frame time with software OpenGL. -->
    <light name="top" pos="0 0 3" dir="0 0 -1" castshadow="false"/>
    <camera name="main" pos="1.55 -1.55 1.2" xyaxes="0.707 0.707 0 -0.33 0.33 0.88"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.05" material="grid"/>
    <geom name="base" type="cylinder" pos="0 0 0.04" size="0.075 0.04" rgba="0.25 0.25 0.28 1"/>
    <body name="shoulder_link" pos="0 0 0.089159">
      <inertial pos="0 0 0" mass="3.7" diaginertia="0.010267495893 0.010267495893 0.00666"/>
      <joint name="shoulder_pan" axis="0 0 1"/>
      <geom name="shoulder_column" type="cylinder" fromto="0 0 -0.05 0 0 0.06" size="0.06"
            rgba="0.35 0.55 0.8 1"/>
      <geom name="shoulder_housing" type="capsule" fromto="0 0 0 0 0.135 0" size="0.055"
            rgba="0.35 0.55 0.8 1"/>
      <!-- Rotated 90 deg about y so that the upper arm's local z axis is horizontal at lift = 0. -->
      <body name="upper_arm_link" pos="0 0.13585 0" quat="0.707107 0 0.707107 0">
        <inertial pos="0 0 0.28" mass="8.393" diaginertia="0.22689067591 0.22689067591 0.0151074"/>
        <joint name="shoulder_lift" axis="0 1 0"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 0.425" size="0.045"/>
        <body name="forearm_link" pos="0 -0.1197 0.425">
          <inertial pos="0 0 0.25" mass="2.275" diaginertia="0.049443313556 0.049443313556 0.004095"/>
          <joint name="elbow" axis="0 1 0"/>
          <geom name="elbow_housing" type="capsule" fromto="0 0 0 0 0.1197 0" size="0.045"
                rgba="0.35 0.55 0.8 1"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 0 0 0.39225" size="0.035"/>
          <geom name="wrist" type="sphere" pos="0 0 0.39225" size="0.045" rgba="0.35 0.55 0.8 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- The shoulder turns on its mount: the world's geoms are not its parent in MuJoCo's contact filter. -->
    <exclude body1="world" body2="shoulder_link"/>
  </contact>
  <actuator>
    <velocity name="shoulder_pan" joint="shoulder_pan" ctrlrange="-3.15 3.15"/>
    <velocity name="shoulder_lift" joint="shoulder_lift" ctrlrange="-5 5"/>
    <velocity name="elbow" joint="elbow" ctrlrange="-3.15 3.15"/>
  </actuator>
</mujoco>
