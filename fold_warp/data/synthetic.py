"""Synthetic bimanual demonstrations of the built-in objects, written in ARCTIC's on-disk layout.

Each sequence is built like a human demonstration: both hands approach with open fingers, close
until each finger first touches the object (curl-until-contact against the exact signed distance
of both parts, so nothing penetrates the part it grasps), the object is lifted, carried and turned
moderately, and put back, then the hands let go and retract. In ``use`` sequences one hand wraps
the hinge-side edge of the bottom part while the other hooks the free edge of the top part and
opens and closes it through most of its range (the hand rides on the lid); in ``grab`` sequences
both hands hold the bottom part and the lid stays shut. Speeds, amplitudes, timing and which hand
does what vary with the seed. Contacts are recorded per frame and per human hand link.

Layout written under ``out``:

- ``raw_seqs/sNN/<obj>_<use|grab>_NN.object.npy`` float32 (T, 7): alpha, axis-angle, translation mm
- ``raw_seqs/sNN/<seq>.mano.npy`` pickled dict left/right: rot (T, 3), pose (T, 45) zeros (no MANO),
  trans (T, 3) m = wrist position, shape (10,), fitting_err; ``rot`` is the wrist frame in
  `fold_warp.data.arctic.MANO_TO_HAND` convention so that the loader recovers our wrist frame
- ``processed/seqs/sNN/<seq>.npy`` pickled dict ``world_coord``: joints.left/right (T, 21, 3) m, and
  (our addition) contact_links.left/right (T, 16, 4) world xyz + part id (0 top, 1 bottom, -1 none)
- ``dexmachina/sNN/<seq>.npy`` the same sequence as a DexMachina processed clip
- ``meta/object_vtemplates/<obj>/``: mesh.obj (mm) + parts.json (0 = top), top.obj, bottom.obj (mm),
  object_params.json
"""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fold_warp.assets.objects import OBJECTS, PART_BOTTOM, PART_TOP, get_object
from fold_warp.data import human_hand as hh
from fold_warp.data.arctic import MANO_TO_HAND, parse_sequence
from fold_warp.data.demo import N_LINKS, hinge_rot, wrist_frames_from_joints
from fold_warp.errors import DataError
from fold_warp.geometry import axis_angle_quat, mat_to_quat, quat_to_mat

FPS = 30.0
# lengths of the sequences the paper names (CHORD's full sequences); others get DEFAULT_T
LENGTHS = {"s01/box_use_01": 889, "s07/box_grab_01": 725, "s01/notebook_use_01": 669,
           "s01/laptop_use_01": 653, "s01/waffleiron_use_01": 605}
DEFAULT_T = 420
EXTRA_SEQUENCES = ("s02/notebook_use_01", "s07/box_grab_01")  # named by the paper's task table
_HOME_QUAT = np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0])  # object -y (its "up") -> world +z
CONTACT_TOL = 0.004  # m: a link within 4 mm of the surface is in contact
SAFE_PENETRATION = 0.002  # m: the most a hand may sink into the part it does not hold
LIFT_RANGE = (0.18, 0.26)  # m: how high a clip lifts its object (uniform): past the 15 cm SR threshold


def default_sequences(objects=None) -> list:
    objects = sorted(OBJECTS) if objects is None else list(objects)
    seqs = [f"s01/{o}_use_01" for o in objects]
    seqs += [s for s in EXTRA_SEQUENCES if s.split("/")[1].split("_")[0] in objects]
    return seqs


def _minjerk(t, t0, t1):
    u = np.clip((np.asarray(t, float) - t0) / max(t1 - t0, 1e-9), 0.0, 1.0)
    return u * u * u * (10 - 15 * u + 6 * u * u)


def _rot(axis, angle):
    return quat_to_mat(np.stack([axis_angle_quat(axis, a) for a in np.atleast_1d(angle)]))


@dataclass
class Grasp:
    side: str
    part: int  # PART_TOP / PART_BOTTOM: the part the hand rides on
    rot: np.ndarray  # (3, 3) hand frame in the part frame
    pos: np.ndarray  # (3,) wrist in the part frame
    flex: np.ndarray  # (5,) per-finger flexion at first contact
    approach: np.ndarray  # (3,) part-frame offset of the pre-grasp wrist


def _sdf_parts(obj, pts_part, part, alpha):
    """Signed distance of points given in `part`'s frame to (top, bottom) at articulation alpha."""
    H = hinge_rot(alpha)
    if part == PART_TOP:
        top_pts, bottom_pts = pts_part, pts_part @ H.T
    else:
        bottom_pts, top_pts = pts_part, pts_part @ H  # H^T p
    return obj.part_sdf(top_pts, PART_TOP), obj.part_sdf(bottom_pts, PART_BOTTOM), bottom_pts


def _clearance(obj, pts_part, radius, part, alpha, table_y=None, sweep=None):
    """Distance from hand samples (radius) to the nearest of both parts and, at rest, the table
    (the plane y = table_y of the object frame, which faces world +z when the object rests).
    `sweep`: articulation values over which the part the hand does not ride on must stay clear."""
    st, sb, pb = _sdf_parts(obj, pts_part, part, alpha)
    c = np.minimum(st, sb)
    for a in () if sweep is None else sweep:
        st_a, sb_a, _ = _sdf_parts(obj, pts_part, part, a)
        c = np.minimum(c, sb_a if part == PART_TOP else st_a)
    if table_y is not None:
        c = np.minimum(c, table_y - pb[..., 1])
    return c - radius


def _make_grasp(obj, side, part, n_in, f, c, alpha, table_y, sweep=None, gap=0.004, smax=0.92) -> Grasp:
    """Place the palm `gap` off the surface near `c` (part frame), palm facing `n_in`, fingers
    along `f`; then close each finger until it first touches either part or the table."""
    n_in, f = np.asarray(n_in, float), np.asarray(f, float)
    y = n_in if side == "left" else -n_in
    R = np.stack([np.cross(y, f), y, f], axis=1)
    pos = np.asarray(c, float) - n_in * (hh.PALM_RADIUS + gap) - R @ np.array([0.0, 0.0, 0.05])
    open_kp = hh.keypoints_local(np.zeros(5))
    _, rad, link = hh.bone_samples(open_kp)
    palm = link == 0
    up = np.array([0.0, -1.0, 0.0]) if part == PART_BOTTOM else hinge_rot(alpha).T @ np.array([0.0, -1.0, 0.0])
    for _ in range(30):  # back the palm off both parts
        pts, _, _ = hh.bone_samples(hh.to_world(open_kp, side, R, pos))
        obj_clr = _clearance(obj, pts[palm], rad[palm], part, alpha, sweep=sweep).min()
        if obj_clr >= gap - 1e-6:
            break
        pos = pos - n_in * (gap - obj_clr)
    if table_y is not None:  # and lift the open hand off the table
        pts, _, _ = hh.bone_samples(hh.to_world(open_kp, side, R, pos))
        tab = (table_y - _sdf_parts(obj, pts, part, alpha)[2][..., 1] - rad).min()
        if tab < 0:
            pos = pos + up * (1e-3 - tab)
    flex = np.zeros(5)
    for i, name in enumerate(hh.FINGER_ORDER):
        smin = -0.25 if name == "thumb" else -0.1
        grid = np.linspace(smin, smax, 61)
        idx = np.isin(link, _finger_links(name))

        def clearance(s, pos=None, table=True):
            s = np.atleast_1d(s)
            fl = np.zeros((len(s), 5))
            fl[:, i] = s
            kp = hh.to_world(hh.keypoints_local(fl), side, np.broadcast_to(R, (len(s), 3, 3)),
                             np.broadcast_to(pos, (len(s), 3)))
            pts, r, _ = hh.bone_samples(kp)
            return _clearance(obj, pts[:, idx], r[idx], part, alpha, table_y if table else None,
                              sweep).min(axis=-1)

        for _ in range(10):  # a finger inside the object or the table when fully extended: move off
            c0 = clearance(grid[:1], pos, table=False)[0]
            ct = clearance(grid[:1], pos)[0]
            if ct > 0:
                break
            pos = pos - n_in * (0.002 - c0) if c0 <= 0 else pos + up * (0.002 - ct)
        cg = clearance(grid, pos)
        hit = np.flatnonzero(cg <= 0.0)
        if not len(hit):
            flex[i] = smax
        else:
            lo, hi = grid[max(hit[0] - 1, 0)], grid[hit[0]]
            for _ in range(14):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if clearance(mid, pos)[0] > 0 else (lo, mid)
            flex[i] = lo
    # the last finger loop may have moved the hand back: earlier fingers only lose contact, never
    # penetrate, so re-close them once at the final position
    approach = -n_in * 0.09 - f * 0.04
    return _close_again(obj, Grasp(side, part, R, pos, flex, approach), alpha, table_y, smax, sweep)


def _close_again(obj, g: Grasp, alpha, table_y, smax, sweep):
    for i, name in enumerate(hh.FINGER_ORDER):
        idx = np.isin(hh.bone_samples(hh.keypoints_local(np.zeros(5)))[2], _finger_links(name))

        def clr(s):
            fl = g.flex.copy()
            fl[i] = s
            pts, r, _ = hh.bone_samples(hh.to_world(hh.keypoints_local(fl), g.side, g.rot, g.pos))
            return _clearance(obj, pts[idx], r[idx], g.part, alpha, table_y, sweep).min()

        if clr(g.flex[i]) <= 0:
            continue
        lo, hi = g.flex[i], smax
        if clr(hi) > 0:
            g.flex[i] = hi
            continue
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if clr(mid) > 0 else (lo, mid)
        g.flex[i] = lo
    return g


def _part_links(obj, g: Grasp, alpha, part) -> int:
    """How many links of the grasping hand touch `part`."""
    pts, r, lk = hh.bone_samples(hh.to_world(hh.keypoints_local(g.flex), g.side, g.rot, g.pos))
    sd = _sdf_parts(obj, pts, g.part, alpha)[0 if part == PART_TOP else 1] - r
    return len(np.unique(lk[sd < CONTACT_TOL]))


def _hand_clearance(obj, g: Grasp, alphas):
    """Worst clearance of the grasped hand against both parts over articulation values."""
    pts, r, _ = hh.bone_samples(hh.to_world(hh.keypoints_local(g.flex), g.side, g.rot, g.pos))
    return np.array([_clearance(obj, pts, r, g.part, a).min() for a in alphas])


def _finger_links(name):
    base = {"index": 1, "middle": 4, "pinky": 7, "ring": 10, "thumb": 13}[name]
    return (base, base + 1, base + 2)


def _tilted(sign: float) -> np.ndarray:
    """Fingers along +-x of the object, angled 27 deg downwards (object +y): natural, and away from
    the floating wrist's Euler singularity (fingers exactly along world x)."""
    v = np.array([sign, 0.5, 0.0])
    return v / np.linalg.norm(v)


def _bounds(obj, part):
    v = obj.part_mesh(part).vertices
    return v.min(axis=0), v.max(axis=0)


def _grasps(obj, kind, holder, front_sign, alpha0, table_y):
    """Holder wraps the bottom part's hinge-side edge from the front face; the other hand hooks
    the top part's free edge (use) or wraps the bottom's free-edge side from the back (grab)."""
    other = "left" if holder == "right" else "right"
    lo, hi = _bounds(obj, PART_BOTTOM)
    a_max = obj.alpha_range[0] + 0.92 * (obj.alpha_range[1] - obj.alpha_range[0])
    sweep = np.linspace(alpha0, a_max, 12) if kind == "use" else None
    zf = lo[2] if front_sign < 0 else hi[2]
    # holder: wrap the hinge-side edge, or lay the fingers along the front face (thin objects)
    holds = [_make_grasp(obj, holder, PART_BOTTOM, (0, 0, -front_sign), _tilted(-1),
                         (lo[0] + 0.05, 0.5 * (lo[1] + hi[1]), zf), alpha0, table_y, sweep),
             _make_grasp(obj, holder, PART_BOTTOM, (0, 0, -front_sign), _tilted(1),
                         (lo[0] + 0.3 * (hi[0] - lo[0]), 0.5 * (lo[1] + hi[1]), zf), alpha0, table_y, sweep)]
    g_hold = max(holds, key=lambda g: _part_links(obj, g, alpha0, PART_BOTTOM) - _part_links(obj, g, alpha0, PART_TOP))
    if kind == "use":
        tlo, thi = _bounds(obj, PART_TOP)
        zb = hi[2] if front_sign < 0 else lo[2]
        target = np.linspace(alpha0, a_max, 40)
        cands = [  # hook the free edge from above; or from the back side of the lid
            _make_grasp(obj, other, PART_TOP, (0, 1, 0), np.array([1.0, 0.0, 0.5 * front_sign]) / np.hypot(1, 0.5),
                        (thi[0] - 0.05, tlo[1], 0.5 * (tlo[2] + thi[2])), alpha0, table_y, sweep),
            _make_grasp(obj, other, PART_TOP, (0, 0, front_sign), _tilted(1),
                        (thi[0] - 0.05, 0.5 * (tlo[1] + thi[1]), zb), alpha0, table_y, sweep),
        ]

        def score(g):
            ok = _hand_clearance(obj, g, target) > -SAFE_PENETRATION
            reach = (np.argmin(ok) if not ok.all() else len(ok)) / len(ok)
            return reach + 0.1 * min(_part_links(obj, g, alpha0, PART_TOP), 4) / 4
        g_other = max(cands, key=score)
    else:
        zb = hi[2] if front_sign < 0 else lo[2]
        g_other = _make_grasp(obj, other, PART_BOTTOM, (0, 0, front_sign), _tilted(1),
                              (hi[0] - 0.05, 0.5 * (lo[1] + hi[1]), zb), alpha0, table_y)
    return {holder: g_hold, other: g_other}


def synthesize(seq: str, seed: int = 0, T: int | None = None) -> dict:
    """One synthetic sequence as arrays (world frame, metres, wxyz quaternions, 30 Hz)."""
    sid, obj_name, kind, _ = parse_sequence(seq)
    obj = get_object(obj_name)
    T = int(T or LENGTHS.get(seq, DEFAULT_T))
    if T < 120:
        raise DataError(f"synthetic sequence {seq}: T = {T} frames is too short (>= 120 for approach, "
                        "lift, manipulation, put-down and release)")
    rng = np.random.default_rng([seed, zlib.crc32(seq.encode())])
    t = np.arange(T, dtype=np.float64)
    opener = str(rng.choice(["left", "right"]))
    holder = "left" if opener == "right" else "right"
    yaw0 = 0.0 if opener == "right" else np.pi  # the free edge points to the opener's side
    front_sign = -1.0 if yaw0 == 0.0 else 1.0  # canonical z side facing the person (world -y)
    alpha_lo = obj.alpha_range[0] + 0.01
    table_y = obj.rest_height() + 1e-3  # object-frame y of the table plane when the object rests
    grasps = _grasps(obj, kind, holder, front_sign, alpha_lo, table_y)

    # timeline (frames)
    ta0 = {s: int(rng.integers(2, 9)) for s in grasps}
    ta1 = {s: ta0[s] + int(rng.integers(18, 27)) for s in grasps}
    tl0 = max(ta1.values()) + 3
    tl1 = tl0 + int(rng.integers(24, 37))
    td1 = T - int(rng.integers(30, 38))
    td0 = td1 - int(rng.integers(24, 37))
    tr0 = {s: td1 + int(rng.integers(2, 6)) for s in grasps}
    tr1 = {s: min(tr0[s] + int(rng.integers(16, 22)), T - 1) for s in grasps}

    # articulation
    alpha = np.full(T, alpha_lo)
    if kind == "use":
        a_open = obj.alpha_range[0] + (obj.alpha_range[1] - obj.alpha_range[0]) * rng.uniform(0.72, 0.92)
        # never open so far that a hand riding on one part swings into the other
        cand = np.linspace(alpha_lo, a_open, 40)
        ok = np.minimum.reduce([_hand_clearance(obj, g, cand) for g in grasps.values()]) > -SAFE_PENETRATION
        a_open = cand[np.argmin(ok) - 1] if not ok.all() else a_open
        to0, to1 = tl0 + 6, td0 - 4
        n_cyc = max(1, int(round((to1 - to0) / rng.uniform(110, 170))))
        u = np.clip((t - to0) / (to1 - to0), 0.0, 1.0)
        alpha = alpha_lo + (a_open - alpha_lo) * 0.5 * (1 - np.cos(2 * np.pi * n_cyc * u))

    # object pose: rest -> lift -> carry/turn -> put down, rotating about the object's centre
    lo, hi = np.minimum(*[_bounds(obj, p)[0] for p in (0, 1)]), np.maximum(*[_bounds(obj, p)[1] for p in (0, 1)])
    c_can = 0.5 * (lo + hi)
    R_home = quat_to_mat(_HOME_QUAT)
    R0 = _rot([0, 0, 1], yaw0)[0] @ R_home
    c_rest = np.array([0.0, 0.0, obj.rest_height() + 1e-3 + (R0 @ c_can)[2]])
    lift = rng.uniform(*LIFT_RANGE) * _minjerk(t, tl0, tl1) * (1 - _minjerk(t, td0, td1))
    w = _minjerk(t, tl1 - 4, tl1 + 20) * (1 - _minjerk(t, td0 - 24, td0))
    tau = t / FPS

    def wave(amp):
        return amp * np.sin(2 * np.pi * rng.uniform(0.07, 0.2) * tau + rng.uniform(0, 2 * np.pi))

    offs = np.stack([wave(rng.uniform(0.02, 0.06)), wave(rng.uniform(0.02, 0.06)), wave(rng.uniform(0.0, 0.03))], 1)
    yaw, tx, ty = wave(rng.uniform(0.15, 0.45)), wave(rng.uniform(0.05, 0.2)), wave(rng.uniform(0.05, 0.2))
    c_world = c_rest + offs * w[:, None]
    c_world[:, 2] += lift
    R_obj = _rot([0, 0, 1], yaw0 + yaw * w) @ _rot([0, 1, 0], ty * w) @ _rot([1, 0, 0], tx * w) @ R_home
    p_obj = c_world - np.einsum("tij,j->ti", R_obj, c_can)

    hands = {}
    for side, g in grasps.items():
        u = _minjerk(t, ta0[side], ta1[side]) * (1 - _minjerk(t, tr0[side], tr1[side]))
        wrist_part = g.pos + g.approach * (1 - u)[:, None]
        f_pre = np.minimum(g.flex, 0.15)
        flex = f_pre + (g.flex - f_pre) * u[:, None]
        R_part = R_obj @ hinge_rot(alpha) if g.part == PART_TOP else R_obj
        wrist_rot = R_part @ g.rot
        wrist_pos = p_obj + np.einsum("tij,tj->ti", R_part, wrist_part)
        joints = hh.to_world(hh.keypoints_local(flex), side, wrist_rot, wrist_pos)
        # the wrist frame as every loader defines it, from the keypoints (equal to wrist_rot up to
        # the knuckle row's slight tilt)
        hands[side] = {"wrist_pos": wrist_pos, "wrist_rot": wrist_frames_from_joints(joints), "joints": joints}
    out = {"seq": seq, "object": obj_name, "T": T, "fps": FPS, "object_pos": p_obj,
           "object_quat": mat_to_quat(R_obj), "articulation": alpha, "hands": hands,
           "roles": {"holder": holder, "opener": opener if kind == "use" else None}}
    for side in hands:
        hands[side]["contact_links"] = contact_links(obj, out, side)
    return out


def contact_links(obj, seq_arrays: dict, side: str) -> np.ndarray:
    """(T, 16, 4) per human link: closest surface point (world) of the touched part + part id."""
    kp = seq_arrays["hands"][side]["joints"]
    pts, rad, link = hh.bone_samples(kp)
    T = kp.shape[0]
    R, p, a = quat_to_mat(seq_arrays["object_quat"]), seq_arrays["object_pos"], seq_arrays["articulation"]
    local_b = np.einsum("tji,tsj->tsi", R, pts - p[:, None])  # bottom (= object) frame
    local_t = np.einsum("tji,tsj->tsi", hinge_rot(a), local_b)  # top frame: H^T p
    d = np.stack([obj.part_sdf(local_t, PART_TOP), obj.part_sdf(local_b, PART_BOTTOM)], -1) - rad[None, :, None]
    out = np.full((T, N_LINKS, 4), np.nan)
    out[..., 3] = -1
    for lid in range(N_LINKS):
        sel = np.flatnonzero(link == lid)
        dl = d[:, sel]  # (T, S, 2)
        flat = dl.reshape(T, -1)
        k = flat.argmin(axis=1)
        best = flat[np.arange(T), k]
        touch = best < CONTACT_TOL
        s_idx, part = sel[k // 2], k % 2
        # surface point: move the sample towards the surface along the sdf gradient
        loc = np.where(part[:, None] == PART_TOP, local_t[np.arange(T), s_idx], local_b[np.arange(T), s_idx])
        surf = np.empty_like(loc)
        for pid in (PART_TOP, PART_BOTTOM):
            m = part == pid
            if m.any():
                surf[m] = _project(obj, loc[m], pid)
        Rp = np.where(part[:, None, None] == PART_TOP, R @ hinge_rot(a), R)
        world = np.einsum("tij,tj->ti", Rp, surf) + p
        out[touch, lid, :3] = world[touch]
        out[touch, lid, 3] = part[touch]
    return out


def _project(obj, pts, part, h=1e-5):
    d = obj.part_sdf(pts, part)
    g = np.stack([(obj.part_sdf(pts + h * e, part) - obj.part_sdf(pts - h * e, part)) / (2 * h)
                  for e in np.eye(3)], -1)
    g /= np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-12)
    return pts - d[:, None] * g


# ---------------------------------------------------------------- writing the ARCTIC layout
def write_arctic(out: str | Path, objects=None, seed: int = 0, sequences=None, overwrite: bool = False) -> list:
    """Generate sequences (default: `default_sequences(objects)`) under `out`; returns the paths."""
    out = Path(out)
    if objects is not None:
        unknown = [o for o in objects if o not in OBJECTS]
        if unknown:
            raise DataError(f"demo synth: unknown objects {unknown}; built-in: {', '.join(sorted(OBJECTS))}")
    seqs = list(sequences) if sequences else default_sequences(objects)
    written = []
    for obj_name in sorted({parse_sequence(s)[1] for s in seqs}):
        written += _write_template(out / "meta" / "object_vtemplates" / obj_name, get_object(obj_name), overwrite)
    for seq in seqs:
        d = synthesize(seq, seed)
        sid, _, _, _ = parse_sequence(seq)
        name = seq.split("/")[1]
        raw = out / "raw_seqs" / sid
        raw.mkdir(parents=True, exist_ok=True)
        from scipy.spatial.transform import Rotation

        aa = Rotation.from_quat(d["object_quat"][:, [1, 2, 3, 0]]).as_rotvec()
        obj_arr = np.concatenate([d["articulation"][:, None], aa, d["object_pos"] * 1000.0], 1).astype(np.float32)
        written.append(_save(raw / f"{name}.object.npy", obj_arr, overwrite))
        mano = {}
        for side, h in d["hands"].items():
            r_mano = h["wrist_rot"] @ MANO_TO_HAND[side].T
            mano[side] = {"rot": Rotation.from_matrix(r_mano).as_rotvec().astype(np.float32),
                          "pose": np.zeros((d["T"], 45), np.float32), "trans": h["wrist_pos"].astype(np.float32),
                          "shape": np.zeros(10, np.float32), "fitting_err": [0.0] * d["T"]}
        written.append(_save(raw / f"{name}.mano.npy", mano, overwrite))
        wc = {}
        for side, h in d["hands"].items():
            wc[f"joints.{side}"] = h["joints"].astype(np.float32)
            wc[f"contact_links.{side}"] = h["contact_links"].astype(np.float32)
        proc = out / "processed" / "seqs" / sid
        proc.mkdir(parents=True, exist_ok=True)
        written.append(_save(proc / f"{name}.npy", {"world_coord": wc, "params": {"fps": d["fps"]}}, overwrite))
        dm = out / "dexmachina" / sid
        dm.mkdir(parents=True, exist_ok=True)
        written.append(_save(dm / f"{name}.npy", _dexmachina_dict(d, aa), overwrite))
    return written


def _dexmachina_dict(d, aa):
    wc = {}
    for side, h in d["hands"].items():
        wc[f"joints.{side}"] = h["joints"].astype(np.float32)
        cl = h["contact_links"].copy()
        part = cl[..., 3].copy()
        # DexMachina part ids: 1 = top, 2 = bottom, 0 = none
        cl[..., 3] = np.where(part == PART_TOP, 1, np.where(part == PART_BOTTOM, 2, 0))
        cl[part < 0, :3] = 0.0
        wc[f"contact_links_{side}"] = cl.astype(np.float32)
        pts = np.zeros((d["T"], 50, 4), np.float32)
        pts[:, :N_LINKS] = cl
        wc[f"contacts.{side}"] = pts
    return {"world_coord": wc,
            "params": {"obj_trans": d["object_pos"].astype(np.float32), "obj_rot": aa.astype(np.float32),
                       "obj_quat": d["object_quat"].astype(np.float32),
                       "obj_arti": d["articulation"].astype(np.float32), "obj_name": d["object"], "fps": d["fps"]}}


def _write_template(folder: Path, obj, overwrite) -> list:
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    top, bottom = obj.part_mesh(PART_TOP), obj.part_mesh(PART_BOTTOM)
    paths = []
    for name, m in (("top", top), ("bottom", bottom)):
        mm = trimesh.Trimesh(m.vertices * 1000.0, m.faces, process=False)
        paths.append(_write_text(folder / f"{name}.obj", mm.export(file_type="obj"), overwrite))
    both = trimesh.Trimesh(np.concatenate([top.vertices, bottom.vertices]) * 1000.0,
                           np.concatenate([top.faces, bottom.faces + len(top.vertices)]), process=False)
    paths.append(_write_text(folder / "mesh.obj", both.export(file_type="obj"), overwrite))
    parts = [PART_TOP] * len(top.vertices) + [PART_BOTTOM] * len(bottom.vertices)
    paths.append(_write_text(folder / "parts.json", json.dumps(parts), overwrite))
    params = {"name": obj.name, "alpha_range_rad": list(obj.alpha_range), "mass_kg": obj.mass_top + obj.mass_bottom,
              "source": "fold_warp synthetic (built-in primitive object)"}
    paths.append(_write_text(folder / "object_params.json", json.dumps(params, indent=1), overwrite))
    return paths


def _write_text(path: Path, text: str, overwrite: bool) -> Path:
    if path.exists() and not overwrite and path.read_text() == text:
        return path
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def _save(path: Path, obj, overwrite: bool) -> Path:
    # write to a temporary file and rename, so an interrupted run never leaves a truncated file
    tmp = path.with_name(path.name + ".tmp.npy")
    np.save(tmp, obj, allow_pickle=not isinstance(obj, np.ndarray))
    tmp.replace(path)
    return path
