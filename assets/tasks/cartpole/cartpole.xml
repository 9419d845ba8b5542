<!-- Cart-pole: the validation task of the PPO engine (bodyhand-learn).
     A 1 kg cart slides along X on a rail limited to +-1.8 m, driven by a motor of
     gear 10 N (ctrl in [-1, 1]); a 1 m, 0.1 kg pole hinges about Y on the cart,
     angle 0 = upright. Physics at 200 Hz (control at 50 Hz = 4 substeps). -->
<mujoco model="cartpole">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 -4 4" dir="0 1 -1"/>
    <geom name="floor" type="plane" size="3 1 0.1" pos="0 0 0" rgba="0.3 0.3 0.35 1"/>
    <geom name="rail" type="capsule" fromto="-1.8 0 1 1.8 0 1" size="0.015" rgba="0.6 0.6 0.6 1"/>
    <body name="cart" pos="0 0 1">
      <joint name="slider" type="slide" axis="1 0 0" range="-1.8 1.8" damping="5e-4"/>
      <geom name="cart" type="box" size="0.2 0.15 0.1" mass="1" rgba="0.8 0.5 0.2 1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" damping="2e-6"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 1" size="0.045" mass="0.1" rgba="0.2 0.5 0.8 1"/>
        <site name="tip" pos="0 0 1" size="0.02"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="slide" joint="slider" gear="10" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
