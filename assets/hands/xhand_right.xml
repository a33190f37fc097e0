<mujoco model="xhand_right">
  <compiler angle="radian"/>

  <worldbody>
    <body name="palm" gravcomp="1">
      <joint name="wrist_tx" type="slide" armature="0.05" damping="1" axis="1 0 0"/>
      <joint name="wrist_ty" type="slide" armature="0.05" damping="1" axis="0 1 0"/>
      <joint name="wrist_tz" type="slide" armature="0.05" damping="1"/>
      <joint name="wrist_rx" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="1 0 0" limited="false"/>
      <joint name="wrist_ry" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="0 1 0" limited="false"/>
      <joint name="wrist_rz" range="-12.5664 12.5664" armature="0.005" damping="0.05" limited="false"/>
      <geom name="palm_geom" size="0.045 0.016 0.05" pos="0 0 0.05" type="box" contype="2" rgba="0.2 0.2 0.22 1" density="2370.11"/>
      <site name="kp_00"/>
      <body name="thumb_0" pos="0.032 -0.014 0.03" quat="0.596368 0.379928 0.379928 0.596368" gravcomp="1">
        <joint name="t_rot" range="0 1.83" armature="0.002" damping="0.02" axis="0 0 -1" limited="true"/>
        <joint name="t_j1" range="-0.7 1.05" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="thumb_0_geom" size="0.0105 0.015" pos="0 0 0.015" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
        <site name="kp_13"/>
        <body name="thumb_1" pos="0 0 0.03" gravcomp="1">
          <joint name="t_j2" range="0 1.57" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="thumb_1_geom" size="0.0105 0.0315" pos="0 0 0.0315" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
          <site name="kp_14"/>
          <site name="kp_15" pos="0 0 0.03465"/>
          <site name="kp_16" pos="0 0 0.06825"/>
          <site name="tip_thumb" size="0.004" pos="0 0 0.06825"/>
        </body>
      </body>
      <body name="index_0" pos="0.03 0 0.1" gravcomp="1">
        <joint name="i_abd" range="-0.17 0.17" armature="0.002" damping="0.02" axis="0 1 0" limited="true"/>
        <joint name="i_j1" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="index_0_geom" size="0.0095 0.0225" pos="0 0 0.0225" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
        <site name="kp_01"/>
        <body name="index_1" pos="0 0 0.045" gravcomp="1">
          <joint name="i_j2" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="index_1_geom" size="0.0095 0.025" pos="0 0 0.025" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
          <site name="kp_02"/>
          <site name="kp_03" pos="0 0 0.0275"/>
          <site name="kp_17" pos="0 0 0.05475"/>
          <site name="tip_index" size="0.004" pos="0 0 0.05475"/>
        </body>
      </body>
      <body name="middle_0" pos="0.01 0 0.1" gravcomp="1">
        <joint name="m_j1" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="middle_0_geom" size="0.0095 0.024" pos="0 0 0.024" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
        <site name="kp_04"/>
        <body name="middle_1" pos="0 0 0.048" gravcomp="1">
          <joint name="m_j2" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="middle_1_geom" size="0.0095 0.026" pos="0 0 0.026" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
          <site name="kp_05"/>
          <site name="kp_06" pos="0 0 0.0286"/>
          <site name="kp_18" pos="0 0 0.05675"/>
          <site name="tip_middle" size="0.004" pos="0 0 0.05675"/>
        </body>
      </body>
      <body name="ring_0" pos="-0.01 0 0.1" gravcomp="1">
        <joint name="r_j1" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="ring_0_geom" size="0.0095 0.0225" pos="0 0 0.0225" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
        <site name="kp_10"/>
        <body name="ring_1" pos="0 0 0.045" gravcomp="1">
          <joint name="r_j2" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="ring_1_geom" size="0.0095 0.025" pos="0 0 0.025" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
          <site name="kp_11"/>
          <site name="kp_12" pos="0 0 0.0275"/>
          <site name="kp_19" pos="0 0 0.05475"/>
          <site name="tip_ring" size="0.004" pos="0 0 0.05475"/>
        </body>
      </body>
      <body name="pinky_0" pos="-0.03 0 0.1" gravcomp="1">
        <joint name="p_j1" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="pinky_0_geom" size="0.0095 0.019" pos="0 0 0.019" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
        <site name="kp_07"/>
        <body name="pinky_1" pos="0 0 0.038" gravcomp="1">
          <joint name="p_j2" range="0 1.92" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="pinky_1_geom" size="0.0095 0.022" pos="0 0 0.022" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2370.11"/>
          <site name="kp_08"/>
          <site name="kp_09" pos="0 0 0.0242"/>
          <site name="kp_20" pos="0 0 0.04875"/>
          <site name="tip_pinky" size="0.004" pos="0 0 0.04875"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="act_t_rot" joint="t_rot" ctrlrange="0 1.83" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_t_j1" joint="t_j1" ctrlrange="-0.7 1.05" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_t_j2" joint="t_j2" ctrlrange="0 1.57" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_i_abd" joint="i_abd" ctrlrange="-0.17 0.17" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_i_j1" joint="i_j1" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_i_j2" joint="i_j2" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_m_j1" joint="m_j1" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_m_j2" joint="m_j2" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_r_j1" joint="r_j1" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_r_j2" joint="r_j2" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_p_j1" joint="p_j1" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_p_j2" joint="p_j2" ctrlrange="0 1.92" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_wrist_tx" joint="wrist_tx" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_ty" joint="wrist_ty" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_tz" joint="wrist_tz" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_rx" joint="wrist_rx" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_ry" joint="wrist_ry" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_rz" joint="wrist_rz" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
  </actuator>
</mujoco>
