"""Human keypoints -> robot hand references (wrist pose, finger joints, robot keypoints, contacts).

For every control step of a clip and each hand:

1. wrist: the robot palm frame takes the human wrist frame (both use x = thumb side, z = fingers,
   palm +y left / -y right), shifted by a per-hand mounting offset that puts the robot's knuckle
   row where the human's is (or the offset given in the config);
2. fingers: damped least squares (Levenberg-Marquardt) on the actuated (driver) joints, coupled
   joints following their equality constraints, joint limits enforced by projection, matching the
   robot fingertips to the human fingertips and, with a lower weight, the robot's intermediate
   keypoints to the human ones scaled by the robot/human finger-length ratio; warm-started from the
   previous step, so the solution is temporally coherent;
3. temporal smoothing (Gaussian over control steps) of the finger joints;
4. penetration repair: MuJoCo's collision detection at the demo object pose; every hand geom more
   than `penetration_tol` inside the object or the table is pushed out along the contact normal by
   a joint least-squares step over wrist and finger joints (wrist moves regularised), repeated until
   clear.

Demo contacts (per human link, part frame) are mapped to robot links through the keypoint
correspondence (the robot body that carries the bone's proximal keypoint; the palm for link 0).
References are cached as ``.npz`` keyed by the content of every input (`input_digest`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from fold_warp.data.clips import Clip
from fold_warp.data.demo import LINK_BONES, N_LINKS, SIDES
from fold_warp.errors import DataError
from fold_warp.geometry import quat_to_mat

FINGER_TIP_KEYPOINT = {"thumb": 16, "index": 17, "middle": 18, "ring": 19, "pinky": 20}
KNUCKLES = (1, 4, 7, 10)  # index, middle, pinky, ring MCP
INTERMEDIATE = {"index": (2, 3), "middle": (5, 6), "pinky": (8, 9), "ring": (11, 12), "thumb": (14, 15)}
BASE = {"index": 1, "middle": 4, "pinky": 7, "ring": 10, "thumb": 13}
FORMAT_VERSION = 1


@dataclass(frozen=True)
class RetargetConfig:
    damping: float = 1e-4  # LM damping (m^2 / rad^2)
    iters_first: int = 60
    iters: int = 12
    smooth_sigma: float = 1.0  # control steps; 0 = no smoothing
    penetration_tol: float = 0.002  # m
    repair_iters: int = 25
    mount_offset: tuple | None = None  # hand frame, m; None = align the knuckle rows

    def key(self) -> str:
        return hashlib.sha1(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:10]


@dataclass
class Reference:
    """Per control step targets of both robot hands for one clip."""

    hand: str
    task: str
    rate_hz: float
    qpos: np.ndarray  # (N, nq) whole scene: hands at the reference, object at the demo state
    ctrl: np.ndarray  # (N, nu) position-actuator targets
    wrist_qpos: dict  # side -> (N, 6)
    finger_qpos: dict  # side -> (N, n_finger_joints), HandInfo.finger_joints order
    keypoints: dict  # side -> (N, 21, 3) robot keypoint sites (NaN where the hand lacks one)
    fingertips: dict  # side -> (N, n_tips, 3)
    contact_links: dict  # side -> (N, n_robot_links, 4): part-frame xyz + part id (-1 none)
    robot_links: dict  # side -> list of body names (the rows of contact_links)
    metrics: dict
    config: dict = field(default_factory=dict)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"qpos": self.qpos, "ctrl": self.ctrl}
        for side in SIDES:
            for name in ("wrist_qpos", "finger_qpos", "keypoints", "fingertips", "contact_links"):
                arrays[f"{name}.{side}"] = getattr(self, name)[side]
        meta = {"format": FORMAT_VERSION, "hand": self.hand, "task": self.task, "rate_hz": self.rate_hz,
                "robot_links": self.robot_links, "metrics": self.metrics, "config": self.config}
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Reference":
        path = Path(path)
        if not path.exists():
            raise DataError(f"reference file not found: {path}")
        try:
            z = np.load(path, allow_pickle=False)
            meta = json.loads(str(z["meta"]))
        except Exception as e:  # noqa: BLE001
            raise DataError(f"{path}: not a fold_warp reference (.npz with meta): {e}") from e
        if meta.get("format") != FORMAT_VERSION:
            raise DataError(f"{path}: reference format {meta.get('format')}, this version reads {FORMAT_VERSION}")
        per = {name: {s: z[f"{name}.{s}"] for s in SIDES}
               for name in ("wrist_qpos", "finger_qpos", "keypoints", "fingertips", "contact_links")}
        return cls(hand=meta["hand"], task=meta["task"], rate_hz=meta["rate_hz"], qpos=z["qpos"], ctrl=z["ctrl"],
                   robot_links=meta["robot_links"], metrics=meta["metrics"], config=meta["config"], **per)


def _wrist_rot(euler_xyz) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("XYZ", euler_xyz).as_matrix()


def continuous_euler_xyz(rots: np.ndarray, seed=None) -> np.ndarray:
    """Intrinsic XYZ Euler angles (the floating wrist's hinges) without jumps between frames:
    per frame the closer of the two solutions to the previous one (to `seed` (3,) for the first,
    default its own principal angles), unwrapped by 2 pi."""
    from scipy.spatial.transform import Rotation

    e = Rotation.from_matrix(rots).as_euler("XYZ")
    out = np.empty_like(e)
    prev = e[0] if seed is None else np.asarray(seed, np.float64)
    for i, a in enumerate(e):
        alt = np.array([a[0] + np.pi, np.pi - a[1], a[2] + np.pi])
        best = None
        for cand in (a, alt):
            c = cand + 2 * np.pi * np.round((prev - cand) / (2 * np.pi))
            if best is None or np.abs(c - prev).sum() < np.abs(best - prev).sum():
                best = c
        out[i] = prev = best
    return out


class _HandKinematics:
    """Index bookkeeping of one hand in the scene model for the IK."""

    def __init__(self, scene, side: str):
        import mujoco

        m = scene.model
        h = scene.hands[side]
        self.h = h
        self.wrist_q, self.wrist_v = h.wrist_qpos, h.wrist_dof
        fj = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, scene_prefix(side) + n) for n in h.info.finger_joints]
        self.finger_q = m.jnt_qposadr[fj]
        # couplings: joint equality q1 = offset + coef * q2
        coupled = {}
        for e in range(m.neq):
            if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and m.eq_obj1id[e] in fj and m.eq_obj2id[e] >= 0:
                coupled[int(m.eq_obj1id[e])] = (int(m.eq_obj2id[e]), float(m.eq_data[e][1]), float(m.eq_data[e][0]))
        self.drivers = [j for j in fj if j not in coupled]
        self.coupled = [(j, *coupled[j]) for j in fj if j in coupled]
        self.driver_q = m.jnt_qposadr[self.drivers]
        self.driver_v = m.jnt_dofadr[self.drivers]
        self.lo = np.where(m.jnt_limited[self.drivers], m.jnt_range[self.drivers, 0], -np.pi)
        self.hi = np.where(m.jnt_limited[self.drivers], m.jnt_range[self.drivers, 1], np.pi)
        col = {j: i for i, j in enumerate(self.drivers)}
        # a driver's range also keeps every joint it drives within that joint's range
        for j, dj, c, o in self.coupled:
            if dj in col and m.jnt_limited[j] and c != 0:
                a, b = sorted(((m.jnt_range[j, 0] - o) / c, (m.jnt_range[j, 1] - o) / c))
                self.lo[col[dj]] = max(self.lo[col[dj]], a)
                self.hi[col[dj]] = min(self.hi[col[dj]], b)
        # (dof, driver column, coefficient): chain rule through the couplings
        self.dof_cols = [(int(m.jnt_dofadr[j]), col[j], 1.0) for j in self.drivers]
        self.dof_cols += [(int(m.jnt_dofadr[j]), col[d], c) for j, d, c, _ in self.coupled if d in col]
        self.coupled_q = [(int(m.jnt_qposadr[j]), int(m.jnt_qposadr[d]), c, o) for j, d, c, o in self.coupled]
        self.fj_all = fj
        names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s): s for s in range(m.nsite)}
        pre = scene_prefix(side)
        self.tips = []  # (site id, human keypoint)
        # which finger each tip is: the hand spec's order (user hands: HandInfo.extra["tip_fingers"]),
        # else the built-in hands' tip_<finger> names
        tip_fingers = h.info.extra.get("tip_fingers") or [
            t.split("tip_")[-1] if "tip_" in t else None for t in h.info.fingertips]
        for tname, finger in zip(h.info.fingertips, tip_fingers):
            if finger in FINGER_TIP_KEYPOINT and (pre + tname) in names:
                self.tips.append((names[pre + tname], FINGER_TIP_KEYPOINT[finger]))
        self.inter = []  # (site id, human keypoint, finger)
        for finger, ks in INTERMEDIATE.items():
            for k in ks:
                s = int(h.keypoint_site[k])
                if s >= 0:
                    self.inter.append((s, k, finger))
        self.geoms = set(int(g) for g in h.geoms)
        self._chain = {}

    def chain_drivers(self, m, geom: int) -> list:
        """Driver columns that move `geom` (its body's ancestor joints, through the couplings)."""
        key = int(geom)
        if key not in self._chain:
            body, joints = int(m.geom_bodyid[geom]), set()
            while body > 0:
                for j in range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body]):
                    joints.add(j)
                body = int(m.body_parentid[body])
            col = {j: i for i, j in enumerate(self.drivers)}
            cols = {col[j] for j in joints if j in col}
            cols |= {col[dj] for j, dj, _, _ in self.coupled if j in joints and dj in col}
            self._chain[key] = sorted(cols)
        return self._chain[key]

    def set_fingers(self, qpos, drivers):
        qpos[self.driver_q] = drivers
        for qa, qd, c, o in self.coupled_q:
            qpos[qa] = o + c * qpos[qd]

    def driver_jac(self, jac_full):
        J = np.zeros((jac_full.shape[0], len(self.drivers)))
        for dof, c, coef in self.dof_cols:
            J[:, c] += coef * jac_full[:, dof]
        return J


def scene_prefix(side: str) -> str:
    from fold_warp.sim.scene import PREFIX

    return PREFIX[side]


def _mount_offsets(scene, kin, clip, config):
    """Hand-frame offset of the robot palm origin from the human wrist, per side."""
    import mujoco

    out, scales = {}, {}
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = scene.home_qpos
    mujoco.mj_kinematics(m, d)
    for side in SIDES:
        k = kin[side]
        # the hand frame (x = thumb side, z = fingers), which the human wrist frame is matched to: the
        # root body's frame turned by the hand's `frame:` (user hands whose root body is rotated)
        fq = k.h.info.extra.get("frame_quat")
        R = d.xmat[k.h.bodies[0]].reshape(3, 3) @ (np.eye(3) if fq is None else quat_to_mat(np.asarray(fq, float)))
        p0 = d.xpos[k.h.bodies[0]]
        sites = [int(k.h.keypoint_site[i]) for i in KNUCKLES if k.h.keypoint_site[i] >= 0]
        scales[side] = {}
        if config.mount_offset is not None:
            out[side] = np.asarray(config.mount_offset, float)
        elif sites and clip.joints[side] is not None:
            robot = np.mean([R.T @ (d.site_xpos[s] - p0) for s in sites], axis=0)
            J = clip.joints[side]
            have = [i for i in KNUCKLES if k.h.keypoint_site[i] >= 0]
            human = np.einsum("nji,nj->ni", clip.wrist_rot[side], J[:, have].mean(axis=1) - clip.wrist_pos[side]).mean(0)
            out[side] = human - robot
        else:
            out[side] = np.zeros(3)
        # robot / human length of each finger (base keypoint -> tip), for the intermediate targets
        if clip.joints[side] is not None:
            for s_tip, k_tip in k.tips:
                finger = [f for f, kk in FINGER_TIP_KEYPOINT.items() if kk == k_tip][0]
                sb = int(k.h.keypoint_site[BASE[finger]])
                if sb < 0:
                    continue
                chain = [BASE[finger], *INTERMEDIATE[finger]]
                chain_sites = [int(k.h.keypoint_site[c]) for c in chain] + [s_tip]
                if min(chain_sites) < 0:
                    continue
                robot_len = sum(np.linalg.norm(d.site_xpos[b] - d.site_xpos[a])
                                for a, b in zip(chain_sites[:-1], chain_sites[1:]))
                hj = clip.joints[side]
                hchain = chain + [k_tip]
                human_len = np.median(sum(np.linalg.norm(hj[:, b] - hj[:, a], axis=-1)
                                          for a, b in zip(hchain[:-1], hchain[1:])))
                scales[side][finger] = float(robot_len / max(human_len, 1e-6))
    return out, scales


def retarget(scene, clip: Clip, config: RetargetConfig = RetargetConfig(), progress: bool = False) -> Reference:
    """Robot references for both hands of `scene` over `clip` (see the module docstring)."""
    import mujoco
    from scipy.ndimage import gaussian_filter1d

    if clip.joints["left"] is None or clip.joints["right"] is None:
        raise DataError(f"retarget {clip.task.name}: the demo has no finger keypoints (load it with processed "
                        "joints or a MANO model); wrist frames alone cannot drive the fingers")
    if clip.demo.object_name != scene.obj.name:
        raise DataError(f"retarget: the scene holds {scene.obj.name!r}, the clip shows {clip.demo.object_name!r}")
    m = scene.model
    d = mujoco.MjData(m)
    kin = {s: _HandKinematics(scene, s) for s in SIDES}
    offsets, scales = _mount_offsets(scene, kin, clip, config)
    N = clip.n_steps
    wrist = {}
    for side in SIDES:
        R = clip.wrist_rot[side]
        wrist[side] = np.concatenate([clip.wrist_pos[side] + R @ offsets[side], continuous_euler_xyz(R)], axis=1)
    obj_q = np.concatenate([clip.object_pos, clip.object_quat, clip.articulation[:, None]], axis=1)

    def place(t, qpos):
        qpos[scene.obj_root_qpos:scene.obj_root_qpos + 7] = obj_q[t, :7]
        qpos[scene.obj_hinge_qpos] = obj_q[t, 7]

    targets = {side: _targets(clip, side, kin[side], scales[side]) for side in SIDES}
    drivers = {s: np.clip(np.zeros(len(kin[s].drivers)), kin[s].lo, kin[s].hi) for s in SIDES}
    fingers = {s: np.zeros((N, len(kin[s].drivers))) for s in SIDES}
    jacp = np.zeros((3, m.nv))
    it = range(N)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"retarget {scene.hand_name} {clip.task.name}", unit="step")
    qpos = scene.home_qpos.copy()
    for t in it:
        place(t, qpos)
        for side in SIDES:
            k = kin[side]
            qpos[k.wrist_q] = wrist[side][t]
            # the first step starts from several postures (straight, half and mostly curled),
            # later steps from the previous solution and from the same posture re-solved
            starts = [k.lo + f * (k.hi - k.lo) for f in (0.0, 0.25, 0.5)] + [np.clip(0, k.lo, k.hi)] if t == 0 \
                else [drivers[side]]
            best = None
            for q0 in starts:
                q, cost = _solve_fingers(m, d, qpos, k, targets[side][t], q0, jacp,
                                         config.iters_first if t == 0 else config.iters, config.damping)
                if best is None or cost < best[1]:
                    best = (q, cost)
            drivers[side] = best[0]
            fingers[side][t] = best[0]
    if config.smooth_sigma > 0 and N > 2:
        for side in SIDES:
            fingers[side] = np.clip(gaussian_filter1d(fingers[side], config.smooth_sigma, axis=0, mode="nearest"),
                                    kin[side].lo, kin[side].hi)

    # penetration repair, and the final state of every step
    obj_geoms = set(range(m.ngeom)) - kin["left"].geoms - kin["right"].geoms
    hand_of_geom = {g: s for s in SIDES for g in kin[s].geoms}
    qpos_all = np.zeros((N, m.nq))
    repaired = 0
    # the wrist correction of one step is the starting point of the next, decaying back to the
    # human wrist when no longer needed, so repaired wrists move smoothly
    delta = {s: np.zeros(6) for s in SIDES}
    for t in range(N):
        place(t, qpos)
        for side in SIDES:
            qpos[kin[side].wrist_q] = wrist[side][t] + 0.9 * delta[side]
            kin[side].set_fingers(qpos, fingers[side][t])
        _, did = _repair(m, d, qpos, kin, hand_of_geom, obj_geoms, config, scene.obj_bodies["bottom"])
        repaired += did
        for side in SIDES:
            delta[side] = qpos[kin[side].wrist_q] - wrist[side][t]
        qpos_all[t] = qpos
    if config.smooth_sigma > 0 and N > 2:
        for side in SIDES:
            wq = kin[side].wrist_q
            qpos_all[:, wq] = wrist[side] + gaussian_filter1d(qpos_all[:, wq] - wrist[side], 2 * config.smooth_sigma,
                                                              axis=0, mode="nearest")
    pen_max = 0.0
    for t in range(N):  # smoothing may push a few steps back in: repair those once more
        depth = _depth(m, d, qpos_all[t], hand_of_geom, obj_geoms, 0.0)[0]
        if depth > config.penetration_tol:
            q = qpos_all[t].copy()
            d2, _ = _repair(m, d, q, kin, hand_of_geom, obj_geoms, config, scene.obj_bodies["bottom"])
            if d2 < depth:
                qpos_all[t], depth = q, d2
        pen_max = max(pen_max, depth)

    return _assemble(scene, clip, kin, qpos_all, d, config, offsets, scales, pen_max, repaired)


def _solve_fingers(m, d, qpos, k, targets, q, jacp, iters, damping):
    """Levenberg-Marquardt on one hand's driver joints (projected onto the limits)."""
    import mujoco

    cost = np.inf
    for _ in range(iters + 1):
        k.set_fingers(qpos, q)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        rows, jac = [], []
        for (site, w, tgt) in targets:
            mujoco.mj_jacSite(m, d, jacp, None, site)
            rows.append(w * (tgt - d.site_xpos[site]))
            jac.append(w * k.driver_jac(jacp))
        e, J = np.concatenate(rows), np.concatenate(jac)
        cost = float(e @ e)
        if _ == iters:
            break
        step = np.linalg.solve(J.T @ J + damping * np.eye(J.shape[1]), J.T @ e)
        q = np.clip(q + step, k.lo, k.hi)
        if np.abs(step).max() < 1e-5:
            k.set_fingers(qpos, q)
            break
    return q, cost


def _targets(clip, side, k, scales):
    """Per step list of (site, weight, world target) for one hand."""
    J = clip.joints[side]
    out = []
    base = {f: J[:, BASE[f]] for f in BASE}
    for t in range(clip.n_steps):
        rows = [(s, 1.0, J[t, kp]) for s, kp in k.tips]
        for s, kp, finger in k.inter:
            sc = scales.get(finger, 1.0)
            rows.append((s, 0.2, base[finger][t] + sc * (J[t, kp] - base[finger][t])))
        out.append(rows)
    return out


def _penetrations(m, d, hand_of_geom, obj_geoms, tol):
    """Hand-geom contacts deeper than `tol`: (side, dist, point, normal pointing out of the other geom)."""
    out = []
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if c.dist >= -tol:
            continue
        if g1 in hand_of_geom and g2 in obj_geoms:
            out.append((hand_of_geom[g1], g1, float(c.dist), c.pos.copy(), -c.frame[:3].copy()))
        elif g2 in hand_of_geom and g1 in obj_geoms:
            out.append((hand_of_geom[g2], g2, float(c.dist), c.pos.copy(), c.frame[:3].copy()))
    return out


def _depth(m, d, qpos, hand_of_geom, obj_geoms, tol):
    import mujoco

    d.qpos[:] = qpos
    mujoco.mj_fwdPosition(m, d)
    pens = _penetrations(m, d, hand_of_geom, obj_geoms, tol)
    return (max(-p[2] for p in pens) if pens else 0.0), pens


def _repair(m, d, qpos, kin, hand_of_geom, obj_geoms, config, obj_body: int = 0):
    """Push hand geoms out of the object/table (qpos in place); returns (remaining depth m, repaired?).

    Per iteration, for every penetrating hand geom: a finger geom opens the joints of its own
    chain towards straight (bisection on the blend, smallest opening that clears it); a palm
    geom, or a finger that stays inside even when straight, moves the wrist out along the
    contact normal by the depth. The fingertips therefore leave their targets only as far as
    needed to stop penetrating."""
    depth, pens = _depth(m, d, qpos, hand_of_geom, obj_geoms, config.penetration_tol)
    if depth <= config.penetration_tol:
        return depth, False
    best_q, best_depth = qpos.copy(), depth
    for _ in range(config.repair_iters):
        geoms = {}
        for side, g, dist, pos, normal in pens:
            if g not in geoms or dist < geoms[g][1]:
                geoms[g] = (side, dist, normal)
        for g, (side, dist, normal) in sorted(geoms.items(), key=lambda kv: kv[1][1]):
            k = kin[side]
            cols = k.chain_drivers(m, g)

            before = _depth(m, d, qpos, hand_of_geom, obj_geoms, config.penetration_tol)[0]

            def geom_depth(q):
                """This geom's depth, or inf when the move pushes anything deeper than before."""
                dd, pp = _depth(m, d, q, hand_of_geom, obj_geoms, config.penetration_tol)
                own = max([-p[2] for p in pp if p[1] == g], default=0.0)
                return own if dd <= max(before, config.penetration_tol) + 1e-6 else np.inf

            if geom_depth(qpos) <= config.penetration_tol:
                continue  # cleared by an earlier move in this iteration
            moved = False
            if cols:  # open the geom's chain towards straight, or close it fully, as little as needed
                q_ik = qpos[k.driver_q].copy()
                for target in (np.clip(0.0, k.lo, k.hi), k.hi):
                    q_end = q_ik.copy()
                    q_end[cols] = target[cols]
                    trial = qpos.copy()
                    k.set_fingers(trial, q_end)
                    if geom_depth(trial) > config.penetration_tol:
                        continue
                    lo, hi = 0.0, 1.0
                    for _b in range(8):
                        mid = 0.5 * (lo + hi)
                        k.set_fingers(trial, q_ik + mid * (q_end - q_ik))
                        lo, hi = (lo, mid) if geom_depth(trial) <= config.penetration_tol else (mid, hi)
                    k.set_fingers(qpos, q_ik + hi * (q_end - q_ik))
                    moved = True
                    break
            if not moved:  # move the wrist: along the contact normal, back from the palm, or up
                R = _wrist_rot(qpos[k.wrist_q[3:]])
                palm_out = R[:, 1] * (1.0 if side == "left" else -1.0)
                best = None
                away = qpos[k.wrist_q[:3]] - d.xpos[obj_body]
                away = away / max(np.linalg.norm(away), 1e-9)
                for mult in (1.0, 2.0, 4.0, 8.0):  # the smallest move that clears it, else the best
                    for direction in (normal, -palm_out, np.array([0.0, 0.0, 1.0]), away):
                        trial = qpos.copy()
                        trial[k.wrist_q[:3]] += direction * mult * (-dist + 0.0005)
                        dd = geom_depth(trial)
                        if best is None or dd < best[0]:
                            best = (dd, trial)
                    if best[0] <= config.penetration_tol:
                        break
                if best[0] < geom_depth(qpos) or not np.isfinite(geom_depth(qpos)):
                    if np.isfinite(best[0]):
                        qpos[:] = best[1]
        depth, pens = _depth(m, d, qpos, hand_of_geom, obj_geoms, config.penetration_tol)
        if depth < best_depth:
            best_q, best_depth = qpos.copy(), depth
        if depth <= config.penetration_tol:
            break
    qpos[:] = best_q  # never leave a step deeper than the best state seen
    return _depth(m, d, qpos, hand_of_geom, obj_geoms, 0.0)[0], True


def _assemble(scene, clip, kin, qpos_all, d, config, offsets, scales, pen_max, repaired) -> Reference:
    import mujoco

    m = scene.model
    N = len(qpos_all)
    kp = {s: np.full((N, 21, 3), np.nan) for s in SIDES}
    tips = {s: np.zeros((N, len(scene.hands[s].fingertip_site), 3)) for s in SIDES}
    err = []
    for t in range(N):
        d.qpos[:] = qpos_all[t]
        mujoco.mj_kinematics(m, d)
        for side in SIDES:
            h = scene.hands[side]
            have = h.keypoint_site >= 0
            kp[side][t, have] = d.site_xpos[h.keypoint_site[have]]
            tips[side][t] = d.site_xpos[h.fingertip_site]
            for site, k in kin[side].tips:
                err.append(np.linalg.norm(d.site_xpos[site] - clip.joints[side][t, k]))
    err = np.asarray(err) * 1000.0
    ctrl = np.tile(scene.home_ctrl, (N, 1))
    violations = 0
    wq, fq, links, contacts = {}, {}, {}, {}
    for side in SIDES:
        h, k = scene.hands[side], kin[side]
        wq[side] = qpos_all[:, h.wrist_qpos]
        fq[side] = qpos_all[:, k.finger_q]
        ctrl[:, h.wrist_act] = wq[side]
        for a in h.finger_act:
            ctrl[:, a] = qpos_all[:, m.jnt_qposadr[m.actuator_trnid[a, 0]]]
        lim = m.jnt_limited[k.fj_all].astype(bool)
        lo, hi = m.jnt_range[k.fj_all, 0], m.jnt_range[k.fj_all, 1]
        bad = ((fq[side] < lo - 1e-6) | (fq[side] > hi + 1e-6)) & lim
        violations += int(bad.sum())
        links[side], contacts[side] = map_contacts(scene, side, clip.contact_links[side], N)
    metrics = {
        "fingertip_err_mm_mean": round(float(err.mean()), 3), "fingertip_err_mm_max": round(float(err.max()), 3),
        "penetration_mm_max": round(float(pen_max * 1000.0), 3), "joint_limit_violations": violations,
        "frames": int(N), "repaired_frames": int(repaired),
        "mount_offset_m": {s: np.round(offsets[s], 4).tolist() for s in SIDES},
        "finger_scale": {s: {f: round(v, 3) for f, v in scales[s].items()} for s in SIDES},
    }
    return Reference(hand=scene.hand_name, task=clip.task.name, rate_hz=clip.rate_hz, qpos=qpos_all, ctrl=ctrl,
                     wrist_qpos=wq, finger_qpos=fq, keypoints=kp, fingertips=tips, contact_links=contacts,
                     robot_links=links, metrics=metrics, config=asdict(config))


def human_link_bodies(scene, side: str) -> list:
    """Robot body id of each of the 16 human links (None where the robot has no such finger)."""
    m = scene.model
    h = scene.hands[side]
    out = []
    for lid, (a, _) in enumerate(LINK_BONES):
        if lid == 0:
            out.append(int(h.bodies[0]))
            continue
        s = int(h.keypoint_site[a])
        out.append(int(m.site_bodyid[s]) if s >= 0 else None)
    return out


def map_contacts(scene, side: str, human: np.ndarray | None, N: int):
    """Human per-link contacts (N, 16, 4) -> per robot link (N, R, 4): for each robot link the mean
    part-frame point of its mapped human links on the part most of them touch."""
    import mujoco

    bodies = human_link_bodies(scene, side)
    uniq = sorted({b for b in bodies if b is not None})
    names = [mujoco.mj_id2name(scene.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in uniq]
    out = np.full((N, len(uniq), 4), np.nan)
    out[..., 3] = -1
    if human is None:
        return names, out
    for r, b in enumerate(uniq):
        ls = [lid for lid in range(N_LINKS) if bodies[lid] == b]
        part = human[:, ls, 3]  # (N, L)
        for pid in (0, 1):
            on = part == pid
            cnt = on.sum(1)
            pick = (cnt > 0) & (cnt >= (part == 1 - pid).sum(1)) & (out[:, r, 3] < 0)
            if pick.any():
                pts = np.where(on[..., None], human[:, ls, :3], 0.0).sum(1) / np.maximum(cnt, 1)[:, None]
                out[pick, r, :3] = pts[pick]
                out[pick, r, 3] = pid
    return names, out


def reference_path(cache_dir: str | Path, hand: str, task: str, config: RetargetConfig, source: str = "") -> Path:
    key = hashlib.sha1(f"{source}|{config.key()}".encode()).hexdigest()[:10]
    return Path(cache_dir) / f"{hand}__{task}__{key}.npz"


def _feed(h, x) -> None:
    """Hash `x` by content: arrays by dtype, shape and bytes; containers and dataclasses recursively."""
    import dataclasses

    if x is None:
        h.update(b"N;")
    elif isinstance(x, (np.ndarray, np.generic)):
        a = np.ascontiguousarray(x)
        h.update(f"A{a.dtype.str}{a.shape};".encode())
        h.update(a.tobytes())
    elif isinstance(x, dict):
        h.update(f"D{len(x)};".encode())
        for k in sorted(x, key=str):
            _feed(h, str(k))
            _feed(h, x[k])
    elif isinstance(x, (list, tuple)):
        h.update(f"L{len(x)};".encode())
        for v in x:
            _feed(h, v)
    elif dataclasses.is_dataclass(x) and not isinstance(x, type):
        h.update(f"C{type(x).__name__};".encode())
        for f in dataclasses.fields(x):
            _feed(h, f.name)
            _feed(h, getattr(x, f.name))
    else:  # str, int, float, bool
        h.update(f"{type(x).__name__}:{x!r};".encode())


def _code_version() -> str:
    """This module's source (the algorithm), the package, MuJoCo (collision detection) and file format."""
    import mujoco

    import fold_warp

    src = hashlib.sha1(Path(__file__).read_bytes()).hexdigest()
    return f"{src}|{fold_warp.__version__}|mujoco {mujoco.__version__}|format {FORMAT_VERSION}"


def input_digest(scene, clip: Clip, config: RetargetConfig) -> str:
    """sha1 over the content of everything `retarget` reads: the clip's hand and object trajectories
    (wrists, keypoints, contacts, object pose and articulation, control rate), the compiled scene
    (hand and object models, table, options: MuJoCo's binary model), the hand indices and specs, the
    home pose, the config and the code version. Any change gives another key; nothing uses mtimes."""
    import dataclasses

    import mujoco

    h = hashlib.sha1()
    _feed(h, _code_version())
    buf = np.empty(mujoco.mj_sizeModel(scene.model), dtype=np.uint8)
    mujoco.mj_saveModel(scene.model, None, buf)
    _feed(h, buf)
    _feed(h, [scene.hand_name, scene.obj.name, scene.hands, scene.home_qpos, scene.home_ctrl, scene.obj_root_qpos,
              scene.obj_root_dof, scene.obj_hinge_qpos, scene.obj_hinge_dof, scene.obj_bodies])
    _feed(h, {f.name: getattr(clip, f.name) for f in dataclasses.fields(clip) if f.name not in ("task", "demo")})
    _feed(h, [clip.task.name, clip.demo.object_name])
    _feed(h, asdict(config))
    return h.hexdigest()


def cached_retarget(scene, clip: Clip, cache_dir: str | Path, config: RetargetConfig = RetargetConfig(),
                    progress: bool = False) -> Reference:
    """`retarget`, reading/writing ``cache_dir/<hand>__<task>__<key>.npz`` (key: `input_digest`, the
    content of the hand data, object and hand models, config and code version)."""
    path = reference_path(cache_dir, scene.hand_name, clip.task.name, config, input_digest(scene, clip, config))
    if path.exists():
        return Reference.load(path)
    ref = retarget(scene, clip, config, progress)
    ref.save(path)
    return ref
