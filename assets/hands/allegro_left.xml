<mujoco model="allegro_left">
  <compiler angle="radian"/>

  <worldbody>
    <body name="palm" gravcomp="1">
      <joint name="wrist_tx" type="slide" armature="0.05" damping="1" axis="1 0 0"/>
      <joint name="wrist_ty" type="slide" armature="0.05" damping="1" axis="0 1 0"/>
      <joint name="wrist_tz" type="slide" armature="0.05" damping="1"/>
      <joint name="wrist_rx" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="1 0 0" limited="false"/>
      <joint name="wrist_ry" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="0 1 0" limited="false"/>
      <joint name="wrist_rz" range="-12.5664 12.5664" armature="0.005" damping="0.05" limited="false"/>
      <geom name="palm_geom" size="0.047 0.016 0.048" pos="0 0 0.048" type="box" contype="2" rgba="0.2 0.2 0.22 1" density="1685.98"/>
      <site name="kp_00"/>
      <body name="thumb_0" pos="0.035 0.02 0.02" quat="0.560986 -0.430459 0.430459 -0.560986" gravcomp="1">
        <joint name="t_j0" range="0.263 1.396" armature="0.002" damping="0.02" limited="true"/>
        <joint name="t_j1" range="-0.105 1.163" armature="0.002" damping="0.02" axis="0 1 0" limited="true"/>
        <geom name="thumb_0_geom" size="0.0125 0.00885" pos="0 0 0.00885" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
        <site name="kp_13"/>
        <body name="thumb_1" pos="0 0 0.0177" gravcomp="1">
          <joint name="t_j2" range="-0.189 1.644" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="thumb_1_geom" size="0.0125 0.0257" pos="0 0 0.0257" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
          <site name="kp_14"/>
          <body name="thumb_2" pos="0 0 0.0514" gravcomp="1">
            <joint name="t_j3" range="-0.162 1.719" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
            <geom name="thumb_2_geom" size="0.0125 0.02715" pos="0 0 0.02715" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
            <site name="kp_15"/>
            <site name="kp_16" pos="0 0 0.06055"/>
            <site name="tip_thumb" size="0.004" pos="0 0 0.06055"/>
          </body>
        </body>
      </body>
      <body name="index_0" pos="0.0454 0 0.095" quat="0.999848 0 0.0174524 0" gravcomp="1">
        <joint name="i_j0" range="-0.47 0.47" armature="0.002" damping="0.02" axis="0 1 0" limited="true"/>
        <joint name="i_j1" range="-0.196 1.61" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
        <geom name="index_0_geom" size="0.0125 0.027" pos="0 0 0.027" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
        <site name="kp_01"/>
        <body name="index_1" pos="0 0 0.054" gravcomp="1">
          <joint name="i_j2" range="-0.174 1.709" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="index_1_geom" size="0.0125 0.0192" pos="0 0 0.0192" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
          <site name="kp_02"/>
          <body name="index_2" pos="0 0 0.0384" gravcomp="1">
            <joint name="i_j3" range="-0.227 1.618" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
            <geom name="index_2_geom" size="0.0125 0.01935" pos="0 0 0.01935" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
            <site name="kp_03"/>
            <site name="kp_17" pos="0 0 0.04495"/>
            <site name="tip_index" size="0.004" pos="0 0 0.04495"/>
          </body>
        </body>
      </body>
      <body name="middle_0" pos="0 0 0.095" gravcomp="1">
        <joint name="m_j0" range="-0.47 0.47" armature="0.002" damping="0.02" axis="0 1 0" limited="true"/>
        <joint name="m_j1" range="-0.196 1.61" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
        <geom name="middle_0_geom" size="0.0125 0.027" pos="0 0 0.027" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
        <site name="kp_04"/>
        <body name="middle_1" pos="0 0 0.054" gravcomp="1">
          <joint name="m_j2" range="-0.174 1.709" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="middle_1_geom" size="0.0125 0.0192" pos="0 0 0.0192" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
          <site name="kp_05"/>
          <body name="middle_2" pos="0 0 0.0384" gravcomp="1">
            <joint name="m_j3" range="-0.227 1.618" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
            <geom name="middle_2_geom" size="0.0125 0.01935" pos="0 0 0.01935" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
            <site name="kp_06"/>
            <site name="kp_18" pos="0 0 0.04495"/>
            <site name="tip_middle" size="0.004" pos="0 0 0.04495"/>
          </body>
        </body>
      </body>
      <body name="ring_0" pos="-0.0454 0 0.095" quat="0.999848 0 -0.0174524 0" gravcomp="1">
        <joint name="r_j0" range="-0.47 0.47" armature="0.002" damping="0.02" axis="0 1 0" limited="true"/>
        <joint name="r_j1" range="-0.196 1.61" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
        <geom name="ring_0_geom" size="0.0125 0.027" pos="0 0 0.027" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
        <site name="kp_10"/>
        <body name="ring_1" pos="0 0 0.054" gravcomp="1">
          <joint name="r_j2" range="-0.174 1.709" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="ring_1_geom" size="0.0125 0.0192" pos="0 0 0.0192" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
          <site name="kp_11"/>
          <body name="ring_2" pos="0 0 0.0384" gravcomp="1">
            <joint name="r_j3" range="-0.227 1.618" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
            <geom name="ring_2_geom" size="0.0125 0.01935" pos="0 0 0.01935" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1685.98"/>
            <site name="kp_12"/>
            <site name="kp_19" pos="0 0 0.04495"/>
            <site name="tip_ring" size="0.004" pos="0 0 0.04495"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="act_t_j0" joint="t_j0" ctrlrange="0.263 1.396" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_t_j1" joint="t_j1" ctrlrange="-0.105 1.163" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_t_j2" joint="t_j2" ctrlrange="-0.189 1.644" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_t_j3" joint="t_j3" ctrlrange="-0.162 1.719" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_i_j0" joint="i_j0" ctrlrange="-0.47 0.47" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_i_j1" joint="i_j1" ctrlrange="-0.196 1.61" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_i_j2" joint="i_j2" ctrlrange="-0.174 1.709" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_i_j3" joint="i_j3" ctrlrange="-0.227 1.618" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_m_j0" joint="m_j0" ctrlrange="-0.47 0.47" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_m_j1" joint="m_j1" ctrlrange="-0.196 1.61" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_m_j2" joint="m_j2" ctrlrange="-0.174 1.709" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_m_j3" joint="m_j3" ctrlrange="-0.227 1.618" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_r_j0" joint="r_j0" ctrlrange="-0.47 0.47" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_r_j1" joint="r_j1" ctrlrange="-0.196 1.61" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_r_j2" joint="r_j2" ctrlrange="-0.174 1.709" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_r_j3" joint="r_j3" ctrlrange="-0.227 1.618" ctrllimited="true" forcelimited="true" forcerange="-30 30" input="pos" biastype="affine" gainprm="3" biasprm="0 -3 -0.1"/>
    <general name="act_wrist_tx" joint="wrist_tx" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_ty" joint="wrist_ty" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_tz" joint="wrist_tz" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_rx" joint="wrist_rx" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_ry" joint="wrist_ry" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_rz" joint="wrist_rz" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
  </actuator>
</mujoco>
