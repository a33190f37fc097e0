"""Hand models as MuJoCo specs: the design data model, the spec builder, mirroring, the floating wrist.

Hand frame (at the wrist): +z points from the wrist to the fingers and +x towards the thumb; the
palm faces +y on the left hand and -y on the right hand. Designs (`HandDesign`, the built-in ones in
`fold_warp.assets.hand_designs`) are written in the left hand's frame: every finger flexes about its
segment's -x axis (positive angle = flexion towards the palm) and abducts about its segment's +y
axis; a finger segment is a capsule along its body's +z from the joint to the next joint.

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

import numpy as np

from fold_warp.errors import AssetError
from fold_warp.geometry import MIRROR_Y, mirror_quat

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


def resolved_quat(spec, elem):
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
        e.quat = list(mirror_quat(resolved_quat(spec, e)))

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
        axes = quat_mat(q_inv)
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


def quat_mat(q):
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
