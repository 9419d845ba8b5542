<mujoco model="mini">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="base" pos="0 0 0.62">
      <freejoint/>
      <geom type="box" size="0.08 0.12 0.15" pos="0 0 0.1" mass="10"/>
      <site name="base_site"/>
      <body name="lleg" pos="0 0.08 -0.05">
        <joint name="lhip" axis="0 1 0" range="-1.5 1.5" armature="0.05"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.04" mass="2"/>
        <body name="lshin" pos="0 0 -0.27">
          <joint name="lknee" axis="0 1 0" range="0 2.2" armature="0.05"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.035" mass="1.5"/>
          <body name="lfoot" pos="0 0 -0.27">
            <joint name="lankle" axis="0 1 0" range="-0.8 0.8" armature="0.05"/>
            <geom type="box" pos="0.03 0 -0.01" size="0.08 0.04 0.01" mass="0.5"/>
            <site name="lfoot_site"/>
          </body>
        </body>
      </body>
      <body name="rleg" pos="0 -0.08 -0.05">
        <joint name="rhip" axis="0 1 0" range="-1.5 1.5" armature="0.05"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.04" mass="2"/>
        <body name="rshin" pos="0 0 -0.27">
          <joint name="rknee" axis="0 1 0" range="0 2.2" armature="0.05"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.035" mass="1.5"/>
          <body name="rfoot" pos="0 0 -0.27">
            <joint name="rankle" axis="0 1 0" range="-0.8 0.8" armature="0.05"/>
            <geom type="box" pos="0.03 0 -0.01" size="0.08 0.04 0.01" mass="0.5"/>
            <site name="rfoot_site"/>
          </body>
        </body>
      </body>
      <body name="larm" pos="0 0.16 0.22">
        <joint name="lshoulder" axis="0 1 0" range="-3 3" armature="0.01"/>
        <joint name="lshoulder_roll" axis="1 0 0" range="-0.3 2.5" armature="0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03" mass="1"/>
        <body name="lfore" pos="0 0 -0.22">
          <joint name="lelbow" axis="0 1 0" range="-2.5 0" armature="0.01"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.18" size="0.025" mass="0.6"/>
          <site name="lhand_site" pos="0 0 -0.2"/>
        </body>
      </body>
      <body name="rarm" pos="0 -0.16 0.22">
        <joint name="rshoulder" axis="0 1 0" range="-3 3" armature="0.01"/>
        <joint name="rshoulder_roll" axis="1 0 0" range="-2.5 0.3" armature="0.01"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03" mass="1"/>
        <body name="rfore" pos="0 0 -0.22">
          <joint name="relbow" axis="0 1 0" range="-2.5 0" armature="0.01"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.18" size="0.025" mass="0.6"/>
          <site name="rhand_site" pos="0 0 -0.2"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="lhip" kp="50" kv="2" forcerange="-60 60"/>
    <position joint="lknee" kp="50" kv="2" forcerange="-60 60"/>
    <position joint="lankle" kp="50" kv="2" forcerange="-30 30"/>
    <position joint="rhip" kp="50" kv="2" forcerange="-60 60"/>
    <position joint="rknee" kp="50" kv="2" forcerange="-60 60"/>
    <position joint="rankle" kp="50" kv="2" forcerange="-30 30"/>
    <position joint="lshoulder" kp="20" kv="1" forcerange="-10 10"/>
    <position joint="lshoulder_roll" kp="20" kv="1" forcerange="-10 10"/>
    <position joint="lelbow" kp="20" kv="1" forcerange="-10 10"/>
    <position joint="rshoulder" kp="20" kv="1" forcerange="-10 10"/>
    <position joint="rshoulder_roll" kp="20" kv="1" forcerange="-10 10"/>
    <position joint="relbow" kp="20" kv="1" forcerange="-10 10"/>
  </actuator>
  <keyframe>
    <key name="stand" qpos="0 0 0.62 1 0 0 0  0 0 0  0 0 0  0 0.1 -0.3  0 -0.1 -0.3"/>
  </keyframe>
</mujoco>
