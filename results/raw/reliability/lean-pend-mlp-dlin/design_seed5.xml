<mujoco model="pendulum">
  <compiler angle="radian" />
  <option timestep="0.05" integrator="Euler" gravity="0 0 -10">
    <flag contact="disable" />
  </option>
  <worldbody>
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0" />
      <inertial pos="0 0 0.41789519786834717" mass="0.45442032814025879" diaginertia="0.026452844679496237 0.026452844679496237 4.5442032814071323e-07" quat="1 0 0 0" />
      <geom name="pole" type="capsule" pos="0 0 0.41789519786834717" size="0.040000000000000001 0.41789519786834717" mass="0" contype="0" conaffinity="0" rgba="0.8 0.3 0.3 1" quat="1 0 0 0" />
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="2" ctrllimited="true" ctrlrange="-1 1" />
  </actuator>
</mujoco>