<mujoco model="pendulum">
  <compiler angle="radian" />
  <option timestep="0.05" integrator="Euler" gravity="0 0 -10">
    <flag contact="disable" />
  </option>
  <worldbody>
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0" />
      <inertial pos="0 0 0.5492241382598877" mass="0.94079554080963135" diaginertia="0.094596001963052539 0.094596001963052539 9.4079554081057218e-07" quat="1 0 0 0" />
      <geom name="pole" type="capsule" pos="0 0 0.5492241382598877" size="0.040000000000000001 0.5492241382598877" mass="0" contype="0" conaffinity="0" rgba="0.8 0.3 0.3 1" quat="1 0 0 0" />
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="2" ctrllimited="true" ctrlrange="-1 1" />
  </actuator>
</mujoco>