"""Built-in robot hands, the floating wrist, mirroring, and users' own hands.

Hand frame (at the wrist): +z points from the wrist to the fingers and +x towards the thumb; the
palm faces +y on the left hand and -y on the right hand. Designs are written in the left hand's
frame: every finger flexes about its segment's -x axis (positive angle = flexion towards the palm)
and abducts about its segment's +y axis; a finger segment is a capsule along its body's +z from
the joint to the next joint.

Right hands are the mirror image of left hands through the hand frame's x-z plane
(``mirror_spec``): positions p -> M p, orientations R -> M R M, hinge axes a -> -M a, slide axes a ->
M a, with M = diag(1, -1, 1). The same joint values then give mirrored poses.

Every hand hangs from a 6-DoF floating wrist (``add_floating_wrist``): three slides along world x,
y, z (their qpos is the wrist position in metres) and three hinges about x, y, z applied in that
order (qpos = intrinsic XYZ Euler angles), all position actuated, as in DexMachina.

Keypoint sites ``kp_00``..``kp_20`` follow the 21 human (ARCTIC/MANO) keypoints: 0 wrist; 1-3 index;
4-6 middle; 7-9 pinky; 10-12 ring; 13-15 thumb; 16-20 tips (thumb, index, middle, ring, pinky).
A hand without a finger has no sites for it (``HandInfo.keypoint_sites`` holds None there).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fold_warp.errors import AssetError
from fold_warp.geometry import MIRROR_Y, axis_angle_quat, mirror_quat, quat_mul, quat_to_mat

FLEX = (-1.0, 0.0, 0.0)
ABD = (0.0, 1.0, 0.0)
TWIST = (0.0, 0.0, 1.0)

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
# human keypoint indices per finger: three knuckles (proximal -> distal) and the tip
HUMAN_KEYPOINTS = {
    "index": (1, 2, 3, 17),
    "middle": (4, 5, 6, 18),
    "pinky": (7, 8, 9, 20),
    "ring": (10, 11, 12, 19),
    "thumb": (13, 14, 15, 16),
}
WRIST_JOINTS = ("wrist_tx", "wrist_ty", "wrist_tz", "wrist_rx", "wrist_ry", "wrist_rz")
HAND_CONTYPE, HAND_CONAFFINITY = 2, 1  # hands touch objects/table (bit 0), never themselves


@dataclass(frozen=True)
class Joint:
    name: str
    axis: tuple
    range: tuple  # rad
    driver: str | None = None  # coupled joint: q = coef * q_driver + offset (equality constraint)
    coef: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Segment:
    length: float
    radius: float
    joints: tuple  # Joint..., applied in order at the segment's base
    quat: tuple = (1.0, 0.0, 0.0, 0.0)  # orientation relative to the previous segment (a bend at zero pose)


@dataclass(frozen=True)
class Finger:
    name: str
    pos: tuple  # base position in the parent body frame
    quat: tuple  # base orientation in the parent body frame
    segments: tuple
    parent: str = "palm"


@dataclass(frozen=True)
class SubPalm:
    """An extra palm body with one joint (e.g. the Schunk SVH's palm fold j5)."""

    name: str
    pos: tuple
    joint: Joint
    half_size: tuple
    box_pos: tuple


@dataclass(frozen=True)
class HandDesign:
    name: str
    palm_half: tuple  # box half extents
    palm_pos: tuple  # box centre in the hand frame
    mass: float  # kg, whole hand
    fingers: tuple
    kp: float  # finger position gain, N m / rad
    kv: float  # finger damping gain, N m s / rad
    sub_palms: tuple = ()
    armature: float = 2e-3


@dataclass
class HandInfo:
    """What the scene, retargeting and rewards need to know about a (compiled) hand."""

    name: str
    side: str
    wrist_joints: list
    finger_joints: list  # every non-wrist hinge/slide, actuated or coupled
    actuated_joints: list  # finger joints driven by actuators (wrist excluded)
    fingertips: list  # site names, thumb first
    keypoint_sites: list  # 21 entries: site name or None
    root_body: str = "palm"
    extra: dict = field(default_factory=dict)


def _q(axis, deg):
    return tuple(axis_angle_quat(axis, np.deg2rad(deg)))


def _qmul(*qs):
    out = np.array([1.0, 0.0, 0.0, 0.0])
    for q in qs:
        out = quat_mul(out, np.asarray(q))
    return tuple(out)


def _finger(name, pos, lengths, radius, joints_per_segment, quat=(1.0, 0.0, 0.0, 0.0), parent="palm"):
    segs = tuple(Segment(l, radius, tuple(js)) for l, js in zip(lengths, joints_per_segment))
    return Finger(name, pos, quat, segs, parent)


def _finger_through(name, points, radius, joints_per_segment, parent="palm"):
    """A finger whose joints sit at `points` (hand frame, m; the last one is the tip site) and whose
    joint axes are given in the hand frame at zero pose: each segment points from its joint to the
    next, bent against the previous one where the real hand is (``Segment.quat``)."""
    from fold_warp.geometry import mat_to_quat

    p = np.asarray(points, float)
    rots, segs = [], []
    for i, js in enumerate(joints_per_segment):
        u = p[i + 1] - p[i]
        length = float(np.linalg.norm(u))
        u = u / length
        axis = np.cross((0.0, 0.0, 1.0), u)  # the segment's +z turned onto u
        n = float(np.linalg.norm(axis))
        axis = axis / n if n > 1e-12 else np.array([1.0, 0.0, 0.0])  # u along -z: any axis across it
        R = quat_to_mat(axis_angle_quat(axis, float(np.arctan2(n, u[2]))))
        bend = (1.0, 0.0, 0.0, 0.0) if i == 0 else tuple(float(c) for c in mat_to_quat(rots[-1].T @ R))
        rots.append(R)
        local = tuple(Joint(j.name, tuple(float(c) for c in R.T @ np.asarray(j.axis, float)), j.range, j.driver,
                            j.coef, j.offset) for j in js)
        if i == len(joints_per_segment) - 1:
            length -= 0.5 * radius  # the tip site sits half a radius past the segment's end
        segs.append(Segment(length, radius, local, bend))
    return Finger(name, tuple(p[0]), tuple(float(c) for c in mat_to_quat(rots[0])), tuple(segs), parent)


def allegro() -> HandDesign:
    # Wonik Allegro Hand v4: 4 fingers x 4 joints, all 16 actuated; 1.08 kg; fingers 45 mm apart.
    def f(name, x, tilt):
        p = name[0]
        return _finger(
            name, (x, 0.0, 0.095), (0.054, 0.0384, 0.0267 + 0.012), 0.0125,
            [[Joint(f"{p}_j0", ABD, (-0.47, 0.47)), Joint(f"{p}_j1", FLEX, (-0.196, 1.61))],
             [Joint(f"{p}_j2", FLEX, (-0.174, 1.709))], [Joint(f"{p}_j3", FLEX, (-0.227, 1.618))]],
            quat=_q(ABD, tilt))
    thumb = _finger(
        "thumb", (0.035, 0.02, 0.02), (0.0177, 0.0514, 0.0423 + 0.012), 0.0125,
        [[Joint("t_j0", TWIST, (0.263, 1.396)), Joint("t_j1", ABD, (-0.105, 1.163))],
         [Joint("t_j2", FLEX, (-0.189, 1.644))], [Joint("t_j3", FLEX, (-0.162, 1.719))]],
        quat=_qmul(_q(ABD, 75), _q(TWIST, -90)))
    return HandDesign("allegro", (0.047, 0.016, 0.048), (0.0, 0.0, 0.048), 1.08,
                      (thumb, f("index", 0.0454, 2), f("middle", 0.0, 0), f("ring", -0.0454, -2)), kp=3.0, kv=0.1)


def inspire() -> HandDesign:
    # Inspire RH56: 6 actuators, 12 joints (4 x [proximal, coupled intermediate], thumb yaw, pitch,
    # coupled intermediate and distal); about 0.54 kg. Joint positions and axes at zero pose as a real
    # RH56's URDF has them (the fingers slightly splayed and bent, the thumb beside the palm).
    def f(name, points, axis, coef):
        p = name[0]
        return _finger_through(
            name, points, 0.0085,
            [[Joint(f"{p}_proximal", axis, (0.0, 1.62))],
             [Joint(f"{p}_intermediate", axis, (0.0, round(1.62 * coef, 2)), driver=f"{p}_proximal", coef=coef)]])
    # the thumb: yaw about the hand's z at its base, then a long proximal link that pitches about an
    # axis across the palm, two coupled phalanges (its tip 110 mm beside and 84 mm ahead of the wrist)
    bend = (0.279, -0.96, 0.0)
    thumb = _finger_through(
        "thumb", [(0.0204, 0.015, 0.0375), (0.0293, 0.0259, 0.0283), (0.0718, 0.0374, 0.0628),
                  (0.0916, 0.0419, 0.073), (0.1103, 0.0411, 0.084)], 0.009,
        [[Joint("t_yaw", TWIST, (0.0, 1.308))], [Joint("t_pitch", bend, (0.0, 0.68))],
         [Joint("t_intermediate", bend, (0.0, 0.68), driver="t_pitch", coef=1.0)],
         [Joint("t_distal", bend, (0.0, 0.77), driver="t_pitch", coef=1.13)]])
    fingers = (
        f("index", [(0.0323, -0.0023, 0.1049), (0.0324, 0.0003, 0.137), (0.0288, 0.0015, 0.1781)],
          (-0.999, 0.0, 0.035), 1.13),
        f("middle", [(0.013, -0.0023, 0.1055), (0.0119, 0.0001, 0.1375), (0.0069, 0.0016, 0.182)],
          (-1.0, 0.0, 0.0), 1.13),
        f("ring", [(-0.0063, -0.0023, 0.1053), (-0.009, 0.0001, 0.1373), (-0.0161, 0.0009, 0.1779)],
          (-0.999, 0.0, -0.052), 1.08),
        f("pinky", [(-0.0255, -0.0023, 0.1041), (-0.0298, 0.0001, 0.1359), (-0.0383, 0.0003, 0.1685)],
          (-0.995, 0.0, -0.105), 1.13))
    return HandDesign("inspire", (0.042, 0.014, 0.053), (0.0, 0.0, 0.053), 0.54, (thumb,) + fingers,
                      kp=1.5, kv=0.05)


def xhand() -> HandDesign:
    # Robotera XHAND1: 12 actuated joints (thumb 3, index 3 with abduction, middle/ring/pinky 2), no
    # couplings; about 1.1 kg. Joint positions and axes at zero pose as the XHAND1's public description
    # has them (its right hand's frame turned into this module's left-hand design frame): the fingers
    # straight, their knuckles 102-108 mm from the wrist, 20 mm apart; the thumb beside the palm,
    # pointing away from it (its tip 157 mm out), turned about the hand's long axis by its first joint
    # and flexed by two about an axis tilted 15 deg out of the palm plane.
    def f(name, x, z, abd=False):
        p = name[0]
        first = [[Joint(f"{p}_abd", ABD, (-0.174, 0.174))]] if abd else []
        base = [(x, 0.0065, z - 0.0178)] if abd else []
        return _finger_through(
            name, base + [(x, 0.0065, z), (x, 0.0065, z + 0.0558), (x, 0.0065, z + 0.0558 + 0.0422)], 0.0095,
            first + [[Joint(f"{p}_j1", FLEX, (0.0, 1.919))], [Joint(f"{p}_j2", FLEX, (0.0, 1.919))]])
    flex = (0.0393, -0.9651, 0.2588)
    thumb = _finger_through(
        "thumb", [(0.0228, 0.0095, 0.0305), (0.0514, 0.0178, 0.0287), (0.1067, 0.0201, 0.0287),
                  (0.1568, 0.0221, 0.0287)], 0.0105,
        [[Joint("t_rot", TWIST, (0.0, 1.832))], [Joint("t_j1", flex, (-0.698, 1.745))],
         [Joint("t_j2", flex, (0.0, 1.745))]])
    return HandDesign("xhand", (0.045, 0.016, 0.05), (-0.005, 0.0, 0.05), 1.1,
                      (thumb, f("index", 0.0265, 0.1077, abd=True), f("middle", 0.004, 0.1082),
                       f("ring", -0.016, 0.1052), f("pinky", -0.036, 0.1022)), kp=2.5, kv=0.08)


def schunk() -> HandDesign:
    # Schunk SVH: 9 actuators, 20 joints. Couplings: spread drives index/ring/pinky spread;
    # thumb opposition drives the palm fold j5; each distal actuator drives the last phalanx.
    def f(name, x, lengths, spread, prox, dist, tip, parent="palm", z=0.1, ring_like=False):
        p = name[0]
        j0 = [Joint(f"{p}_spread", ABD, (-0.5, 0.5), driver="spread", coef=spread)] if spread else []
        if ring_like:  # one actuator flexes all three phalanges
            js = [j0 + [Joint(prox, FLEX, (0.0, 0.98))],
                  [Joint(dist, FLEX, (0.0, 1.33), driver=prox, coef=1.357)],
                  [Joint(tip, FLEX, (0.0, 1.5), driver=prox, coef=1.5)]]
        else:
            js = [j0 + [Joint(prox, FLEX, (0.0, 0.8))], [Joint(dist, FLEX, (0.0, 1.33))],
                  [Joint(tip, FLEX, (0.0, 1.6), driver=dist, coef=1.2)]]
        return _finger(name, (x, 0.0, z), lengths, 0.0095, js, parent=parent)

    # the thumb where the SVH's published kinematics put it: opposition about an axis 15 deg off the
    # hand's z through its base beside the wrist, then the flexion chain across the palm (the distal
    # phalanx's 30 mm assumed: the description gives no tip)
    opp, bend = (0.0, 0.259, 0.966), (0.0, -0.966, 0.259)
    thumb = _finger_through(
        "thumb", [(0.0169, 0.0131, 0.0), (0.0169, 0.025, 0.0444), (0.0569, 0.0321, 0.0709), (0.0817, 0.0365, 0.0872),
                  (0.1064, 0.0409, 0.1036)], 0.011,
        [[Joint("thumb_opposition", opp, (0.0, 0.99))], [Joint("thumb_flexion", bend, (0.0, 0.97))],
         [Joint("t_j3", bend, (0.0, 0.985), driver="thumb_flexion", coef=1.01511)],
         [Joint("t_j4", bend, (0.0, 1.406), driver="thumb_flexion", coef=1.44889)]])
    # the index spread is the actuated "finger spread" joint itself (the SVH's Finger_Spread)
    index = _finger(
        "index", (0.028, 0.0, 0.1), (0.048, 0.026, 0.03), 0.0095,
        [[Joint("spread", ABD, (0.0, 0.5)), Joint("index_proximal", FLEX, (0.0, 0.8))],
         [Joint("index_distal", FLEX, (0.0, 1.33))],
         [Joint("i_j14", FLEX, (0.0, 1.6), driver="index_distal", coef=1.0450)]])
    middle = f("middle", 0.009, (0.05, 0.03, 0.032), None, "middle_proximal", "middle_distal", "m_j15")
    fold = SubPalm("palm_fold", (-0.005, 0.0, 0.04), Joint("j5", TWIST, (0.0, 0.98), driver="thumb_opposition",
                                                                 coef=0.5), (0.022, 0.014, 0.032), (-0.02, 0.0, 0.03))
    ring = f("ring", -0.005, (0.048, 0.026, 0.03), -0.5, "ring", "r_j12", "r_j16", parent="palm_fold", z=0.06,
             ring_like=True)
    pinky = f("pinky", -0.025, (0.04, 0.022, 0.027), -1.0, "pinky", "p_j13", "p_j17", parent="palm_fold", z=0.055,
              ring_like=True)
    return HandDesign("schunk", (0.044, 0.016, 0.05), (0.0, 0.0, 0.05), 1.3,
                      (thumb, index, middle, ring, pinky), kp=3.0, kv=0.1, sub_palms=(fold,))


HANDS = {f.__name__: f for f in (inspire, allegro, xhand, schunk)}


def get_design(name: str) -> HandDesign:
    try:
        return HANDS[name]()
    except KeyError:
        raise AssetError(f"unknown hand {name!r}; built-in hands: {', '.join(sorted(HANDS))}, "
                         "or pass --hand-mjcf PATH --hand-spec YAML for your own") from None


def _keypoint_anchors(finger: Finger):
    """(segment index, z offset) of the finger's three knuckle keypoints and its tip."""
    n = len(finger.segments)
    if n >= 3:
        knuckles = [(i, 0.0) for i in range(n - 3, n)]
    elif n == 2:
        knuckles = [(0, 0.0), (1, 0.0), (1, 0.55 * finger.segments[1].length)]
    else:
        raise AssetError(f"finger {finger.name}: needs at least 2 segments")
    last = finger.segments[-1]
    return knuckles + [(n - 1, last.length + 0.5 * last.radius)]


def build_hand_spec(design: HandDesign, side: str = "right"):
    """MjSpec of one hand, its root body `palm` at the world origin, with a floating wrist."""
    import mujoco

    if side not in ("left", "right"):
        raise AssetError(f"hand side {side!r}: expected 'left' or 'right'")
    spec = mujoco.MjSpec()
    spec.compiler.degree = False  # every angle here is in radians
    spec.modelname = f"{design.name}_{side}"
    palm = spec.worldbody.add_body()
    palm.name = "palm"
    bodies = {"palm": palm}
    geoms = []

    def add_box(body, name, half, pos):
        g = body.add_geom()
        g.name, g.type, g.size, g.pos = name, mujoco.mjtGeom.mjGEOM_BOX, list(half), list(pos)
        geoms.append(g)

    add_box(palm, "palm_geom", design.palm_half, design.palm_pos)
    site = palm.add_site()
    site.name, site.pos = "kp_00", [0.0, 0.0, 0.0]
    joints, couplings = [], []

    def add_joint(body, j: Joint):
        jj = body.add_joint()
        jj.name, jj.type, jj.axis = j.name, mujoco.mjtJoint.mjJNT_HINGE, list(j.axis)
        jj.range, jj.limited = list(j.range), mujoco.mjtLimited.mjLIMITED_TRUE
        jj.armature, jj.damping = design.armature, [0.02, 0.0, 0.0]
        joints.append(j)
        if j.driver:
            couplings.append(j)

    for sp in design.sub_palms:
        b = bodies["palm"].add_body()
        b.name, b.pos = sp.name, list(sp.pos)
        add_joint(b, sp.joint)
        add_box(b, f"{sp.name}_geom", sp.half_size, sp.box_pos)
        bodies[sp.name] = b

    tips, kp_sites = [], {0: "kp_00"}
    for finger in design.fingers:
        parent = bodies[finger.parent]
        seg_bodies = []
        for i, seg in enumerate(finger.segments):
            b = parent.add_body()
            b.name = f"{finger.name}_{i}"
            if i == 0:
                b.pos, b.quat = list(finger.pos), list(finger.quat)
            else:
                b.pos, b.quat = [0.0, 0.0, finger.segments[i - 1].length], list(seg.quat)
            for j in seg.joints:
                add_joint(b, j)
            g = b.add_geom()
            g.name, g.type = f"{finger.name}_{i}_geom", mujoco.mjtGeom.mjGEOM_CAPSULE
            g.size, g.pos = [seg.radius, seg.length / 2, 0.0], [0.0, 0.0, seg.length / 2]
            geoms.append(g)
            seg_bodies.append(b)
            parent = b
        ids = HUMAN_KEYPOINTS[finger.name]
        for k, (si, z) in zip(ids, _keypoint_anchors(finger)):
            s = seg_bodies[si].add_site()
            s.name, s.pos = f"kp_{k:02d}", [0.0, 0.0, z]
            kp_sites[k] = s.name
        t = seg_bodies[-1].add_site()
        last = finger.segments[-1]
        t.name, t.pos, t.size = f"tip_{finger.name}", [0.0, 0.0, last.length + 0.5 * last.radius], [0.004, 0, 0]
        tips.append(t.name)

    volume = 0.0
    for g in geoms:
        r, h = g.size[0], g.size[1]
        volume += 8 * np.prod(g.size) if g.type == mujoco.mjtGeom.mjGEOM_BOX else np.pi * r * r * (2 * h + 4 * r / 3)
    for g in geoms:
        g.density = design.mass / volume
        g.contype, g.conaffinity, g.condim = HAND_CONTYPE, HAND_CONAFFINITY, 3
        g.friction = [1.0, 0.005, 0.0001]
        g.rgba = [0.2, 0.2, 0.22, 1.0] if g.name == "palm_geom" else [0.35, 0.35, 0.4, 1.0]

    for j in joints:
        if j.driver:
            eq = spec.add_equality()
            eq.name, eq.type = f"couple_{j.name}", mujoco.mjtEq.mjEQ_JOINT
            eq.name1, eq.name2 = j.name, j.driver
            eq.data = [j.offset, j.coef] + [0.0] * 10
        else:
            a = spec.add_actuator()
            a.name, a.target, a.trntype = f"act_{j.name}", j.name, mujoco.mjtTrn.mjTRN_JOINT
            a.set_to_position(kp=design.kp, kv=design.kv)
            a.ctrlrange, a.ctrllimited = list(j.range), mujoco.mjtLimited.mjLIMITED_TRUE
            a.forcerange, a.forcelimited = [-10 * design.kp, 10 * design.kp], mujoco.mjtLimited.mjLIMITED_TRUE
    if side == "right":  # designs are left hands
        mirror_spec(spec)
    add_floating_wrist(spec, "palm")
    for b in spec.bodies:
        if b.name:
            b.gravcomp = 1.0
    spec.modelname = f"{design.name}_{side}"
    return spec, HandInfo(
        name=design.name, side=side, wrist_joints=list(WRIST_JOINTS),
        finger_joints=[j.name for j in joints], actuated_joints=[j.name for j in joints if not j.driver],
        fingertips=tips, keypoint_sites=[kp_sites.get(k) for k in range(21)])


def _resolved_quat(spec, elem):
    """The element's orientation as a quaternion, whatever form (euler, axisangle, ...) it was given in."""
    import mujoco

    if elem.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
        q = mujoco.MjSpec.resolve_orientation(spec.compiler.degree, spec.compiler.eulerseq, elem.alt)
        elem.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
        return np.asarray(q)
    return np.asarray(elem.quat)


def mirror_spec(spec) -> None:
    """Reflect every body, joint, geom, site and frame of `spec` through the x-z plane, in place.

    Primitive geoms are symmetric, so their sizes stay; mesh geoms would need mirrored vertices and
    are refused (give the other side's file instead).
    """
    import mujoco

    M = MIRROR_Y

    def frame_like(e):
        e.pos = list(M @ np.asarray(e.pos))
        e.quat = list(mirror_quat(_resolved_quat(spec, e)))

    for b in spec.bodies:
        if b.name == "world":
            continue
        frame_like(b)
        if b.explicitinertial:
            b.ipos = list(M @ np.asarray(b.ipos))
            b.iquat = list(mirror_quat(np.asarray(b.iquat)))
    for j in spec.joints:
        j.pos = list(M @ np.asarray(j.pos))
        a = np.asarray(j.axis)
        if j.type == mujoco.mjtJoint.mjJNT_HINGE:
            j.axis = list(-M @ a)
        elif j.type == mujoco.mjtJoint.mjJNT_SLIDE:
            j.axis = list(M @ a)
    for g in spec.geoms:
        if g.type == mujoco.mjtGeom.mjGEOM_MESH:
            raise AssetError(f"geom {g.name!r} is a mesh: a mirrored copy needs mirrored vertices; "
                             "give the other side's model file in the hand spec instead")
        ft = np.asarray(g.fromto)
        if np.all(np.isfinite(ft)) and np.any(ft != 0):
            g.fromto = list(np.concatenate([M @ ft[:3], M @ ft[3:]]))
        frame_like(g)
    for s in spec.sites:
        frame_like(s)
    for f in spec.frames:
        frame_like(f)


def add_floating_wrist(spec, root: str, kp_pos: float = 1500.0, kv_pos: float = 80.0,
                       kp_rot: float = 25.0, kv_rot: float = 1.2, frame_quat=None) -> None:
    """Give body `root` three world-aligned slides and three hinges (XYZ), position actuated.

    `frame_quat` (w, x, y, z): the hand-convention frame in the root body's frame. The root body is
    then placed at the origin with the inverse rotation and the joint axes are expressed in its
    frame, so the slides stay world-aligned and the hinges' XYZ Euler angles are the hand frame's
    orientation (a rotated root body keeps working)."""
    import mujoco

    body = spec.body(root)
    if body is None:
        raise AssetError(f"floating wrist: no body named {root!r} in the hand model")
    existing = [j.name for j in body.joints]
    if existing:
        raise AssetError(f"body {root!r} already has joints {existing}; name them as wrist_joints in "
                         "the hand spec instead of adding a floating wrist")
    axes = np.eye(3)
    if frame_quat is not None:
        q = np.asarray(frame_quat, float) / np.linalg.norm(frame_quat)
        q_inv = np.array([q[0], -q[1], -q[2], -q[3]])
        body.pos, body.quat = [0.0, 0.0, 0.0], list(q_inv)
        body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
        # world axis e_i in the body frame is R_body^T e_i = row i of R_body (R_body = R(q_inv));
        # the transpose (its columns, R_body e_i) moved the slides along R_body^2 e_i
        axes = _quat_mat(q_inv)
    for name, kind, axis in zip(WRIST_JOINTS, ["slide"] * 3 + ["hinge"] * 3, list(axes) + list(axes)):
        j = body.add_joint()
        j.name, j.axis = name, list(axis)
        j.type = mujoco.mjtJoint.mjJNT_SLIDE if kind == "slide" else mujoco.mjtJoint.mjJNT_HINGE
        j.armature = 0.05 if kind == "slide" else 5e-3
        j.damping = [1.0 if kind == "slide" else 0.05, 0.0, 0.0]
        if kind == "hinge":
            j.range, j.limited = [-4 * np.pi, 4 * np.pi], mujoco.mjtLimited.mjLIMITED_FALSE
        a = spec.add_actuator()
        a.name, a.target, a.trntype = f"act_{name}", name, mujoco.mjtTrn.mjTRN_JOINT
        if kind == "slide":
            a.set_to_position(kp=kp_pos, kv=kv_pos)
            a.ctrlrange, a.ctrllimited = [-2.0, 2.0], mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            a.set_to_position(kp=kp_rot, kv=kv_rot)


SIDE_KEYS = ("root_body", "fingertips", "keypoints", "wrist_joints", "mjcf", "frame", "collision_groups",
             "home_wrist", "finger_kp", "finger_kv", "finger_armature", "finger_damping")
USER_HAND_KEYS = set(SIDE_KEYS) | {"name", "left", "right", "left_mjcf"}


def _user_hand_config(spec_yaml: Path, side: str) -> dict:
    """The YAML's settings for `side`: its `left:`/`right:` section over the flat keys (one-line errors)."""
    import yaml

    try:
        cfg = yaml.safe_load(spec_yaml.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise AssetError(f"{spec_yaml}: not valid YAML{where}: {problem}") from None
    cfg = {} if cfg is None else cfg
    if not isinstance(cfg, dict):
        raise AssetError(f"{spec_yaml}: expected a mapping of keys (root_body, fingertips, ... or left:/right: "
                         f"sections), got a {type(cfg).__name__}")
    unknown = sorted(set(map(str, cfg)) - USER_HAND_KEYS)
    if unknown:
        raise AssetError(f"{spec_yaml}: unknown keys {unknown}; expected {sorted(USER_HAND_KEYS)}")
    out = {k: v for k, v in cfg.items() if k not in ("left", "right")}
    sec = cfg.get(side)
    if sec is not None:
        if not isinstance(sec, dict):
            raise AssetError(f"{spec_yaml}: section {side!r} must be a mapping (root_body, fingertips, keypoints, "
                             "wrist_joints, mjcf, frame)")
        bad = sorted(set(map(str, sec)) - set(SIDE_KEYS))
        if bad:
            raise AssetError(f"{spec_yaml}: section {side!r}: unknown keys {bad}; expected {list(SIDE_KEYS)}")
        out.update(sec)
    if side == "left" and "mjcf" not in (sec or {}) and cfg.get("left_mjcf"):
        out["mjcf"] = cfg["left_mjcf"]
    elif side == "left" and "mjcf" not in (sec or {}):
        out.pop("mjcf", None)
    out["_has_section"] = sec is not None
    for key in ("root_body", "fingertips"):
        if key not in out:
            raise AssetError(f"{spec_yaml}: missing key {key!r} for the {side} hand (expected root_body, fingertips, "
                             "optional keypoints, wrist_joints, mjcf, frame; flat or in left:/right: sections)")
    if not isinstance(out["fingertips"], (list, dict)) or not out["fingertips"]:
        raise AssetError(f"{spec_yaml}: fingertips must be a non-empty list (thumb, index, middle, ring, pinky "
                         "order) or a mapping finger -> name")
    if out.get("keypoints") is not None and not isinstance(out["keypoints"], dict):
        raise AssetError(f"{spec_yaml}: keypoints must be a mapping human keypoint index (0..20) -> name")
    if out.get("wrist_joints") is not None and not isinstance(out["wrist_joints"], list):
        raise AssetError(f"{spec_yaml}: wrist_joints must be a list of 6 joint names")
    return out


def _frame_quat(spec_yaml: Path, frame) -> np.ndarray | None:
    """The hand-convention frame in the root body's frame (w, x, y, z) from `frame:` (rotation or axes)."""
    if frame is None:
        return None
    from fold_warp.geometry import mat_to_quat

    if not isinstance(frame, dict):
        raise AssetError(f"{spec_yaml}: frame must be a mapping: {{rotation: [w, x, y, z]}} or axes "
                         "{x: [..], z: [..]} (the hand frame's axes in the root body's frame)")
    try:
        if "rotation" in frame:
            q = np.asarray(frame["rotation"], float).reshape(4)
            if not np.linalg.norm(q) > 0:
                raise ValueError("zero quaternion")
            return q / np.linalg.norm(q)
        ax = {k: np.asarray(frame[k], float).reshape(3) for k in ("x", "y", "z") if k in frame}
        if len(ax) < 2:
            raise ValueError("give rotation, or two of the axes x, y, z")
        if "x" in ax and "z" in ax:
            z = ax["z"] / np.linalg.norm(ax["z"])
            x = ax["x"] - z * (ax["x"] @ z)
            x /= np.linalg.norm(x)
            y = np.cross(z, x)
        elif "x" in ax:
            x = ax["x"] / np.linalg.norm(ax["x"])
            y = ax["y"] - x * (ax["y"] @ x)
            y /= np.linalg.norm(y)
            z = np.cross(x, y)
        else:
            y = ax["y"] / np.linalg.norm(ax["y"])
            z = ax["z"] - y * (ax["z"] @ y)
            z /= np.linalg.norm(z)
            x = np.cross(y, z)
        return np.asarray(mat_to_quat(np.stack([x, y, z], 1)), float)
    except (ValueError, TypeError, KeyError) as e:
        raise AssetError(f"{spec_yaml}: frame {frame!r}: {e}") from None


def _resolve_mesh(fname: str, base: Path):
    """A URDF/MJCF mesh reference (relative, absolute or package://) as an existing path, or None."""
    f = fname
    for pre in ("package://", "package:/", "file://"):
        if f.startswith(pre):
            f = f[len(pre):]
            break
    cand = [Path(f)] if Path(f).is_absolute() else []
    parts = Path(f).parts
    for root in (base, base.parent):
        for k in range(len(parts)):  # package://<pkg>/meshes/x.stl: try with and without leading folders
            cand.append(root.joinpath(*parts[k:]))
    return next((c.resolve() for c in cand if c.is_file()), None)


def _read_urdf(path: Path):
    """A URDF with its mesh paths resolved (package:// included), visual elements whose mesh is
    missing dropped with a warning, static tip links kept: MjSpec."""
    import tempfile
    import warnings
    import xml.etree.ElementTree as ET

    import mujoco

    try:
        tree = ET.parse(path)
    except ET.ParseError as e:
        raise AssetError(f"{path}: not valid URDF/XML: {e}") from None
    robot = tree.getroot()
    for inertial in robot.iter("inertial"):  # an <inertial> without <inertia> (MuJoCo needs one)
        if inertial.find("inertia") is None:
            ET.SubElement(inertial, "inertia", {k: "1e-7" if k in ("ixx", "iyy", "izz") else "0"
                                                for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")})
    skipped, missing = [], []
    for link in robot.iter("link"):
        for kind in ("visual", "collision"):
            for el in list(link.findall(kind)):
                mesh = el.find("geometry/mesh")
                if mesh is None:
                    continue
                found = _resolve_mesh(mesh.get("filename", ""), path.parent)
                ok = found is not None and found.suffix.lower() in (".stl", ".obj", ".msh")
                if ok:
                    mesh.set("filename", str(found))
                elif kind == "visual":
                    link.remove(el)
                    skipped.append(mesh.get("filename", ""))
                else:
                    missing.append(mesh.get("filename", ""))
    if missing:
        raise AssetError(f"{path}: collision meshes not found or not STL/OBJ: {missing[:5]}")
    if skipped:
        warnings.warn(f"{path.name}: skipped {len(skipped)} visual meshes that are missing or not STL/OBJ "
                      f"(e.g. {skipped[0]})", stacklevel=3)
    mj = robot.find("mujoco")
    if mj is None:
        mj = ET.SubElement(robot, "mujoco")
    comp = mj.find("compiler")
    if comp is None:
        comp = ET.SubElement(mj, "compiler")
    comp.set("fusestatic", "false")  # fingertip links on fixed joints stay bodies
    comp.set("discardvisual", "false")
    comp.set("strippath", "false")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d) / path.name
        tree.write(tmp)
        try:
            return mujoco.MjSpec.from_file(str(tmp))
        except Exception as e:
            raise AssetError(f"{path}: MuJoCo could not read the hand model: {str(e).strip().splitlines()[0]}") from None


def _read_mjcf(path: Path):
    """An MJCF hand; mesh assets whose files are missing are dropped with the (visual) geoms using
    them, with a warning; a collision geom's missing mesh is an error."""
    import warnings

    import mujoco

    try:
        spec = mujoco.MjSpec.from_file(str(path))
        return spec
    except Exception as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if "mesh" not in first.lower() and "file" not in first.lower():
            raise AssetError(f"{path}: MuJoCo could not read the hand model: {first}") from None
    # parse without the mesh files, then drop the missing ones
    try:
        spec = mujoco.MjSpec.from_string(path.read_text())
    except Exception as e:
        raise AssetError(f"{path}: MuJoCo could not read the hand model: {str(e).strip().splitlines()[0]}") from None
    meshdir = Path(spec.meshdir) if spec.meshdir else Path()
    meshdir = meshdir if meshdir.is_absolute() else path.parent / meshdir
    gone = set()
    for mesh in list(spec.meshes):
        f = Path(mesh.file)
        f = f if f.is_absolute() else meshdir / f
        if f.is_file():
            mesh.file = str(f.resolve())
        else:
            gone.add(mesh.name)
    for g in list(spec.geoms):
        if g.type == mujoco.mjtGeom.mjGEOM_MESH and g.meshname in gone:
            if g.contype or g.conaffinity:
                raise AssetError(f"{path}: geom {g.name or g.meshname!r} collides but its mesh file is missing")
            spec.delete(g)
    for mesh in list(spec.meshes):
        if mesh.name in gone:
            spec.delete(mesh)
    spec.meshdir = ""
    warnings.warn(f"{path.name}: skipped {len(gone)} missing visual meshes (e.g. {sorted(gone)[0]})", stacklevel=3)
    return spec


def _check_frame(spec, root: str, tips: list, spec_yaml: Path, side: str, q_frame) -> None:
    """Fingers along the hand frame's +z and the thumb towards +x (README Conventions), with the
    YAML's frame applied: else a one-line error with the frame rotation that would fit."""
    import mujoco

    try:
        m = spec.compile()
    except ValueError as e:
        raise AssetError(f"hand model: MuJoCo could not compile it: {str(e).strip().splitlines()[0]}") from None
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    rb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root)
    Rr, pr = d.xmat[rb].reshape(3, 3), d.xpos[rb]
    P = np.array([Rr.T @ (d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, t)] - pr) for t in tips])
    if len(P) < 2:
        return
    z = P.mean(0)
    if np.linalg.norm(z) < 1e-6:
        return
    z /= np.linalg.norm(z)
    xt = P[0] - P[1:].mean(0)
    x = xt - z * (xt @ z)
    if np.linalg.norm(x) < 1e-6:
        return
    x /= np.linalg.norm(x)
    Rq = np.eye(3) if q_frame is None else _quat_mat(q_frame)  # hand frame axes in the root frame
    zf, xf = Rq.T @ z, Rq.T @ x
    if zf[2] > np.cos(np.radians(50)) and xf[0] > np.cos(np.radians(60)):
        return
    from fold_warp.geometry import mat_to_quat

    fit = np.asarray(mat_to_quat(np.stack([x, np.cross(z, x), z], 1)), float)
    fit = np.round(fit / np.linalg.norm(fit), 4).tolist()
    raise AssetError(
        f"{spec_yaml}: the {side} hand's frame does not follow the convention (fingers along +z, thumb "
        f"towards +x): in the {'given frame' if q_frame is not None else 'root body ' + repr(root) + ' frame'} the "
        f"fingers point along {np.round(zf, 2).tolist()} and the thumb along {np.round(xf, 2).tolist()}; add "
        f"`frame: {{rotation: {fit}}}` (w, x, y, z of the hand frame in the root body's frame) to the "
        f"{side} section")


def _quat_mat(q):
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def load_user_hand(mjcf: str | Path, spec_yaml: str | Path, side: str = "right"):
    """A user's hand (MJCF or URDF, compiled by MuJoCo) described by a small YAML file.

    YAML keys, flat (both sides) or per side in ``left:`` / ``right:`` sections (a section's keys
    override the flat ones): ``root_body`` (the palm/wrist body), ``fingertips`` (site or body names in
    the order thumb, index, middle, ring, pinky, or a mapping finger -> name), ``keypoints``
    (human keypoint index 0..20 -> site or body name, optional), ``wrist_joints`` (six joint names if
    the file has its own floating wrist; absent: one is added), ``mjcf`` (the side's file, relative to
    the YAML; the right one defaults to --hand-mjcf; flat ``left_mjcf`` too; a left hand without a file
    is the mirrored right one), ``frame`` (the hand-convention frame in the root body's frame:
    ``{rotation: [w, x, y, z]}`` or axes ``{x: [...], z: [...]}``; absent: checked against the
    convention), ``collision_groups`` (geom groups that collide; default: the file's own
    contype/conaffinity, visual geoms never), ``home_wrist`` (6 values for the file's own wrist joints).
    """
    import mujoco

    if side not in ("left", "right"):
        raise AssetError(f"hand side {side!r}: expected 'left' or 'right'")
    mjcf, spec_yaml = Path(mjcf), Path(spec_yaml)
    for p, what in ((mjcf, "hand model (--hand-mjcf)"), (spec_yaml, "hand spec (--hand-spec)")):
        if not p.is_file():
            raise AssetError(f"{what}: file {p} does not exist")
    cfg = _user_hand_config(spec_yaml, side)
    path, mirror = mjcf, False
    if cfg.get("mjcf"):
        path = (spec_yaml.parent / str(cfg["mjcf"])).resolve()
        if not path.is_file():
            raise AssetError(f"{spec_yaml}: {side} mjcf: file {path} does not exist")
    elif side == "left":
        mirror = True
    spec = _read_urdf(path) if path.suffix.lower() == ".urdf" else _read_mjcf(path)
    spec.compiler.degree = False if path.suffix.lower() == ".urdf" else spec.compiler.degree
    if mirror:
        if cfg["_has_section"]:
            raise AssetError(f"{spec_yaml}: section 'left' names no mjcf: give the left hand's file there "
                             "(its names are the left file's own)")
        mirror_spec(spec)
    body_names = {b.name for b in spec.bodies}
    site_names = {s.name for s in spec.sites}
    joint_names = {j.name for j in spec.joints}
    root = cfg["root_body"]
    if root not in body_names:
        raise AssetError(f"{spec_yaml}: {side} root_body {root!r} not found in {path.name} "
                         f"(bodies: {sorted(n for n in body_names if n)[:20]})")

    def as_site(name, what):
        if isinstance(name, dict):  # {body: NAME, pos: [x, y, z]}: a site on the body at that offset
            b, pos = name.get("body"), name.get("pos", [0.0, 0.0, 0.0])
            if b not in body_names:
                raise AssetError(f"{spec_yaml}: {side} {what} {name!r}: no body named {b!r} in {path.name}")
            s = spec.body(b).add_site()
            s.name, s.pos = f"{what}_{b}_{len(site_names)}", [float(v) for v in pos]
            site_names.add(s.name)
            return s.name
        name = str(name)
        if name in site_names:
            return name
        if name in body_names:  # make a site at the body origin so every lookup is a site
            s = spec.body(name).add_site()
            s.name = f"{what}_{name}"
            site_names.add(s.name)
            return s.name
        raise AssetError(f"{spec_yaml}: {side} {what} {name!r} is neither a site nor a body in {path.name}")

    ft = cfg["fingertips"]
    if isinstance(ft, dict):
        bad = [f for f in ft if f not in FINGERS]
        if bad:
            raise AssetError(f"{spec_yaml}: fingertips: unknown fingers {bad}; expected {list(FINGERS)}")
        tip_fingers = [f for f in FINGERS if f in ft]
        tip_names = [ft[f] for f in tip_fingers]
    else:
        if len(ft) > 5:
            raise AssetError(f"{spec_yaml}: fingertips: {len(ft)} names, at most 5 (thumb, index, middle, ring, pinky)")
        tip_fingers, tip_names = list(FINGERS[:len(ft)]), list(ft)
    tips = [as_site(n, "tip") for n in tip_names]
    kps = [None] * 21
    for k, n in (cfg.get("keypoints") or {}).items():
        try:
            k = int(k)
        except (TypeError, ValueError):
            raise AssetError(f"{spec_yaml}: keypoint index {k!r}: expected 0..20") from None
        if not 0 <= k <= 20:
            raise AssetError(f"{spec_yaml}: keypoint index {k}: expected 0..20")
        kps[k] = as_site(n, "kp")
    for f, n in zip(tip_fingers, tips):  # the tips are the human tip keypoints unless given
        kps[HUMAN_KEYPOINTS[f][3]] = kps[HUMAN_KEYPOINTS[f][3]] or n
    q_frame = _frame_quat(spec_yaml, cfg.get("frame"))
    wrist = cfg.get("wrist_joints")
    if wrist:
        missing = [w for w in wrist if w not in joint_names]
        if missing or len(wrist) != 6:
            raise AssetError(f"{spec_yaml}: wrist_joints must name 6 joints of {path.name}; missing: {missing}")
    else:
        _check_frame(spec, root, tips, spec_yaml, side, q_frame)
        par = spec.body(root).parent
        while par is not None and par.name != "world":  # e.g. a URDF's fixed 'root' link above it
            if list(par.joints) or np.any(np.asarray(par.pos) != 0) or np.any(_resolved_quat(spec, par) != [1, 0, 0, 0]):
                raise AssetError(f"{spec_yaml}: root_body {root!r} hangs below {par.name!r}, which moves or is "
                                 f"offset in {path.name}: the floating wrist needs the top body (or name wrist_joints)")
            par = par.parent
        add_floating_wrist(spec, root, frame_quat=q_frame if q_frame is not None else (1.0, 0.0, 0.0, 0.0))
        wrist = list(WRIST_JOINTS)
    for b in spec.bodies:
        if b.name != "world":
            b.gravcomp = 1.0
    groups = cfg.get("collision_groups")
    n_coll = 0
    for g in spec.geoms:
        collides = (g.group in groups) if groups is not None else bool(g.contype or g.conaffinity)
        if collides:
            g.contype, g.conaffinity = HAND_CONTYPE, HAND_CONAFFINITY
            g.condim = max(3, g.condim)
            n_coll += 1
        else:  # visual only
            g.contype, g.conaffinity = 0, 0
    if n_coll == 0:
        raise AssetError(f"{spec_yaml}: no geom of the {side} hand collides (contype/conaffinity all 0"
                         f"{'' if groups is None else ', none in collision_groups ' + str(groups)})")
    act_targets = {a.target for a in spec.actuators}
    fingers = [j.name for j in spec.joints if j.name not in wrist and j.type in (
        mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)]
    # a URDF carries no armature or damping: its light distal links (a few grams, ~1e-7 kg m^2), driven
    # only through the mimic coupling, then chatter (real Inspire: 170 rad/s, 2.4 rad past the limits,
    # 4.4 rad off the coupling in 1 s of sim check): the built-in hands' values where the URDF has none
    # (set before compiling, so the constraint's inertia estimate includes them); the YAML's always win
    is_urdf = path.suffix.lower() == ".urdf"
    for j in spec.joints:
        if j.name not in fingers:
            continue
        if "finger_armature" in cfg or (is_urdf and j.armature == 0):
            j.armature = float(cfg.get("finger_armature", 2e-3))
        if "finger_damping" in cfg or (is_urdf and j.damping[0] == 0):
            j.damping = [float(cfg.get("finger_damping", 0.02)), 0.0, 0.0]
    followers = {e.name1 for e in spec.equalities if e.type == mujoco.mjtEq.mjEQ_JOINT}  # URDF mimic joints
    if not act_targets & set(fingers):  # a URDF has no actuators: position servos on the driving joints
        kp, kv = float(cfg.get("finger_kp", 1.5)), float(cfg.get("finger_kv", 0.05))
        for j in spec.joints:
            if j.name in fingers and j.name not in followers:
                a = spec.add_actuator()
                a.name, a.target, a.trntype = f"act_{j.name}", j.name, mujoco.mjtTrn.mjTRN_JOINT
                a.set_to_position(kp=kp, kv=kv)
                if j.limited != mujoco.mjtLimited.mjLIMITED_FALSE and j.range[1] > j.range[0]:
                    a.ctrlrange, a.ctrllimited = list(j.range), mujoco.mjtLimited.mjLIMITED_TRUE
                a.forcerange, a.forcelimited = [-10 * kp, 10 * kp], mujoco.mjtLimited.mjLIMITED_TRUE
                act_targets.add(j.name)
    extra = {"tip_fingers": tip_fingers, "user": True, "n_collision_geoms": n_coll,
             "frame_quat": None if q_frame is None else [float(v) for v in q_frame]}
    if cfg.get("home_wrist") is not None:
        extra["home_wrist"] = [float(v) for v in cfg["home_wrist"]]
    return spec, HandInfo(name=cfg.get("name", mjcf.stem), side=side, wrist_joints=list(wrist),
                          finger_joints=fingers, actuated_joints=[j for j in fingers if j in act_targets],
                          fingertips=tips, keypoint_sites=kps, root_body=root, extra=extra)
