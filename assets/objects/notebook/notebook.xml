<mujoco model="notebook">
  <compiler angle="radian"/>

  <worldbody>
    <body name="bottom">
      <joint name="root" type="free"/>
      <geom name="bottom_0" size="0.105 0.0035 0.15" pos="0.105 0.0035 0" type="box" conaffinity="3" friction="0.8" rgba="0.15 0.3 0.6 1" density="323.877"/>
      <geom name="bottom_1" size="0.0075 0.15" type="cylinder" conaffinity="3" friction="0.8" rgba="0.15 0.3 0.6 1" density="323.877"/>
      <body name="top">
        <joint name="hinge" range="0 3" armature="0.0001" damping="0.02" axis="0 0 -1" limited="true"/>
        <geom name="top_0" size="0.105 0.0035 0.15" pos="0.105 -0.0035 0" type="box" conaffinity="3" friction="0.8" rgba="0.2 0.4 0.75 1" density="317.46"/>
      </body>
    </body>
  </worldbody>
</mujoco>
