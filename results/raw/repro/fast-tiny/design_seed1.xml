<mujoco model="fast">
  <compiler angle="radian" />
  <option timestep="0.05" integrator="Euler" gravity="0 0 0">
    <flag contact="disable" />
  </option>
  <worldbody>
    <body name="mass" pos="0 0 0">
      <joint name="rail" type="slide" axis="1 0 0" />
      <geom name="mass" type="sphere" size="0.05" mass="0.9983363151550293" contype="0" conaffinity="0" rgba="0.9 0.6 0.2 1" />
    </body>
  </worldbody>
  <actuator>
    <motor name="push" joint="rail" gear="2" ctrllimited="true" ctrlrange="-1 1" />
  </actuator>
</mujoco>