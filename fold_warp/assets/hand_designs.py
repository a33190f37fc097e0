"""The built-in robot hands (Inspire, Allegro, XHand, Schunk SVH) as `HandDesign`s, in the left
hand's frame (`fold_warp.assets.hand_spec` builds and mirrors them)."""

from __future__ import annotations

import numpy as np

from fold_warp.assets.hand_spec import ABD, FLEX, TWIST, Finger, HandDesign, Joint, Segment, SubPalm
from fold_warp.errors import AssetError
from fold_warp.geometry import axis_angle_quat, quat_mul, quat_to_mat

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
