<mujoco model="inspire_right">
  <compiler angle="radian"/>

  <worldbody>
    <body name="palm" gravcomp="1">
      <joint name="wrist_tx" type="slide" armature="0.05" damping="1" axis="1 0 0"/>
      <joint name="wrist_ty" type="slide" armature="0.05" damping="1" axis="0 1 0"/>
      <joint name="wrist_tz" type="slide" armature="0.05" damping="1"/>
      <joint name="wrist_rx" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="1 0 0" limited="false"/>
      <joint name="wrist_ry" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="0 1 0" limited="false"/>
      <joint name="wrist_rz" range="-12.5664 12.5664" armature="0.005" damping="0.05" limited="false"/>
      <geom name="palm_geom" size="0.042 0.014 0.053" pos="0 0 0.053" type="box" contype="2" rgba="0.2 0.2 0.22 1" density="1465.53"/>
      <site name="kp_00"/>
      <body name="thumb_0" pos="0.028 -0.012 0.035" quat="0.579228 0.40558 0.40558 0.579228" gravcomp="1">
        <joint name="t_yaw" range="0 1.308" armature="0.002" damping="0.02" axis="0 0 -1" limited="true"/>
        <joint name="t_pitch" range="0 0.6" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="thumb_0_geom" size="0.009 0.011" pos="0 0 0.011" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
        <site name="kp_13"/>
        <body name="thumb_1" pos="0 0 0.022" gravcomp="1">
          <joint name="t_intermediate" range="0 0.8" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="thumb_1_geom" size="0.009 0.016" pos="0 0 0.016" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
          <site name="kp_14"/>
          <body name="thumb_2" pos="0 0 0.032" gravcomp="1">
            <joint name="t_distal" range="0 0.4" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
            <geom name="thumb_2_geom" size="0.009 0.014" pos="0 0 0.014" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
            <site name="kp_15"/>
            <site name="kp_16" pos="0 0 0.0325"/>
            <site name="tip_thumb" size="0.004" pos="0 0 0.0325"/>
          </body>
        </body>
      </body>
      <body name="index_0" pos="0.029 0 0.105" gravcomp="1">
        <joint name="i_proximal" range="0 1.47" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="index_0_geom" size="0.0085 0.016" pos="0 0 0.016" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
        <site name="kp_01"/>
        <body name="index_1" pos="0 0 0.032" gravcomp="1">
          <joint name="i_intermediate" range="0 1.56" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="index_1_geom" size="0.0085 0.0225" pos="0 0 0.0225" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
          <site name="kp_02"/>
          <site name="kp_03" pos="0 0 0.02475"/>
          <site name="kp_17" pos="0 0 0.04925"/>
          <site name="tip_index" size="0.004" pos="0 0 0.04925"/>
        </body>
      </body>
      <body name="middle_0" pos="0.0097 0 0.105" gravcomp="1">
        <joint name="m_proximal" range="0 1.47" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="middle_0_geom" size="0.0085 0.016" pos="0 0 0.016" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
        <site name="kp_04"/>
        <body name="middle_1" pos="0 0 0.032" gravcomp="1">
          <joint name="m_intermediate" range="0 1.56" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="middle_1_geom" size="0.0085 0.025" pos="0 0 0.025" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
          <site name="kp_05"/>
          <site name="kp_06" pos="0 0 0.0275"/>
          <site name="kp_18" pos="0 0 0.05425"/>
          <site name="tip_middle" size="0.004" pos="0 0 0.05425"/>
        </body>
      </body>
      <body name="ring_0" pos="-0.0097 0 0.105" gravcomp="1">
        <joint name="r_proximal" range="0 1.47" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="ring_0_geom" size="0.0085 0.016" pos="0 0 0.016" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
        <site name="kp_10"/>
        <body name="ring_1" pos="0 0 0.032" gravcomp="1">
          <joint name="r_intermediate" range="0 1.56" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="ring_1_geom" size="0.0085 0.0225" pos="0 0 0.0225" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
          <site name="kp_11"/>
          <site name="kp_12" pos="0 0 0.02475"/>
          <site name="kp_19" pos="0 0 0.04925"/>
          <site name="tip_ring" size="0.004" pos="0 0 0.04925"/>
        </body>
      </body>
      <body name="pinky_0" pos="-0.029 0 0.105" gravcomp="1">
        <joint name="p_proximal" range="0 1.47" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
        <geom name="pinky_0_geom" size="0.0085 0.014" pos="0 0 0.014" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
        <site name="kp_07"/>
        <body name="pinky_1" pos="0 0 0.028" gravcomp="1">
          <joint name="p_intermediate" range="0 1.56" armature="0.002" damping="0.02" axis="1 0 0" limited="true"/>
          <geom name="pinky_1_geom" size="0.0085 0.019" pos="0 0 0.019" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="1465.53"/>
          <site name="kp_08"/>
          <site name="kp_09" pos="0 0 0.0209"/>
          <site name="kp_20" pos="0 0 0.04225"/>
          <site name="tip_pinky" size="0.004" pos="0 0 0.04225"/>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint name="couple_t_intermediate" joint1="t_intermediate" joint2="t_pitch" polycoef="0 1.334 0 0 0"/>
    <joint name="couple_t_distal" joint1="t_distal" joint2="t_pitch" polycoef="0 0.667 0 0 0"/>
    <joint name="couple_i_intermediate" joint1="i_intermediate" joint2="i_proximal" polycoef="0 1.06 0 0 0"/>
    <joint name="couple_m_intermediate" joint1="m_intermediate" joint2="m_proximal" polycoef="0 1.06 0 0 0"/>
    <joint name="couple_r_intermediate" joint1="r_intermediate" joint2="r_proximal" polycoef="0 1.06 0 0 0"/>
    <joint name="couple_p_intermediate" joint1="p_intermediate" joint2="p_proximal" polycoef="0 1.06 0 0 0"/>
  </equality>

  <actuator>
    <general name="act_t_yaw" joint="t_yaw" ctrlrange="0 1.308" ctrllimited="true" forcelimited="true" forcerange="-15 15" input="pos" biastype="affine" gainprm="1.5" biasprm="0 -1.5 -0.05"/>
    <general name="act_t_pitch" joint="t_pitch" ctrlrange="0 0.6" ctrllimited="true" forcelimited="true" forcerange="-15 15" input="pos" biastype="affine" gainprm="1.5" biasprm="0 -1.5 -0.05"/>
    <general name="act_i_proximal" joint="i_proximal" ctrlrange="0 1.47" ctrllimited="true" forcelimited="true" forcerange="-15 15" input="pos" biastype="affine" gainprm="1.5" biasprm="0 -1.5 -0.05"/>
    <general name="act_m_proximal" joint="m_proximal" ctrlrange="0 1.47" ctrllimited="true" forcelimited="true" forcerange="-15 15" input="pos" biastype="affine" gainprm="1.5" biasprm="0 -1.5 -0.05"/>
    <general name="act_r_proximal" joint="r_proximal" ctrlrange="0 1.47" ctrllimited="true" forcelimited="true" forcerange="-15 15" input="pos" biastype="affine" gainprm="1.5" biasprm="0 -1.5 -0.05"/>
    <general name="act_p_proximal" joint="p_proximal" ctrlrange="0 1.47" ctrllimited="true" forcelimited="true" forcerange="-15 15" input="pos" biastype="affine" gainprm="1.5" biasprm="0 -1.5 -0.05"/>
    <general name="act_wrist_tx" joint="wrist_tx" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_ty" joint="wrist_ty" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_tz" joint="wrist_tz" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_rx" joint="wrist_rx" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_ry" joint="wrist_ry" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_rz" joint="wrist_rz" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
  </actuator>
</mujoco>
