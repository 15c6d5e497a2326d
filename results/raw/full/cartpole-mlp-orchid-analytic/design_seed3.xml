<mujoco model="cartpole">
  <compiler angle="radian" />
  <option timestep="0.02" integrator="Euler" gravity="0 0 -9.8">
    <flag contact="disable" />
  </option>
  <worldbody>
    <geom name="rail" type="box" pos="0 0 0" size="2.4 0.01 0.01" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1" />
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" />
      <geom name="cart" type="box" size="0.2 0.1 0.05" mass="1.2650904655456543" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1" />
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0" />
        <inertial pos="0 0 0.51566207408905029" mass="0.10313241481781006" diaginertia="0.0091411904106516763 0.0091411904106516763 1.0313241481791319e-06" quat="1 0 0 0" />
        <geom name="pole" type="cylinder" pos="0 0 0.51566207408905029" size="0.02 0.51566207408905029" mass="0" contype="0" conaffinity="0" rgba="0.9 0.6 0.2 1" quat="1 0 0 0" />
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="10" ctrllimited="true" ctrlrange="-1 1" />
  </actuator>
</mujoco>