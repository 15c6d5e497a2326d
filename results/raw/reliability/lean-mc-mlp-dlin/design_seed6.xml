<mujoco model="mountain_car">
  <compiler angle="radian" />
  <option timestep="1.0" integrator="Euler" gravity="0 0 0">
    <flag contact="disable" />
  </option>
  <worldbody>
    <body name="car" pos="0 0 0">
      <joint name="track" type="slide" axis="1 0 0" />
      <geom name="car" type="box" size="0.05 0.03 0.02" mass="0.71411466598510742" contype="0" conaffinity="0" rgba="0.2 0.6 0.3 1" />
    </body>
  </worldbody>
  <actuator>
    <motor name="engine" joint="track" gear="0.0015" ctrllimited="true" ctrlrange="-1 1" />
  </actuator>
</mujoco>