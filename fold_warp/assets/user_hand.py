"""A user's own hand: an MJCF or URDF file (compiled by MuJoCo) and a small YAML naming its parts
(`load_user_hand`), brought to the built-in hands' conventions (`fold_warp.assets.hand_spec`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fold_warp.assets.hand_spec import (FINGERS, HAND_CONAFFINITY, HAND_CONTYPE, HUMAN_KEYPOINTS, WRIST_JOINTS,
                                        HandInfo, add_floating_wrist, mirror_spec, quat_mat, resolved_quat)
from fold_warp.errors import AssetError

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
    Rq = np.eye(3) if q_frame is None else quat_mat(q_frame)  # hand frame axes in the root frame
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
            if list(par.joints) or np.any(np.asarray(par.pos) != 0) or np.any(resolved_quat(spec, par) != [1, 0, 0, 0]):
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
