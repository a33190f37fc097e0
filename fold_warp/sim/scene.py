"""Bimanual scene: two floating robot hands + an articulated object + a table, via mujoco.MjSpec.

Names carry the prefixes ``lh_``, ``rh_`` and ``obj_``. Control runs at 60 Hz with 2 physics
substeps (timestep 1/120 s). Hands collide with the object, the table and the support, never with
themselves or each other (contype/conaffinity bits); the object's two parts never collide
(parent-child filter).

`load_task_scene` is the one place that turns a task and a demo source into (clip, scene) for
retargeting, the environment, training and evaluation: the object is the demo source's own model
when it has one (`fold_warp.assets.demo_objects`), else the built-in object of that name where the
source allows it (`fold_warp.data.source`: asked for, or a synthetic layout); when the clip's object
does not rest on the table (z = 0), a fixed ``support`` box is placed under its lowest resting pose
over the clip's whole source sequence (`support_for_clip`), the hands' home pose is raised with it,
and ``scene.meta`` records both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fold_warp.assets.hands import WRIST_JOINTS, HandInfo, build_hand_spec, get_design, load_user_hand
from fold_warp.assets.objects import Anchors, ArticulatedObject, get_object
from fold_warp.errors import AssetError

CONTROL_HZ = 60
SUBSTEPS = 2
TIMESTEP = 1.0 / (CONTROL_HZ * SUBSTEPS)
MAX_DOF = 60
PREFIX = {"left": "lh_", "right": "rh_"}

# home pose: hands above the table at either side of the object, palms down, fingers along +y
_HOME_WRIST = {
    "right": (np.array([0.3, -0.2, 0.25]), np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]]).T),
    "left": (np.array([-0.3, -0.2, 0.25]), np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]).T),
}




def control_substeps(rate_hz: float, timestep: float = TIMESTEP) -> int:
    """Physics steps of `timestep` in one control step at `rate_hz` (60 Hz: 2, 20 Hz: 6); a rate that
    is not a whole number of physics steps is a SimulationError."""
    from fold_warp.errors import SimulationError

    n = 1.0 / (float(rate_hz) * float(timestep)) if rate_hz > 0 else 0.0
    if n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-6:
        raise SimulationError(f"control rate {rate_hz:g} Hz: expected a whole number of {1.0 / timestep:g} Hz physics "
                              f"steps per control step (e.g. 60, 40, 30, 20 Hz)")
    return int(round(n))


TABLE_CLEARANCE = 0.01  # m: a clip whose object rests lower than this above z = 0 rests on the table
SUPPORT_MARGIN = 0.01  # m added around the object's footprint
SUPPORT_THICKNESS = 0.1  # m (DexMachina's support box is 0.1 m thick)
# the object is at rest (set down, not carried) while it moves slower than REST_SPEED and turns slower
# than REST_TURN for REST_S of demonstration time; a lid may swing meanwhile (the root is what rests)
REST_SPEED = 0.02  # m/s
REST_TURN = 0.2  # rad/s
REST_S = 0.1  # s
SUPPORT_LEVEL_TOL = 0.005  # m: resting poses this close above the support's top make its footprint
SUPPORT_GAP_WARN = 0.01  # m: a clip starting this far above its support, or dipping this far into it, is warned about


@dataclass(frozen=True)
class Support:
    """A fixed box under the clip's lowest resting pose (world frame, m)."""

    top: float  # z of the top face
    center: tuple  # (x, y)
    size: tuple  # (sx, sy) full extents
    thickness: float = SUPPORT_THICKNESS
    origin: str = ""  # how it was decided
    frame: int = -1  # the source frame of the pose it is under
    start_gap: float = 0.0  # m the object's lowest point is above the top at the clip's first frame

    def to_dict(self) -> dict:
        return {"top": round(float(self.top), 6), "center": [round(float(c), 6) for c in self.center],
                "size": [round(float(c), 6) for c in self.size], "thickness": round(float(self.thickness), 6),
                "origin": self.origin, "frame": int(self.frame), "start_gap": round(float(self.start_gap), 6)}


def object_world_points(obj, pos, quat, alpha) -> np.ndarray:
    """Both parts' surface-mesh vertices in the world for one object state."""
    from fold_warp.data.demo import hinge_rot
    from fold_warp.geometry import quat_to_mat

    R = quat_to_mat(np.asarray(quat, np.float64))
    top = np.asarray(obj.part_mesh(0).vertices) @ (R @ hinge_rot(alpha)).T
    bottom = np.asarray(obj.part_mesh(1).vertices) @ R.T
    return np.concatenate([top, bottom]) + np.asarray(pos, np.float64)


def resting_frames(demo) -> np.ndarray:
    """(T,) bool: the demonstration's frames at which its object is at rest (REST_SPEED, REST_TURN,
    held for REST_S), in the demonstration's own time so that neither the control rate nor the
    task's motion speed moves the support."""
    from fold_warp.data.clips import angular_velocity
    from fold_warp.geometry import quat_to_mat

    T, dt = demo.T, 1.0 / demo.fps
    rest = np.zeros(T, bool)
    if T < 2:
        return rest
    v = np.linalg.norm(np.diff(demo.object_pos, axis=0), axis=1) / dt
    w = np.linalg.norm(angular_velocity(quat_to_mat(demo.object_quat), dt)[:-1], axis=1)
    still = (v < REST_SPEED) & (w < REST_TURN)  # (T - 1,) the step from frame i to i + 1
    n = min(T - 1, max(1, int(round(REST_S * demo.fps))))
    for i in np.flatnonzero(np.convolve(still, np.ones(n, int), "valid") == n):
        rest[i:i + n + 1] = True
    return rest


def support_for_clip(obj, clip, footprint: dict | None = None, sequence=None) -> Support | None:
    """The support under the lowest resting pose of the clip's whole source sequence (`sequence`, the
    uncropped `Demo`; without it, of the clip's own frames), its lowest pose when the object never
    rests, or None when that is on the table. Not the first frame's: a clip may start with the object
    held in the air and set it down lower later (the support would then be inside it). Not the clip's
    own frames alone: a clip cut from the middle of a carry (the synthetic mixer-30-200) has slow
    frames in the air, and the support went under one of them, 9 cm above the table the object
    started on. Footprint: the object's over its resting poses at that level plus a margin, or the
    task's `support`. Warns when the clip starts well above the support or dips well into it."""
    import warnings

    d = clip.demo
    seq = d if sequence is None else sequence
    s0 = seq.frame_range[0] if seq.frame_range else 0
    f0 = d.frame_range[0] if d.frame_range else 0

    def lowest(demo, frames):
        pts = {i: object_world_points(obj, demo.object_pos[i], demo.object_quat[i], demo.articulation[i])
               for i in frames}
        return pts, np.array([pts[i][:, 2].min() for i in frames])

    clip_pts, low = lowest(d, range(d.T))  # the clip's own frames: where it starts, how far it dips
    rest = resting_frames(seq)
    cand = np.flatnonzero(rest) if rest.any() else np.arange(seq.T)
    pts, low_c = (clip_pts, low[cand]) if seq is d else lowest(seq, cand)
    k = int(cand[np.argmin(low_c)])
    top = float(low_c.min())
    if top < TABLE_CLEARANCE:
        return None
    pose = f"lowest resting pose (source frame {s0 + k})" if rest.any() else \
        f"lowest pose (source frame {s0 + k}; the object never rests in the clip's sequence)"
    if footprint:
        c, sz, where = tuple(footprint["center"]), tuple(footprint["size"]), "task support footprint"
    else:
        on = cand[low_c <= top + SUPPORT_LEVEL_TOL]
        xy = np.concatenate([pts[i][:, :2] for i in on])
        lo, hi = xy.min(0) - SUPPORT_MARGIN, xy.max(0) + SUPPORT_MARGIN
        c, sz, where = tuple((lo + hi) / 2), tuple(hi - lo), "object footprint over its resting poses at that level"
    name = getattr(clip.task, "name", "clip")
    gap = float(low[0] - top)
    if gap > SUPPORT_GAP_WARN:
        warnings.warn(f"task {name}: the object starts {gap * 100:.1f} cm above its support (held in the air at "
                      f"source frame {f0}); the support is under its {pose}", stacklevel=3)
    j = int(np.argmin(low))
    if top - low[j] > SUPPORT_GAP_WARN:
        warnings.warn(f"task {name}: the object dips {(top - low[j]) * 1000:.0f} mm below its support's top at source "
                      f"frame {f0 + j} (moving; the support is under its {pose})", stacklevel=3)
    return Support(top=top, center=c, size=sz, thickness=min(SUPPORT_THICKNESS, top),
                   origin=f"top = lowest object point at its {pose}; {where}", frame=s0 + k, start_gap=gap)


@dataclass
class HandIndex:
    """Model indices of one hand (all int arrays, in the composed scene)."""

    info: HandInfo
    wrist_qpos: np.ndarray
    wrist_dof: np.ndarray
    finger_qpos: np.ndarray
    actuated_qpos: np.ndarray
    wrist_act: np.ndarray
    finger_act: np.ndarray
    fingertip_site: np.ndarray
    keypoint_site: np.ndarray  # (21,), -1 where the hand lacks that keypoint
    geoms: np.ndarray
    bodies: np.ndarray
    ctrl_lo: np.ndarray
    ctrl_hi: np.ndarray


@dataclass
class Scene:
    """A compiled bimanual scene and the indices everything downstream needs."""

    spec: object
    model: object  # mujoco.MjModel
    hand_name: str
    obj: ArticulatedObject
    anchors: Anchors
    hands: dict  # side -> HandIndex
    obj_root_qpos: int  # address of the free joint (7 qpos: pos, quat wxyz)
    obj_root_dof: int
    obj_hinge_qpos: int
    obj_hinge_dof: int
    obj_bodies: dict  # "bottom"/"top" -> body id
    home_qpos: np.ndarray
    home_ctrl: np.ndarray
    meta: dict = field(default_factory=dict)

    def info(self) -> dict:
        m = self.model
        return {
            "hand": self.hand_name, "object": self.obj.name,
            "nq": int(m.nq), "nv": int(m.nv), "nu": int(m.nu), "nbody": int(m.nbody), "ngeom": int(m.ngeom),
            "neq": int(m.neq), "anchors": len(self.anchors), "timestep": float(m.opt.timestep),
            "substeps": SUBSTEPS, "control_hz": CONTROL_HZ,
            "hands": {
                side: {"nu": int(len(h.wrist_act) + len(h.finger_act)), "n_finger_actuators": int(len(h.finger_act)),
                       "n_finger_joints": int(len(h.finger_qpos)), "fingertips": list(h.info.fingertips),
                       "keypoints": int((h.keypoint_site >= 0).sum())}
                for side, h in self.hands.items()},
        }

    def to_xml(self) -> str:
        return self.spec.to_xml()


def _ids(model, kind, names):
    import mujoco

    out = []
    for n in names:
        i = mujoco.mj_name2id(model, kind, n)
        if i < 0:
            raise AssetError(f"scene: {kind.name} {n!r} not found after composition")
        out.append(i)
    return np.asarray(out, dtype=np.int64)


def _wrist_euler(rot: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rot).as_euler("XYZ")


def build_scene(hand: str = "allegro", obj: str | ArticulatedObject = "box", *, n_anchors: int = 256,
                anchor_seed: int = 0, hand_mjcf: str | Path | None = None,
                hand_spec: str | Path | None = None, support: Support | None = None,
                home_object: tuple | None = None) -> Scene:
    """Compose and compile the scene. `hand` names a built-in hand unless `hand_mjcf` is given.
    `support` adds a fixed box (and raises the hands' home pose to its top); `home_object`
    (pos, quat wxyz, alpha) is the object's home state (default: resting closed on the table)."""
    import mujoco

    if (hand_mjcf is None) != (hand_spec is None):
        raise AssetError("a user hand needs both --hand-mjcf PATH and --hand-spec YAML")
    obj = get_object(obj) if isinstance(obj, str) else obj
    spec = mujoco.MjSpec()
    spec.compiler.degree = False  # every angle here is in radians
    spec.modelname = f"fold_{hand if hand_mjcf is None else Path(hand_mjcf).stem}_{obj.name}"
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.iterations = 20
    spec.option.ls_iterations = 8
    spec.compiler.autolimits = True

    table = spec.worldbody.add_geom()
    table.name, table.type = "table", mujoco.mjtGeom.mjGEOM_BOX
    table.size, table.pos = [0.6, 0.5, 0.02], [0.0, 0.0, -0.02]
    table.contype, table.conaffinity, table.condim = 1, 3, 3
    table.rgba = [0.8, 0.75, 0.65, 1.0]
    if support is not None:
        sup = spec.worldbody.add_geom()
        sup.name, sup.type = "support", mujoco.mjtGeom.mjGEOM_BOX
        sup.size = [support.size[0] / 2, support.size[1] / 2, support.thickness / 2]
        sup.pos = [support.center[0], support.center[1], support.top - support.thickness / 2]
        sup.contype, sup.conaffinity, sup.condim = 1, 3, 3
        sup.friction = [0.8, 0.005, 0.0001]
        sup.rgba = [0.55, 0.5, 0.45, 1.0]
    light = spec.worldbody.add_light()
    light.pos, light.dir = [0, -0.5, 1.5], [0, 0.3, -1]

    infos = {}
    for side in ("left", "right"):
        if hand_mjcf is None:
            hspec, info = build_hand_spec(get_design(hand), side)
        else:
            hspec, info = load_user_hand(hand_mjcf, hand_spec, side)
        frame = spec.worldbody.add_frame()
        spec.attach(hspec, prefix=PREFIX[side], frame=frame)
        infos[side] = info
    obj_frame = spec.worldbody.add_frame()
    obj.add_to_body(obj_frame, prefix="obj_", spec=spec)

    try:
        model = spec.compile()
    except ValueError as e:
        raise AssetError(f"scene {spec.modelname}: MuJoCo could not compile it: {e}") from e
    if model.nv > MAX_DOF:
        raise AssetError(f"scene {spec.modelname}: {model.nv} DoF > {MAX_DOF} allowed per world "
                         "(two hands + object); use a hand with fewer joints")

    J, A, S, G, B = (mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_SITE,
                     mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_BODY)
    hands = {}
    for side, info in infos.items():
        p = PREFIX[side]
        wj = _ids(model, J, [p + n for n in info.wrist_joints])
        fj = _ids(model, J, [p + n for n in info.finger_joints])
        aj = _ids(model, J, [p + n for n in info.actuated_joints])
        act_of_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)
                        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
        missing = [info.wrist_joints[i] for i, j in enumerate(wj) if int(j) not in act_of_joint]
        if missing:
            raise AssetError(f"hand {info.name} ({side}): wrist joints {missing} have no actuator")
        root = mujoco.mj_name2id(model, B, p + info.root_body)
        bodies = np.asarray([b for b in range(model.nbody) if _is_descendant(model, b, root)], dtype=np.int64)
        geoms = np.asarray([g for g in range(model.ngeom) if model.geom_bodyid[g] in set(bodies.tolist())],
                           dtype=np.int64)
        kp = np.asarray([mujoco.mj_name2id(model, S, p + n) if n else -1 for n in info.keypoint_sites],
                        dtype=np.int64)
        finger_act = np.asarray([act_of_joint[int(j)] for j in aj if int(j) in act_of_joint], dtype=np.int64)
        wrist_act = np.asarray([act_of_joint[int(j)] for j in wj], dtype=np.int64)
        acts = np.concatenate([wrist_act, finger_act])
        lo, hi = model.actuator_ctrlrange[acts].T.copy()
        unlimited = ~model.actuator_ctrllimited[acts].astype(bool)
        lo[unlimited], hi[unlimited] = -np.inf, np.inf
        hands[side] = HandIndex(
            info=info, wrist_qpos=model.jnt_qposadr[wj], wrist_dof=model.jnt_dofadr[wj],
            finger_qpos=model.jnt_qposadr[fj], actuated_qpos=model.jnt_qposadr[aj], wrist_act=wrist_act,
            finger_act=finger_act, fingertip_site=_ids(model, S, [p + n for n in info.fingertips]),
            keypoint_site=kp, geoms=geoms, bodies=bodies, ctrl_lo=lo, ctrl_hi=hi)

    root_j = mujoco.mj_name2id(model, J, "obj_root")
    hinge_j = mujoco.mj_name2id(model, J, "obj_hinge")
    home = model.qpos0.copy()
    ra = model.jnt_qposadr[root_j]
    if home_object is None:
        b = obj.bounds()
        home[ra:ra + 7] = [-(b[0, 0] + b[1, 0]) / 2, -(b[0, 2] + b[1, 2]) / 2, obj.rest_height() + 1e-3,
                           np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0]
        # lid slightly ajar: resting exactly on the hinge limit (distance 0) is a knife edge where C
        # MuJoCo and MuJoCo-Warp may activate the limit one step apart
        home[model.jnt_qposadr[hinge_j]] = obj.alpha_range[0] + 0.01
    else:
        pos, quat, alpha = home_object
        home[ra:ra + 3], home[ra + 3:ra + 7] = pos, np.asarray(quat) / np.linalg.norm(quat)
        lo_a, hi_a = obj.alpha_range
        home[model.jnt_qposadr[hinge_j]] = float(np.clip(alpha, lo_a + 0.01, hi_a - 0.01))
    lift = np.array([0.0, 0.0, support.top if support is not None else 0.0])
    ctrl = np.zeros(model.nu)
    for side, h in hands.items():
        if hand_mjcf is None or list(h.info.wrist_joints) == list(WRIST_JOINTS):
            # built-in hands and user hands on the added floating wrist (its frame is the convention's)
            pos, rot = _HOME_WRIST[side]
            home[h.wrist_qpos] = np.concatenate([pos + lift, _wrist_euler(rot)])
        elif h.info.extra.get("home_wrist") is not None:  # the file's own wrist joints: the YAML's values
            home[h.wrist_qpos] = np.asarray(h.info.extra["home_wrist"], float)
        ctrl[h.wrist_act] = home[h.wrist_qpos]
        for a in h.finger_act:
            j = model.actuator_trnid[a, 0]
            lo_j, hi_j = model.jnt_range[j] if model.jnt_limited[j] else (0.0, 0.0)
            home[model.jnt_qposadr[j]] = np.clip(0.0, lo_j, hi_j)
            ctrl[a] = home[model.jnt_qposadr[j]]
    anchors = obj.sample_anchors(n_anchors, anchor_seed)
    describe = getattr(obj, "describe", None)
    meta = {"object": describe() if describe else {"object": obj.name, "source": "built-in",
                                                   "alpha_range": [float(a) for a in obj.alpha_range]},
            "support": None if support is None else support.to_dict()}
    return Scene(spec=spec, model=model, hand_name=infos["right"].name, obj=obj, anchors=anchors, hands=hands,
                 obj_root_qpos=int(model.jnt_qposadr[root_j]), obj_root_dof=int(model.jnt_dofadr[root_j]),
                 obj_hinge_qpos=int(model.jnt_qposadr[hinge_j]), obj_hinge_dof=int(model.jnt_dofadr[hinge_j]),
                 obj_bodies={"bottom": mujoco.mj_name2id(model, B, "obj_bottom"),
                             "top": mujoco.mj_name2id(model, B, "obj_top")},
                 home_qpos=home, home_ctrl=ctrl, meta=meta)


def object_for_source(source, name: str, alpha_data=None) -> ArticulatedObject:
    """The demo source's own model of object `name`, else the built-in object where the source allows
    it (`DemoSource.object_model` raises where it does not)."""
    model = source.object_model(name) if source is not None else None
    if model is None:
        return get_object(name)
    from fold_warp.assets.demo_objects import load_demo_object

    return load_demo_object(model[0], model[1], alpha_data)


def load_task_scene(task, root=None, format: str | None = None, hand: str = "allegro", *, rate_hz: float = 60.0,
                    n_anchors: int = 256, anchor_seed: int = 0, hand_mjcf=None, hand_spec=None, **loader_kw):
    """(clip, scene) of a task on a demo source: the clip (`fold_warp.data.clips`), the object from the
    source's own model (else built in where allowed), the support under the clip's lowest resting
    pose; the one place retargeting, the environment, training, evaluation and profiling get them
    from. `loader_kw`: the loader's options and ``builtin_object`` (`fold_warp.data.source`)."""
    from fold_warp.data.clips import make_clip
    from fold_warp.data.tasks import Task, load_task
    from fold_warp.data.source import resolve_source

    task = task if isinstance(task, Task) else load_task(task)
    source = resolve_source(root, format, task, **loader_kw)
    sequence = source.load_demo(task.sequence, task.name)
    clip = make_clip(sequence, task, rate_hz)
    obj = object_for_source(source, task.object, clip.articulation)
    lo, hi = obj.alpha_range
    if clip.articulation.min() < lo - 1e-6 or clip.articulation.max() > hi + 1e-6:
        import warnings

        warnings.warn(f"task {task.name}: articulation [{clip.articulation.min():.3f}, {clip.articulation.max():.3f}] "
                      f"rad leaves the {obj.name} hinge range [{lo:.3f}, {hi:.3f}]", stacklevel=2)
    support = support_for_clip(obj, clip, task.support, sequence)
    home = None
    if support is not None:
        home = (clip.object_pos[0], clip.object_quat[0], float(clip.articulation[0]))
    scene = build_scene(hand, obj, n_anchors=n_anchors, anchor_seed=anchor_seed, hand_mjcf=hand_mjcf,
                        hand_spec=hand_spec, support=support, home_object=home)
    scene.meta["source"] = source.describe()
    return clip, scene


def _is_descendant(model, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return root == 0 and body == 0
