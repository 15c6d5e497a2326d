<!-- Pendulum with Gymnasium Pendulum-v1's constants: a uniform rod of mass 1 kg and length 1 m
     on a pivot (I = m l^2 / 3 about the pivot), g = 10, dt = 0.05 s, torque 2 N m at |ctrl| = 1,
     semi-implicit Euler. theta = 0 is upright. Explicit thin-rod inertial, so the dynamics
     equal gym's theta'' = 3 g / (2 l) sin(theta) + 3 u / (m l^2). -->
<mujoco model="pendulum">
  <compiler angle="radian"/>
  <option timestep="0.05" integrator="Euler" gravity="0 0 -10">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0.5" mass="1.0" diaginertia="0.0833333333333333 0.0833333333333333 1e-6"/>
      <geom name="pole" type="capsule" pos="0 0 0.5" size="0.04 0.5" mass="0" contype="0" conaffinity="0" rgba="0.8 0.3 0.3 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="2" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
