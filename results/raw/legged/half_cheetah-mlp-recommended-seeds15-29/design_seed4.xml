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
        <geom name="bthigh" pos="0.06067524544830577 0 -0.079163667593752429" size="0.045999999999999999 0.088178994556435603" type="capsule" mass="1.0442505797845805" quat="-0.32328956686350335 -0 -0.94630008768741447 -0" />
        <body name="bshin" pos="0.085908864896361695 0 -0.15422008692937966">
          <joint axis="0 1 0" damping="4.5" name="bshin" pos="0 0 0" range="-.785 .785" stiffness="180" type="hinge" />
          <geom name="bshin" pos="-0.052488012266923373 0 -0.026729053635036061" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.056443185900254544" type="capsule" mass="0.76540037820307316" quat="0.52761993154840692 -0 -0.84948055176846426 -0" />
          <body name="bfoot" pos="-0.10862314698406236 0 -0.055261453805990055">
            <joint axis="0 1 0" damping="3" name="bfoot" pos="0 0 0" range="-.4 .785" stiffness="120" type="hinge" />
            <geom name="bfoot" pos="0.016807691240137326 0 -0.049332715646633676" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.048189929456458287" type="capsule" mass="0.69288222534963351" quat="0.99090133120454793 -0 -0.13459031100734831 -0" />
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <joint axis="0 1 0" damping="4.5" name="fthigh" pos="0 0 0" range="-1 .7" stiffness="180" type="hinge" />
        <geom name="fthigh" pos="-0.12395240363591262 0 -0.21422982948793134" size="0.045999999999999999 0.23695522073267258" type="capsule" mass="2.3514893871908473" quat="0.96638997813451322 0 0.25708055189215512 0" />
        <body name="fshin" pos="-0.24560568804313904 0 -0.42444416386736827">
          <joint axis="0 1 0" damping="3" name="fshin" pos="0 0 0" range="-1.2 .87" stiffness="120" type="hinge" />
          <geom name="fshin" pos="0.089400495902482724 0 -0.12566610596735484" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.14727419011796658" type="capsule" mass="1.5634970679821329" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
          <body name="ffoot" pos="0.17770565669806831 0 -0.24973116504826576">
            <joint axis="0 1 0" damping="1.5" name="ffoot" pos="0 0 0" range="-.5 .5" stiffness="60" type="hinge" />
            <geom name="ffoot" pos="0.089081518646962149 0 -0.13443377714731236" rgba="0.9 0.6 0.6 1" size="0.045999999999999999 0.13569761068007868" type="capsule" mass="1.4617781691555032" quat="0.95533648912560598 -0 -0.29552020666133955 -0" />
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