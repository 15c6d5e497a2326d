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
        <geom name="bthigh" pos="0.079764460192511044 0 -0.10384088877856595" size="0.045999999999999999 0.11576132500602582" type="capsule" mass="1.2866057845717749" quat="-0.32328956686350335 -0 -0.94630008768741447 -0" />
        <body name="bshin" pos="0.12187454617673837 0 -0.20071404091917294">
          <joint axis="0 1 0" damping="4.5" name="bshin" pos="0 0 0" range="-.785 .785" stiffness="180" type="hinge" />
          <geom name="bshin" pos="-0.097775583934682886 0 -0.049121826732731397" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.10485896336462638" type="capsule" mass="1.1908109751703571" quat="0.52761993154840692 -0 -0.84948055176846426 -0" />
          <body name="bfoot" pos="-0.19731089953320108 0 -0.099113765737107229">
            <joint axis="0 1 0" damping="3" name="bfoot" pos="0 0 0" range="-.4 .785" stiffness="120" type="hinge" />
            <geom name="bfoot" pos="0.056048216679010276 0 -0.19111906391352584" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.18445199481908894" type="capsule" mass="1.8901639712137523" quat="0.99090133120454793 -0 -0.13459031100734831 -0" />
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint axis="0 1 0" damping="4.5" name="fthigh" pos="0 0 0" range="-1 .7" stiffness="180" type="hinge" />
        <geom name="fthigh" pos="-0.098179834066047814 0 -0.1692171021139523" size="0.045999999999999999 0.18729676294525915" type="capsule" mass="1.9151598417784277" quat="0.96638997813451322 0 0.25708055189215512 0" />
        <body name="fshin" pos="-0.1951588171227569 0 -0.3363368743922589">
          <joint axis="0 1 0" damping="3" name="fshin" pos="0 0 0" range="-1.2 .87" stiffness="120" type="hinge" />
          <geom name="fshin" pos="0.095776811646836296 0 -0.13498634084816674" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.15805992452830106" type="capsule" mass="1.658267119286327" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
          <body name="ffoot" pos="0.19017205619725508 0 -0.26795325067088355">
            <joint axis="0 1 0" damping="1.5" name="ffoot" pos="0 0 0" range="-.5 .5" stiffness="60" type="hinge" />
            <geom name="ffoot" pos="0.067071807290712118 0 -0.10226227126152282" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.10289507818467269" type="capsule" mass="1.1735550802837349" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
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