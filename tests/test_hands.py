import mujoco
import numpy as np
import pytest

from fold_warp.assets.hands import HANDS, WRIST_JOINTS, build_hand_spec, get_design, load_user_hand
from fold_warp.errors import AssetError

# (actuated finger joints, finger joints, couplings) from the real hands' specs
COUNTS = {"inspire": (6, 12, 6), "allegro": (16, 16, 0), "xhand": (12, 12, 0), "schunk": (9, 20, 11)}


@pytest.mark.parametrize("hand", sorted(HANDS))
@pytest.mark.parametrize("side", ["left", "right"])
def test_hand_counts(hand, side):
    spec, info = build_hand_spec(get_design(hand), side)
    m = spec.compile()
    n_act, n_joint, n_eq = COUNTS[hand]
    assert len(info.actuated_joints) == n_act and len(info.finger_joints) == n_joint
    assert m.njnt == 6 + n_joint and m.nv == 6 + n_joint and m.nu == 6 + n_act and m.neq == n_eq
    assert info.wrist_joints == list(WRIST_JOINTS)
    assert [mujoco.mjtJoint(m.jnt_type[j]).name for j in range(6)] == ["mjJNT_SLIDE"] * 3 + ["mjJNT_HINGE"] * 3
    assert len(info.fingertips) == (4 if hand == "allegro" else 5)
    assert info.keypoint_sites[0] == "kp_00"
    assert sum(k is not None for k in info.keypoint_sites) == (17 if hand == "allegro" else 21)
    assert all(m.geom_contype[g] == 2 and m.geom_conaffinity[g] == 1 and m.geom_condim[g] >= 3 for g in range(m.ngeom))
    assert 0.3 < m.body_subtreemass[1] < 1.5
    # ranges are radians (regression: MjSpec's default compiler took them as degrees)
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, info.actuated_joints[-1])
    assert m.jnt_range[j][1] > 0.5


def _tips_in_palm_frame(hand, side, q):
    spec, info = build_hand_spec(get_design(hand), side)
    m = spec.compile()
    d = mujoco.MjData(m)
    d.qpos[6:] = q
    mujoco.mj_kinematics(m, d)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in info.fingertips + [k for k in info.keypoint_sites if k]]
    return d.site_xpos[sites]


@pytest.mark.parametrize("hand", sorted(HANDS))
def test_left_is_mirror_of_right(hand):
    spec, _ = build_hand_spec(get_design(hand), "right")
    m = spec.compile()
    rng = np.random.default_rng(0)
    lo, hi = m.jnt_range[6:].T
    q = rng.uniform(lo, hi)
    right = _tips_in_palm_frame(hand, "right", q)
    left = _tips_in_palm_frame(hand, "left", q)
    np.testing.assert_allclose(left, right * np.array([1.0, -1.0, 1.0]), atol=1e-6)
    assert np.abs(right[:, 1]).max() > 1e-3  # the test would notice a missing mirror


def test_couplings_follow_drivers():
    spec, info = build_hand_spec(get_design("inspire"), "right")
    m = spec.compile()
    m.opt.gravity[:] = 0
    d = mujoco.MjData(m)
    a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "act_i_proximal")
    d.ctrl[a] = 1.0
    for _ in range(600):
        mujoco.mj_step(m, d)
    q = lambda n: d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]]  # noqa: E731
    assert abs(q("i_proximal") - 1.0) < 0.05
    assert abs(q("i_intermediate") - 1.13 * q("i_proximal")) < 1e-2  # the RH56's coupling
    assert abs(q("m_proximal")) < 1e-3  # the other fingers stay open


def test_a_finger_through_points_has_its_joints_there():
    """`_finger_through` (the inspire's fingers, from a real RH56's joint positions and axes): at zero
    pose each joint sits at its point with its hand-frame axis, the tip site at the last point; the
    thumb's yaw turns it in front of the palm and its pitch curls it towards the fingers."""
    from fold_warp.assets.hand_designs import _finger_through
    from fold_warp.assets.hands import TWIST, Joint

    pts = [(0.0204, 0.015, 0.0375), (0.0293, 0.0259, 0.0283), (0.0718, 0.0374, 0.0628), (0.1103, 0.0411, 0.084)]
    bend = (0.279, -0.96, 0.0)
    f = _finger_through("thumb", pts, 0.009, [[Joint("a", TWIST, (0, 1))], [Joint("b", bend, (0, 1))],
                                               [Joint("c", bend, (0, 1))]])
    design = get_design("inspire")
    design = type(design)(design.name, design.palm_half, design.palm_pos, design.mass, (f,) + design.fingers[1:],
                          design.kp, design.kv)
    for side, M in (("left", np.ones(3)), ("right", np.array([1.0, -1.0, 1.0]))):
        spec, info = build_hand_spec(design, side)
        m = spec.compile()
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for name, p, axis in (("a", pts[0], (0, 0, 1)), ("b", pts[1], bend), ("c", pts[2], bend)):
            j = m.joint(name).id
            np.testing.assert_allclose(d.xanchor[j], M * p, atol=1e-9)
            # hinge axes mirror as -M a (README Conventions): the same angle gives the mirrored pose
            np.testing.assert_allclose(d.xaxis[j], (1.0 if side == "left" else -1.0) * M * axis
                                       / np.linalg.norm(axis), atol=1e-9)
        np.testing.assert_allclose(d.site("tip_thumb").xpos, M * pts[-1], atol=1e-9)
    real = _tips_in_palm_frame("inspire", "left", np.zeros(12))[0]
    yaw = np.zeros(12)
    yaw[0] = 1.3  # t_yaw: the tip swings towards the palm side (+y on the left hand)
    assert _tips_in_palm_frame("inspire", "left", yaw)[0][1] > real[1] + 0.05
    pitch = np.zeros(12)
    pitch[1] = 0.6  # t_pitch (with its coupled phalanges): the tip moves along the fingers
    assert _tips_in_palm_frame("inspire", "left", pitch)[0][2] > real[2] + 0.02


@pytest.mark.parametrize("hand,z_range", [("inspire", (84, 120)), ("schunk", (84, 139))])
def test_thumb_tip_stays_ahead_of_the_wrist_like_the_real_hands(hand, z_range):
    """The inspire's and schunk's thumbs take the real hands' joint layout (RH56 URDF, SVH description):
    over the thumb's joint ranges (couplings applied) its tip stays 84 mm or more ahead of the wrist
    along the fingers, as the human thumb tips do (80-94 mm on the real clips). Their old thumbs rolled
    about their own axes and reached at most 65 / 69 mm ahead, 48 mm off the human tips."""
    spec, info = build_hand_spec(get_design(hand), "right")
    m = spec.compile()
    d = mujoco.MjData(m)
    th = [m.joint(j).id for j in info.finger_joints if j.startswith(("t_", "thumb_"))]
    assert len(th) == 4  # two driven (yaw/opposition, pitch/flexion), two coupled
    z = []
    for a in np.linspace(0, 1, 7):
        for b in np.linspace(0, 1, 7):
            d.qpos[:] = 0
            for j, u in zip(th[:2], (a, b)):
                d.qpos[m.jnt_qposadr[j]] = m.jnt_range[j, 0] + u * np.ptp(m.jnt_range[j])
            for e in range(m.neq):  # the coupled phalanges follow their driver
                j1, j2 = m.eq_obj1id[e], m.eq_obj2id[e]
                d.qpos[m.jnt_qposadr[j1]] = m.eq_data[e][0] + m.eq_data[e][1] * d.qpos[m.jnt_qposadr[j2]]
            mujoco.mj_kinematics(m, d)
            z.append(d.site(info.fingertips[0]).xpos[2] * 1000.0)  # the palm sits at the origin, unrotated
    assert z_range[0] - 1 < min(z) and max(z) < z_range[1] + 1, (min(z), max(z))


def test_xhand_takes_the_xhand1_layout():
    """The built-in xhand has the XHAND1's joint layout (its public description, turned into the hand
    frame): straight fingers 200-206 mm long from the wrist, the thumb pointing out of the palm's side
    (its tip 157 mm out); its first joint turns it in front of the palm (-y on the right hand), its
    two flexion joints then curl it towards the fingers and across to the pinky, as opposition does.
    The old layout (a palm-side thumb, fingers from 100 mm) left 20.6 mm on the real notebook clip."""
    zero = _tips_in_palm_frame("xhand", "right", np.zeros(12))[:5] * 1000.0
    np.testing.assert_allclose(zero[0], (156.8, -22.1, 28.7), atol=0.1)
    np.testing.assert_allclose(zero[1:, 2], (205.7, 206.2, 203.2, 200.2), atol=0.1)
    np.testing.assert_allclose(zero[1:, 0], (26.5, 4.0, -16.0, -36.0), atol=0.1)  # index -> pinky, 20 mm apart
    turned = _tips_in_palm_frame("xhand", "right", np.r_[1.5, np.zeros(11)])[0] * 1000.0
    assert turned[1] < -140 and abs(turned[2] - zero[0][2]) < 0.1  # about the hand's long axis
    opposed = _tips_in_palm_frame("xhand", "right", np.r_[1.5, 0.8, 0.8, np.zeros(9)])[0] * 1000.0
    assert opposed[2] > 110 and opposed[0] < 0 and opposed[1] < -70  # in front of the middle finger
    curled = _tips_in_palm_frame("xhand", "right", np.r_[0, 0, 0, 0, 1.0, 1.0, np.zeros(6)])[1] * 1000.0
    assert curled[1] < -80 and curled[2] < 125  # the index curls towards the palm (-y on the right)


USER_HAND = """<mujoco><worldbody>
<body name="base"><geom type="box" size=".04 .01 .05"/>
  <body name="f1" pos=".02 0 .05"><joint name="f1j" axis="1 0 0" range="0 1.5"/>
    <geom type="capsule" fromto="0 0 0 0 0 .04" size=".008"/><site name="f1tip" pos="0 0 .045"/></body>
  <body name="f2" pos="0 0 .05" euler="0 -30 0"><joint name="f2j" axis="1 0 0" range="0 1.5"/>
    <geom type="capsule" fromto="0 0 0 0 0 .04" size=".008"/></body>
</body></worldbody>
<actuator><position joint="f1j" kp="2"/><position joint="f2j" kp="2"/></actuator></mujoco>"""


def test_user_hand_with_added_wrist_and_mirror(tmp_path):
    (tmp_path / "hand.xml").write_text(USER_HAND)
    (tmp_path / "hand.yaml").write_text("root_body: base\nfingertips: [f1tip, f2]\nkeypoints: {16: f1tip}\n")
    spec, info = load_user_hand(tmp_path / "hand.xml", tmp_path / "hand.yaml", "right")
    m = spec.compile()
    assert m.nv == 8 and m.nu == 8 and info.wrist_joints == list(WRIST_JOINTS)
    assert info.fingertips == ["f1tip", "tip_f2"] and info.keypoint_sites[16] == "f1tip"
    lspec, _ = load_user_hand(tmp_path / "hand.xml", tmp_path / "hand.yaml", "left")
    lm = lspec.compile()
    for mm in (m, lm):
        mm.opt.gravity[:] = 0
    dr, dl = mujoco.MjData(m), mujoco.MjData(lm)
    dr.qpos[6:] = dl.qpos[6:] = [0.4, 0.9]
    mujoco.mj_kinematics(m, dr)
    mujoco.mj_kinematics(lm, dl)
    np.testing.assert_allclose(dl.site_xpos, dr.site_xpos * [1, -1, 1], atol=1e-9)


def test_user_hand_errors_name_the_problem(tmp_path):
    (tmp_path / "hand.xml").write_text(USER_HAND)
    (tmp_path / "bad.yaml").write_text("root_body: base\nfingertips: [f1tip, nosuchsite]\n")
    with pytest.raises(AssetError, match="nosuchsite"):
        load_user_hand(tmp_path / "hand.xml", tmp_path / "bad.yaml")
    (tmp_path / "nokey.yaml").write_text("fingertips: [f1tip]\n")
    with pytest.raises(AssetError, match="root_body"):
        load_user_hand(tmp_path / "hand.xml", tmp_path / "nokey.yaml")
    with pytest.raises(AssetError, match="does not exist"):
        load_user_hand(tmp_path / "missing.xml", tmp_path / "bad.yaml")
    (tmp_path / "wrist.yaml").write_text("root_body: base\nfingertips: [f1tip]\nwrist_joints: [a, b, c, d, e, f]\n")
    with pytest.raises(AssetError, match="wrist_joints"):
        load_user_hand(tmp_path / "hand.xml", tmp_path / "wrist.yaml")


def test_unknown_hand_is_clear():
    with pytest.raises(AssetError, match="unknown hand 'shadow'.*allegro.*--hand-mjcf"):
        get_design("shadow")
