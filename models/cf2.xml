<!-- Generated from models/cf2.yaml by python -m mjswarm.vehicle (write mode); do not edit. -->
<mujoco model="cf2">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="RK4" timestep="0.002" gravity="0 0 -9.81"/>
  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
    </default>
    <default class="collision">
      <geom contype="1" conaffinity="1" group="3" density="0" rgba="0.5 0.5 0.5 0.3"/>
    </default>
  </default>
  <asset>
    <material name="frame" rgba="0.15 0.15 0.15 1"/>
    <material name="prop_front" rgba="0.85 0.2 0.2 0.6"/>
    <material name="prop_back" rgba="0.8 0.8 0.8 0.6"/>
  </asset>
  <worldbody>
    <body name="cf2">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.034" diaginertia="1.65717e-05 1.66556e-05 2.92617e-05"/>
      <geom name="collision" class="collision" type="box" size="0.05 0.05 0.015"/>
      <geom name="arm13" class="visual" type="capsule" size="0.004" fromto="0.0325 -0.0325 0 -0.0325 0.0325 0" material="frame"/>
      <geom name="arm24" class="visual" type="capsule" size="0.004" fromto="-0.0325 -0.0325 0 0.0325 0.0325 0" material="frame"/>
      <geom name="prop1" class="visual" type="cylinder" size="0.02275 0.0015" pos="0.0325 -0.0325 0.008" material="prop_front"/>
      <site name="m1" pos="0.0325 -0.0325 0" size="0.004"/>
      <geom name="prop2" class="visual" type="cylinder" size="0.02275 0.0015" pos="-0.0325 -0.0325 0.008" material="prop_back"/>
      <site name="m2" pos="-0.0325 -0.0325 0" size="0.004"/>
      <geom name="prop3" class="visual" type="cylinder" size="0.02275 0.0015" pos="-0.0325 0.0325 0.008" material="prop_back"/>
      <site name="m3" pos="-0.0325 0.0325 0" size="0.004"/>
      <geom name="prop4" class="visual" type="cylinder" size="0.02275 0.0015" pos="0.0325 0.0325 0.008" material="prop_front"/>
      <site name="m4" pos="0.0325 0.0325 0" size="0.004"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" site="m1" gear="0 0 1 0 0 -0.006" ctrlrange="0 0.15"/>
    <motor name="m2" site="m2" gear="0 0 1 0 0 0.006" ctrlrange="0 0.15"/>
    <motor name="m3" site="m3" gear="0 0 1 0 0 -0.006" ctrlrange="0 0.15"/>
    <motor name="m4" site="m4" gear="0 0 1 0 0 0.006" ctrlrange="0 0.15"/>
  </actuator>
  <keyframe>
    <key name="hover" qpos="0 0 0.5 1 0 0 0" ctrl="0.083385 0.083385 0.083385 0.083385"/>
  </keyframe>
</mujoco>
