<mujoco model="ketchup">
  <compiler angle="radian"/>

  <worldbody>
    <body name="bottom">
      <joint name="root" type="free"/>
      <geom name="bottom_0" size="0.03 0.085" pos="0.02 0.09 0" quat="0.707107 -0.707107 0 0" type="cylinder" conaffinity="3" friction="0.8" rgba="0.75 0.1 0.08 1" density="612.92"/>
      <geom name="bottom_1" size="0.02 0.0035" pos="0.02 0.0035 0" quat="0.707107 -0.707107 0 0" type="cylinder" conaffinity="3" friction="0.8" rgba="0.75 0.1 0.08 1" density="612.92"/>
      <body name="top">
        <joint name="hinge" range="0 2.4" armature="0.0001" damping="0.02" axis="0 0 -1" limited="true"/>
        <geom name="top_0" size="0.02 0.009" pos="0.02 -0.009 0" quat="0.707107 -0.707107 0 0" type="cylinder" conaffinity="3" friction="0.8" rgba="0.95 0.95 0.9 1" density="884.194"/>
      </body>
    </body>
  </worldbody>
</mujoco>
