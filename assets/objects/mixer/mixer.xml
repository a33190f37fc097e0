<mujoco model="mixer">
  <compiler angle="radian"/>

  <worldbody>
    <body name="bottom">
      <joint name="root" type="free"/>
      <geom name="bottom_0" size="0.115 0.015 0.06" pos="0.055 0.175 0" type="box" conaffinity="3" friction="0.8" rgba="0.85 0.85 0.88 1" density="464.449"/>
      <geom name="bottom_1" size="0.025 0.08 0.035" pos="-0.025 0.08 0" type="box" conaffinity="3" friction="0.8" rgba="0.85 0.85 0.88 1" density="464.449"/>
      <geom name="bottom_2" size="0.05 0.035" pos="0.1 0.125 0" quat="0.707107 -0.707107 0 0" type="cylinder" conaffinity="3" friction="0.8" rgba="0.85 0.85 0.88 1" density="464.449"/>
      <body name="top">
        <joint name="hinge" range="0 1" armature="0.0001" damping="0.02" axis="0 0 -1" limited="true"/>
        <geom name="top_0" size="0.105 0.035 0.045" pos="0.055 -0.035 0" type="box" conaffinity="3" friction="0.8" rgba="0.2 0.45 0.8 1" density="375.645"/>
        <geom name="top_1" size="0.008 0.02" pos="0.1 0.02 0" quat="0.707107 -0.707107 0 0" type="cylinder" conaffinity="3" friction="0.8" rgba="0.2 0.45 0.8 1" density="375.645"/>
      </body>
    </body>
  </worldbody>
</mujoco>
