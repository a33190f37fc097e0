<mujoco model="xhand_left">
  <compiler angle="radian"/>

  <worldbody>
    <body name="palm" gravcomp="1">
      <joint name="wrist_tx" type="slide" armature="0.05" damping="1" axis="1 0 0"/>
      <joint name="wrist_ty" type="slide" armature="0.05" damping="1" axis="0 1 0"/>
      <joint name="wrist_tz" type="slide" armature="0.05" damping="1"/>
      <joint name="wrist_rx" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="1 0 0" limited="false"/>
      <joint name="wrist_ry" range="-12.5664 12.5664" armature="0.005" damping="0.05" axis="0 1 0" limited="false"/>
      <joint name="wrist_rz" range="-12.5664 12.5664" armature="0.005" damping="0.05" limited="false"/>
      <geom name="palm_geom" size="0.045 0.016 0.05" pos="-0.005 0 0.05" type="box" contype="2" rgba="0.2 0.2 0.22 1" density="2241.58"/>
      <site name="kp_00"/>
      <body name="thumb_0" pos="0.0228 0.0095 0.0305" quat="0.685444 -0.202936 0.699274 0" gravcomp="1">
        <joint name="t_rot" range="0 1.832" armature="0.002" damping="0.02" axis="-0.958626 -0.278203 -0.0603331" limited="true"/>
        <geom name="thumb_0_geom" size="0.0105 0.0149172" pos="0 0 0.0149172" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
        <site name="kp_13"/>
        <body name="thumb_1" pos="0 0 0.0298344" quat="0.984679 0.123356 -0.0101977 0.122826" gravcomp="1">
          <joint name="t_j1" range="-0.698 1.745" armature="0.002" damping="0.02" axis="-0.218445 -0.975849 -0.000839083" limited="true"/>
          <geom name="thumb_1_geom" size="0.0105 0.0276739" pos="0 0 0.0276739" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
          <site name="kp_14"/>
          <body name="thumb_2" pos="0 0 0.0553478" quat="0.999999 0.000833502 3.397e-05 0.000834194" gravcomp="1">
            <joint name="t_j2" range="0 1.745" armature="0.002" damping="0.02" axis="-0.220072 -0.975483 0.000772462" limited="true"/>
            <geom name="thumb_2_geom" size="0.0105 0.022445" pos="0 0 0.022445" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
            <site name="kp_15"/>
            <site name="kp_16" pos="0 0 0.0501399"/>
            <site name="tip_thumb" size="0.004" pos="0 0 0.0501399"/>
          </body>
        </body>
      </body>
      <body name="index_0" pos="0.0265 0.0065 0.0899" gravcomp="1">
        <joint name="i_abd" range="-0.174 0.174" armature="0.002" damping="0.02" axis="0 1 0" limited="true"/>
        <geom name="index_0_geom" size="0.0095 0.0089" pos="0 0 0.0089" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
        <site name="kp_01"/>
        <body name="index_1" pos="0 0 0.0178" gravcomp="1">
          <joint name="i_j1" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="index_1_geom" size="0.0095 0.0279" pos="0 0 0.0279" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
          <site name="kp_02"/>
          <body name="index_2" pos="0 0 0.0558" gravcomp="1">
            <joint name="i_j2" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
            <geom name="index_2_geom" size="0.0095 0.018725" pos="0 0 0.018725" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
            <site name="kp_03"/>
            <site name="kp_17" pos="0 0 0.0422"/>
            <site name="tip_index" size="0.004" pos="0 0 0.0422"/>
          </body>
        </body>
      </body>
      <body name="middle_0" pos="0.004 0.0065 0.1082" gravcomp="1">
        <joint name="m_j1" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
        <geom name="middle_0_geom" size="0.0095 0.0279" pos="0 0 0.0279" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
        <site name="kp_04"/>
        <body name="middle_1" pos="0 0 0.0558" gravcomp="1">
          <joint name="m_j2" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="middle_1_geom" size="0.0095 0.018725" pos="0 0 0.018725" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
          <site name="kp_05"/>
          <site name="kp_06" pos="0 0 0.0205975"/>
          <site name="kp_18" pos="0 0 0.0422"/>
          <site name="tip_middle" size="0.004" pos="0 0 0.0422"/>
        </body>
      </body>
      <body name="ring_0" pos="-0.016 0.0065 0.1052" gravcomp="1">
        <joint name="r_j1" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
        <geom name="ring_0_geom" size="0.0095 0.0279" pos="0 0 0.0279" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
        <site name="kp_10"/>
        <body name="ring_1" pos="0 0 0.0558" gravcomp="1">
          <joint name="r_j2" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="ring_1_geom" size="0.0095 0.018725" pos="0 0 0.018725" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
          <site name="kp_11"/>
          <site name="kp_12" pos="0 0 0.0205975"/>
          <site name="kp_19" pos="0 0 0.0422"/>
          <site name="tip_ring" size="0.004" pos="0 0 0.0422"/>
        </body>
      </body>
      <body name="pinky_0" pos="-0.036 0.0065 0.1022" gravcomp="1">
        <joint name="p_j1" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
        <geom name="pinky_0_geom" size="0.0095 0.0279" pos="0 0 0.0279" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
        <site name="kp_07"/>
        <body name="pinky_1" pos="0 0 0.0558" gravcomp="1">
          <joint name="p_j2" range="0 1.919" armature="0.002" damping="0.02" axis="-1 0 0" limited="true"/>
          <geom name="pinky_1_geom" size="0.0095 0.018725" pos="0 0 0.018725" type="capsule" contype="2" rgba="0.35 0.35 0.4 1" density="2241.58"/>
          <site name="kp_08"/>
          <site name="kp_09" pos="0 0 0.0205975"/>
          <site name="kp_20" pos="0 0 0.0422"/>
          <site name="tip_pinky" size="0.004" pos="0 0 0.0422"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="act_t_rot" joint="t_rot" ctrlrange="0 1.832" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_t_j1" joint="t_j1" ctrlrange="-0.698 1.745" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_t_j2" joint="t_j2" ctrlrange="0 1.745" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_i_abd" joint="i_abd" ctrlrange="-0.174 0.174" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_i_j1" joint="i_j1" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_i_j2" joint="i_j2" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_m_j1" joint="m_j1" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_m_j2" joint="m_j2" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_r_j1" joint="r_j1" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_r_j2" joint="r_j2" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_p_j1" joint="p_j1" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_p_j2" joint="p_j2" ctrlrange="0 1.919" ctrllimited="true" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="2.5" biasprm="0 -2.5 -0.08"/>
    <general name="act_wrist_tx" joint="wrist_tx" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_ty" joint="wrist_ty" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_tz" joint="wrist_tz" ctrlrange="-2 2" ctrllimited="false" input="pos" biastype="affine" gainprm="1500" biasprm="0 -1500 -80"/>
    <general name="act_wrist_rx" joint="wrist_rx" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_ry" joint="wrist_ry" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
    <general name="act_wrist_rz" joint="wrist_rz" input="pos" biastype="affine" gainprm="25" biasprm="0 -25 -1.2"/>
  </actuator>
</mujoco>
