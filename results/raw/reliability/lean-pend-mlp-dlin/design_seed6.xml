<mujoco model="pendulum">
  <compiler angle="radian" />
  <option timestep="0.05" integrator="Euler" gravity="0 0 -10">
    <flag contact="disable" />
  </option>
  <worldbody>
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0" />
      <inertial pos="0 0 0.4142920970916748" mass="0.44386458396911621" diaginertia="0.025394737428146949 0.025394737428146949 4.4386458396956013e-07" quat="1 0 0 0" />
      <geom name="pole" type="capsule" pos="0 0 0.4142920970916748" size="0.040000000000000001 0.4142920970916748" mass="0" contype="0" conaffinity="0" rgba="0.8 0.3 0.3 1" quat="1 0 0 0" />
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="2" ctrllimited="true" ctrlrange="-1 1" />
  </actuator>
</mujoco>