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
        <geom name="bthigh" pos="0.061927892401046541 0 -0.080783003241314905" size="0.045999999999999999 0.08998896540385648" type="capsule" mass="1.060154089322588" quat="-0.32328956686350335 -0 -0.94630008768741447 -0" />
        <body name="bshin" pos="0.088268956794473233 0 -0.15727105107675846">
          <joint axis="0 1 0" damping="4.5" name="bshin" pos="0 0 0" range="-.785 .785" stiffness="180" type="hinge" />
          <geom name="bshin" pos="-0.20513501948389218 0 -0.1022064897344698" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.21963417318121928" type="capsule" mass="2.1992960823454411" quat="0.52761993154840692 -0 -0.84948055176846426 -0" />
          <body name="bfoot" pos="-0.40755549210387915 0 -0.20307075179481232">
            <joint axis="0 1 0" damping="3" name="bfoot" pos="0 0 0" range="-.4 .785" stiffness="120" type="hinge" />
            <geom name="bfoot" pos="0.03687821974941962 0 -0.12185281860882842" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.1178845025287427" type="capsule" mass="1.3052613192902081" quat="0.99090133120454793 -0 -0.13459031100734831 -0" />
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint axis="0 1 0" damping="4.5" name="fthigh" pos="0 0 0" range="-1 .7" stiffness="180" type="hinge" />
        <geom name="fthigh" pos="-0.12017604841839208 0 -0.20763428815423701" size="0.045999999999999999 0.22967895843949426" type="capsule" mass="2.2875557017696146" quat="0.96638997813451322 0 0.25708055189215512 0" />
        <body name="fshin" pos="-0.23821390261439687 0 -0.4115341425592885">
          <joint axis="0 1 0" damping="3" name="fshin" pos="0 0 0" range="-1.2 .87" stiffness="120" type="hinge" />
          <geom name="fshin" pos="0.087139898537113847 0 -0.12236179996041971" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.14345032006994368" type="capsule" mass="1.5298982098195884" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
          <body name="ffoot" pos="0.17328593989084257 0 -0.24327088290391091">
            <joint axis="0 1 0" damping="1.5" name="ffoot" pos="0 0 0" range="-.5 .5" stiffness="60" type="hinge" />
            <geom name="ffoot" pos="0.068310723310921376 0 -0.10407318978703281" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.10474151689321362" type="capsule" mass="1.1897790187269814" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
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