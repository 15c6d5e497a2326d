<mujoco model="cheetah">
  <compiler angle="radian" coordinate="local" inertiafromgeom="true" />
  <default>
    <joint armature=".1" damping=".01" limited="true" solimplimit="0 .8 .03" solreflimit=".02 1" stiffness="8" />
    <geom density="660.8849500774735" conaffinity="0" condim="3" contype="1" friction=".4 .1 .1" rgba="0.8 0.6 .4 1" solimp="0.0 0.8 0.01" solref="0.02 1" />
    <motor ctrllimited="true" ctrlrange="-1 1" />
  </default>
  <size nstack="300000" nuser_geom="1" />
  <option gravity="0 0 -9.81" timestep="0.01" iterations="2" ls_iterations="50" />
  <asset>
    <texture builtin="gradient" height="100" rgb1="1 1 1" rgb2="0 0 0" type="skybox" width="100" />
    <texture builtin="flat" height="1278" mark="cross" markrgb="1 1 1" name="texgeom" random="0.01" rgb1="0.8 0.6 0.4" rgb2="0.8 0.6 0.4" type="cube" width="127" />
    <texture builtin="checker" height="100" name="texplane" rgb1="0 0 0" rgb2="0.8 0.8 0.8" type="2d" width="100" />
    <material name="MatPlane" reflectance="0.5" shininess="1" specular="1" texrepeat="60 60" texture="texplane" />
    <material name="geom" texture="texgeom" texuniform="true" />
  </asset>
  <worldbody>
    <light cutoff="100" diffuse="1 1 1" dir="-0 0 -1.3" directional="true" exponent="1" pos="0 0 1.3" specular=".1 .1 .1" />
    <geom conaffinity="1" condim="3" material="MatPlane" name="floor" pos="0 0 0" rgba="0.8 0.9 0.8 1" size="40 40 40" type="plane" />
    <body name="torso" pos="0 0 .7">
      <camera name="track" mode="trackcom" pos="0 -3 0.3" xyaxes="1 0 0 0 0 1" />
      <joint armature="0" axis="1 0 0" damping="0" limited="false" name="rootx" pos="0 0 0" stiffness="0" type="slide" />
      <joint armature="0" axis="0 0 1" damping="0" limited="false" name="rootz" pos="0 0 0" stiffness="0" type="slide" />
      <joint armature="0" axis="0 1 0" damping="0" limited="false" name="rooty" pos="0 0 0" stiffness="0" type="hinge" />
      <geom fromto="-.5 0 0 .5 0 0" name="torso" size="0.046" type="capsule" />
      <geom axisangle="0 1 0 .87" name="head" pos=".6 0 .1" size="0.046 .15" type="capsule" />
      
      <body name="bthigh" pos="-.5 0 0">
        <joint axis="0 1 0" damping="6" name="bthigh" pos="0 0 0" range="-.52 1.05" stiffness="240" type="hinge" />
        <geom name="bthigh" pos="0.057470169538381813 0 -0.075020366352546566" size="0.045999999999999999 0.08354792596361256" type="capsule" mass="1.003559182107056" quat="-0.32328956686350335 -0 -0.94630008768741447 -0" />
        <body name="bshin" pos="0.079870233124421985 0 -0.14641375995958988">
          <joint axis="0 1 0" damping="4.5" name="bshin" pos="0 0 0" range="-.785 .785" stiffness="180" type="hinge" />
          <geom name="bshin" pos="-0.15095123900473728 0 -0.075414920719767631" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.16170768780676242" type="capsule" mass="1.690318595791636" quat="0.52761993154840692 -0 -0.84948055176846426 -0" />
          <body name="bfoot" pos="-0.30144607757032926 0 -0.15060417088359454">
            <joint axis="0 1 0" damping="3" name="bfoot" pos="0 0 0" range="-.4 .785" stiffness="120" type="hinge" />
            <geom name="bfoot" pos="0.023398075444171391 0 -0.073145508658832376" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.07107492788936233" type="capsule" mass="0.89396380153833011" quat="0.99090133120454793 -0 -0.13459031100734831 -0" />
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint axis="0 1 0" damping="4.5" name="fthigh" pos="0 0 0" range="-1 .7" stiffness="180" type="hinge" />
        <geom name="fthigh" pos="-0.084737716522342202 0 -0.14573995635696541" size="0.045999999999999999 0.16139655827967309" type="capsule" mass="1.6875848217042406" quat="0.96638997813451322 0 0.25708055189215512 0" />
        <body name="fshin" pos="-0.16884740231463385 0 -0.29038303426889989">
          <joint axis="0 1 0" damping="3" name="fshin" pos="0 0 0" range="-1.2 .87" stiffness="120" type="hinge" />
          <geom name="fshin" pos="0.11616839037744464 0 -0.16479262883322099" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.19255290781422582" type="capsule" mass="1.9613435414639087" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
          <body name="ffoot" pos="0.23003983832520158 0 -0.32622782622629576">
            <joint axis="0 1 0" damping="1.5" name="ffoot" pos="0 0 0" range="-.5 .5" stiffness="60" type="hinge" />
            <geom name="ffoot" pos="0.061515947885790574 0 -0.094141294086813238" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.094614812454695552" type="capsule" mass="1.1007996073425133" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor gear="120" joint="bthigh" name="bthigh" />
    <motor gear="90" joint="bshin" name="bshin" />
    <motor gear="60" joint="bfoot" name="bfoot" />
    <motor gear="120" joint="fthigh" name="fthigh" />
    <motor gear="60" joint="fshin" name="fshin" />
    <motor gear="30" joint="ffoot" name="ffoot" />
  </actuator>
</mujoco>