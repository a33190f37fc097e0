<mujoco model="waffleiron">
  <compiler angle="radian"/>

  <worldbody>
    <body name="bottom">
      <joint name="root" type="free"/>
      <geom name="bottom_0" size="0.11 0.04" pos="0.115 0.04 0" quat="0.707107 -0.707107 0 0" type="cylinder" conaffinity="3" friction="0.8" rgba="0.15 0.15 0.15 1" density="225.366"/>
      <geom name="bottom_1" size="0.0325 0.01 0.025" pos="0.2475 0.04 0" type="box" conaffinity="3" friction="0.8" rgba="0.15 0.15 0.15 1" density="225.366"/>
      <body name="top">
        <joint name="hinge" range="0 1.6" armature="0.0001" damping="0.02" axis="0 0 -1" limited="true"/>
        <geom name="top_0" size="0.11 0.02" pos="0.115 -0.02 0" quat="0.707107 -0.707107 0 0" type="cylinder" conaffinity="3" friction="0.8" rgba="0.3 0.3 0.32 1" density="220.746"/>
        <geom name="top_1" size="0.0325 0.01 0.025" pos="0.2475 -0.02 0" type="box" conaffinity="3" friction="0.8" rgba="0.3 0.3 0.32 1" density="220.746"/>
      </body>
    </body>
  </worldbody>
</mujoco>
