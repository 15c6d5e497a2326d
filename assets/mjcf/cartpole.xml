<!-- Cart-pole with Gymnasium CartPole-v1's constants: cart 1.0 kg on a frictionless
     slider, a uniform 0.1 kg pole of full length 1.0 m (gym's "length" 0.5 is the half length)
     on an unactuated hinge, 10 N at |ctrl| = 1, tau = 0.02 s, semi-implicit Euler.
     The pole's inertia is an explicit thin-rod inertial (I = m L^2 / 12 about its centre),
     so that the dynamics equal gym's equations exactly. -->
<mujoco model="cartpole">
  <compiler angle="radian"/>
  <option timestep="0.02" integrator="Euler" gravity="0 0 -9.8">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <geom name="rail" type="box" pos="0 0 0" size="2.4 0.01 0.01" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0"/>
      <geom name="cart" type="box" size="0.2 0.1 0.05" mass="1.0" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0.5" mass="0.1" diaginertia="0.00833333333333333 0.00833333333333333 1e-6"/>
        <geom name="pole" type="cylinder" pos="0 0 0.5" size="0.02 0.5" mass="0" contype="0" conaffinity="0" rgba="0.9 0.6 0.2 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="10" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
