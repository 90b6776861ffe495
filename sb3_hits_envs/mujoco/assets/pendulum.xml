<!-- Pendulum of the HAC benchmark, written for sb3-hits (SPEC 3.4): a massless pole of length 0.5 with a
     point mass of 1 at its tip on a hinge about y. qpos = 0 is upright; positive angles tilt towards +x. -->
<mujoco model="pendulum_hac">
  <compiler angle="radian"/>
  <option timestep="0.002" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="800" offheight="800"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <!-- No shadows: they cost most of the frame time with software OpenGL. -->
    <light name="top" pos="0 -1.5 2" dir="0 0.6 -1" castshadow="false"/>
    <camera name="main" pos="0 -2.2 0" xyaxes="1 0 0 0 0 1"/>
    <geom name="backdrop" type="box" pos="0 0.2 0" size="2 0.01 2" rgba="0.25 0.27 0.32 1"/>
    <geom name="axle" type="cylinder" fromto="0 0.15 0 0 -0.05 0" size="0.025" rgba="0.7 0.7 0.7 1"/>
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.1"/>
      <!-- Point mass at the tip; the tiny inertia only keeps the body's inertia positive definite. -->
      <inertial pos="0 0 0.5" mass="1" diaginertia="1e-6 1e-6 1e-6"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 0.5" size="0.015" rgba="0.2 0.35 0.75 1"/>
      <geom name="bob" type="sphere" pos="0 0 0.5" size="0.05" rgba="0.75 0.2 0.2 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
