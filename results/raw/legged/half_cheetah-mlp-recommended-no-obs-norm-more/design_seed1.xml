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
        <geom name="bthigh" pos="0.10233107970868111 0 -0.13301345918841509" size="0.045999999999999999 0.14836821664435904" type="capsule" mass="1.5731098533604766" quat="-0.32328956686350335 -0 -0.94630008768741447 -0" />
        <body name="bshin" pos="0.16439194964093679 0 -0.25567760980083581">
          <joint axis="0 1 0" damping="4.5" name="bshin" pos="0 0 0" range="-.785 .785" stiffness="180" type="hinge" />
          <geom name="bshin" pos="-0.10304532419054861 0 -0.051727488584046771" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.11049270706355541" type="capsule" mass="1.2403124888429551" quat="0.52761993154840692 -0 -0.84948055176846426 -0" />
          <body name="bfoot" pos="-0.20763075998496322 0 -0.10421649668482777">
            <joint axis="0 1 0" damping="3" name="bfoot" pos="0 0 0" range="-.4 .785" stiffness="120" type="hinge" />
            <geom name="bfoot" pos="0.020211340997957981 0 -0.061630998214043248" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.060009046060646679" type="capsule" mass="0.79673220388015908" quat="0.99090133120454793 -0 -0.13459031100734831 -0" />
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint axis="0 1 0" damping="4.5" name="fthigh" pos="0 0 0" range="-1 .7" stiffness="180" type="hinge" />
        <geom name="fthigh" pos="-0.10620469387159359 0 -0.18323281077902079" size="0.045999999999999999 0.20275902257068526" type="capsule" mass="2.0510207004118794" quat="0.96638997813451322 0 0.25708055189215512 0" />
        <body name="fshin" pos="-0.21086656662236003 0 -0.36377102852142751">
          <joint axis="0 1 0" damping="3" name="fshin" pos="0 0 0" range="-1.2 .87" stiffness="120" type="hinge" />
          <geom name="fshin" pos="0.096280235799118929 0 -0.13572219389121951" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.15891148198247459" type="capsule" mass="1.6657494232769732" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
          <body name="ffoot" pos="0.19115630585670024 0 -0.26939192440900755">
            <joint axis="0 1 0" damping="1.5" name="ffoot" pos="0 0 0" range="-.5 .5" stiffness="60" type="hinge" />
            <geom name="ffoot" pos="0.095379192497381471 0 -0.14363906149049005" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.14508345167454437" type="capsule" mass="1.5442479017428585" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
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