<mujoco model="balancer">
  <compiler angle="radian" />
  <option timestep="0.02" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable" />
  </option>
  <worldbody>
    <geom name="floor" type="plane" size="3 0.5 0.1" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1" />
    <body name="axle" pos="0 0 0.035">
      <joint name="x" type="slide" axis="1 0 0" armature="0.03" />
      <geom name="wheels" type="cylinder" size="0.035 0.06" quat="0.7071067811865476 0.7071067811865476 0 0" mass="0.06" contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1" />
      <body name="chassis" pos="0 0 0">
        <joint name="pitch" type="hinge" axis="0 1 0" />
        <geom name="chassis" type="box" size="0.04 0.05 0.03" mass="0.53597790002822876" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1" />
        <body name="upright" pos="0 0 0.03">
          <geom name="upright" type="cylinder" pos="0 0 0.10444343835115433" size="0.0080000000000000002 0.10444343835115433" mass="0.044761473579066131" contype="0" conaffinity="0" rgba="0.9 0.6 0.2 1" quat="1 0 0 0" />
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="drive">
      <joint joint="x" coef="28.571428571428573" />
      <joint joint="pitch" coef="-1" />
    </fixed>
  </tendon>
  <actuator>
    <motor name="motor" tendon="drive" gear="0.2" ctrllimited="true" ctrlrange="-1 1" />
  </actuator>
</mujoco>