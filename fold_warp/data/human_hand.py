"""A procedural human hand skeleton (not MANO): 21 keypoints from a wrist pose and five flexions.

Used by the synthetic demonstration generator. The skeleton is written in the left hand's frame
(x towards the thumb, y the palm normal, z from the wrist to the fingers); the right hand is its
mirror image through the x-z plane, exactly like the robot hands in `fold_warp.assets.hands`.
Bone lengths are those of an adult hand (middle finger 9.7 cm, palm 9.3 cm).

Each finger flexes with one scalar s (0 = straight, 1 = fist), distributed over its three joints.
"""

from __future__ import annotations

import numpy as np

from fold_warp.geometry import MIRROR_Y

FINGER_ORDER = ("thumb", "index", "middle", "ring", "pinky")
# keypoint indices (base, 2nd, 3rd, tip) per finger, ARCTIC/MANO order
KEYPOINTS = {"index": (1, 2, 3, 17), "middle": (4, 5, 6, 18), "pinky": (7, 8, 9, 20),
             "ring": (10, 11, 12, 19), "thumb": (13, 14, 15, 16)}
# base position (left hand frame), bone lengths, splay (rad about +y), joint angles at s = 1
_FINGERS = {
    "index": ((0.024, 0.0, 0.090), (0.042, 0.025, 0.021), 0.10, (1.45, 1.7, 1.1)),
    "middle": ((0.0, 0.0, 0.093), (0.046, 0.029, 0.022), 0.0, (1.45, 1.7, 1.1)),
    "ring": ((-0.016, 0.0, 0.087), (0.043, 0.027, 0.021), -0.10, (1.45, 1.7, 1.1)),
    "pinky": ((-0.033, 0.0, 0.078), (0.034, 0.021, 0.019), -0.20, (1.45, 1.7, 1.1)),
    "thumb": ((0.022, 0.012, 0.028), (0.042, 0.032, 0.028), None, (0.7, 0.8, 1.0)),
}
_THUMB_DIR = np.array([0.7, 0.2, 0.68]) / np.linalg.norm([0.7, 0.2, 0.68])
# finger radius at the (base, 2nd, 3rd, tip) keypoints: joints are inside the finger, the tip
# keypoint is on the skin
RADII = (0.0095, 0.0085, 0.0075, 0.0)
PALM_RADIUS = 0.012


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _base_frame(name: str) -> np.ndarray:
    base, _, splay, _ = _FINGERS[name]
    if splay is not None:
        c, s = np.cos(splay), np.sin(splay)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    z = _THUMB_DIR
    k = np.cross(z, np.array([-0.5, 1.0, 0.0]))  # opposition: the tip moves towards the palm/fingers
    k /= np.linalg.norm(k)
    x = -k  # flexion is about the base frame's -x axis, as for the fingers
    return np.stack([x, np.cross(z, x), z], axis=1)


_BASE = {n: _base_frame(n) for n in FINGER_ORDER}


def finger_points_local(name: str, s: np.ndarray) -> np.ndarray:
    """(..., 4, 3) base, 2nd, 3rd keypoint and tip of one finger (left hand frame) at flexion s."""
    s = np.asarray(s, dtype=np.float64)
    base, lengths, _, angles = _FINGERS[name]
    R = np.broadcast_to(_BASE[name], s.shape + (3, 3))
    p = np.broadcast_to(np.asarray(base), s.shape + (3,))
    out = [p]
    for L, a in zip(lengths, angles):
        # flexion about -x: R_x(-theta) turns +z towards +y (the palm)
        R = R @ _rot_x(-a * s)
        p = p + R[..., :, 2] * L
        out.append(p)
    return np.stack(out, axis=-2)


def keypoints_local(flex: np.ndarray) -> np.ndarray:
    """(..., 21, 3) keypoints in the left hand frame for flexions (..., 5) in FINGER_ORDER."""
    flex = np.asarray(flex, dtype=np.float64)
    out = np.zeros(flex.shape[:-1] + (21, 3))
    for i, name in enumerate(FINGER_ORDER):
        pts = finger_points_local(name, flex[..., i])
        out[..., KEYPOINTS[name], :] = pts
    return out


def to_world(local: np.ndarray, side: str, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Left-hand-frame points (..., P, 3) -> world, for a hand of `side` whose frame is (rot, pos)."""
    p = local @ MIRROR_Y if side == "right" else local
    return np.einsum("...ij,...pj->...pi", rot, p) + pos[..., None, :]


def bone_samples(kp: np.ndarray, per_bone: int = 4):
    """Points along every finger bone and over the palm, with radii and human link ids.

    kp: (..., 21, 3). Returns points (..., S, 3), radius (S,), link (S,) where link follows
    `fold_warp.data.demo.LINK_BONES` (0 palm, 1..15 phalanges).
    """
    from fold_warp.data.demo import LINK_BONES, PALM_KEYPOINTS

    pts, rad, link = [], [], []
    r_of = {}
    for name in FINGER_ORDER:
        for k, r in zip(KEYPOINTS[name], RADII):
            r_of[k] = r
    t = np.linspace(0.0, 1.0, per_bone + 1)[1:]  # exclude the bone's start (the previous bone's end)
    for lid, (a, b) in enumerate(LINK_BONES):
        if lid == 0:
            continue
        pa, pb = kp[..., a, :], kp[..., b, :]
        seg = pa[..., None, :] + (pb - pa)[..., None, :] * t[:, None]
        pts.append(seg)
        rad.append(r_of[a] + (r_of[b] - r_of[a]) * t)
        link.append(np.full(per_bone, lid))
    # palm: wrist, the four knuckles and points between the wrist and each knuckle
    palm = [kp[..., k, :] for k in PALM_KEYPOINTS]
    palm += [0.5 * (kp[..., 0, :] + kp[..., k, :]) for k in PALM_KEYPOINTS[1:]]
    pts.append(np.stack(palm, axis=-2))
    rad.append(np.full(len(palm), PALM_RADIUS))
    link.append(np.zeros(len(palm), dtype=int))
    return np.concatenate(pts, axis=-2), np.concatenate(rad), np.concatenate(link)
