<mujoco model="box">
  <compiler angle="radian"/>

  <worldbody>
    <body name="bottom">
      <joint name="root" type="free"/>
      <geom name="bottom_0" size="0.125 0.045 0.17" pos="0.125 0.045 0" type="box" conaffinity="3" friction="0.8" rgba="0.55 0.45 0.35 1" density="45.7516"/>
      <body name="top">
        <joint name="hinge" range="0 1.9" armature="0.0001" damping="0.02" axis="0 0 -1" limited="true"/>
        <geom name="top_0" size="0.125 0.005 0.17" pos="0.125 -0.005 0" type="box" conaffinity="3" friction="0.8" rgba="0.75 0.62 0.45 1" density="138.568"/>
        <geom name="top_1" size="0.01 0.005 0.04" pos="0.245 -0.015 0" type="box" conaffinity="3" friction="0.8" rgba="0.75 0.62 0.45 1" density="138.568"/>
      </body>
    </body>
  </worldbody>
</mujoco>
