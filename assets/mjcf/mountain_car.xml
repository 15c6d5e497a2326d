<!-- Mountain car with Gymnasium MountainCarContinuous-v0's constants, in gym units: a car of
     mass 1 on a slider along the track coordinate x, engine force 0.0015 at |ctrl| = 1,
     dt = 1, semi-implicit Euler. The hill's pull -0.0025 cos(3x) per unit mass is applied
     by the environment as a generalised force scaled by the car's mass (gravity acts on
     mass; the engine does not), so a heavier car accelerates less. -->
<mujoco model="mountain_car">
  <compiler angle="radian"/>
  <option timestep="1.0" integrator="Euler" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="car" pos="0 0 0">
      <joint name="track" type="slide" axis="1 0 0"/>
      <geom name="car" type="box" size="0.05 0.03 0.02" mass="1.0" contype="0" conaffinity="0" rgba="0.2 0.6 0.3 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="engine" joint="track" gear="0.0015" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
