<mujoco model="laptop">
  <compiler angle="radian"/>

  <worldbody>
    <body name="bottom">
      <joint name="root" type="free"/>
      <geom name="bottom_0" size="0.1 0.0075 0.16" pos="0.1 0.0075 0" type="box" conaffinity="3" friction="0.8" rgba="0.6 0.6 0.62 1" density="416.667"/>
      <body name="top">
        <joint name="hinge" range="0 2.2" armature="0.0001" damping="0.02" axis="0 0 -1" limited="true"/>
        <geom name="top_0" size="0.1 0.004 0.16" pos="0.1 -0.004 0" type="box" conaffinity="3" friction="0.8" rgba="0.25 0.25 0.28 1" density="390.625"/>
      </body>
    </body>
  </worldbody>
</mujoco>
