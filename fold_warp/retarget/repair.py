"""Penetration repair: MuJoCo's collision detection at the demo object pose; every hand geom more
than `penetration_tol` inside the object or the table is pushed out (a finger opens or closes its
own chain, the wrist goes back towards the mounted wrist or moves out: whichever clears it with the
least fingertip motion), repeated until clear."""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.ndimage import gaussian_filter1d

from fold_warp.data.demo import SIDES
from fold_warp.retarget.kinematics import place_object, wrist_rot


# the most a repair move may shift the side's fingertips (summed), per metre of the geom's depth: a
# dent at the tolerance is left rather than cleared by a finger swung shut (else the wrist move that
# leaves it shallowest is taken)
REPAIR_REACH = 10.0


def penetrations(m, d, hand_of_geom, obj_geoms, tol):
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


def depth(m, d, qpos, hand_of_geom, obj_geoms, tol):
    """(deepest hand penetration m, the penetrations deeper than `tol`) at `qpos`."""
    d.qpos[:] = qpos
    mujoco.mj_fwdPosition(m, d)
    pens = penetrations(m, d, hand_of_geom, obj_geoms, tol)
    return (max(-p[2] for p in pens) if pens else 0.0), pens


def repair(m, d, qpos, kin, hand_of_geom, obj_geoms, config, obj_body: int = 0, home_wrist=None):
    """Push hand geoms out of the object/table (qpos in place); returns (remaining depth m, repaired?).

    Per iteration, for every penetrating hand geom, the moves that clear it, each the smallest blend
    that does (`_smallest_blend`): a finger geom's own chain opened towards straight or closed
    fully, the wrist taken back towards `home_wrist` (side -> (6,), the mounted human wrist: the IK's
    wrist correction is optional), the wrist moved out (along the contact normal, back from the palm,
    up or away from the object) by the smallest multiple of the depth; of those, the one that moves
    the side's fingertips least, if that is at most `REPAIR_REACH` times the geom's depth. Else the
    wrist move that leaves the geom shallowest. The fingertips therefore leave their targets only as
    far as needed to stop penetrating."""
    dep, pens = depth(m, d, qpos, hand_of_geom, obj_geoms, config.penetration_tol)
    if dep <= config.penetration_tol:
        return dep, False
    best_q, best_depth = qpos.copy(), dep
    for _ in range(config.repair_iters):
        geoms = {}
        for side, g, dist, pos, normal in pens:
            if g not in geoms or dist < geoms[g][1]:
                geoms[g] = (side, dist, normal)
        for g, (side, dist, normal) in sorted(geoms.items(), key=lambda kv: kv[1][1]):
            k = kin[side]
            cols = k.chain_drivers(m, g)

            before = depth(m, d, qpos, hand_of_geom, obj_geoms, config.penetration_tol)[0]

            def geom_depth(q):
                """This geom's depth, or inf when the move pushes anything deeper than before."""
                dd, pp = depth(m, d, q, hand_of_geom, obj_geoms, config.penetration_tol)
                own = max([-p[2] for p in pp if p[1] == g], default=0.0)
                return own if dd <= max(before, config.penetration_tol) + 1e-6 else np.inf

            if geom_depth(qpos) <= config.penetration_tol:
                continue  # cleared by an earlier move in this iteration
            # the candidate moves that clear it, each as little as needed: the geom's chain opened
            # towards straight or closed fully, the wrist back towards the mounted wrist or moved
            # out; the one that moves this side's fingertips least is taken (a 2 mm dent is not
            # worth a thumb swung 10 cm shut when the wrist can take it)
            moves = []
            if cols:
                q_ik = qpos[k.driver_q].copy()
                for target in (np.clip(0.0, k.lo, k.hi), k.hi):
                    q_end = q_ik.copy()
                    q_end[cols] = target[cols]
                    trial = qpos.copy()
                    k.set_fingers(trial, q_end)
                    if geom_depth(trial) > config.penetration_tol:
                        continue

                    def clears(b):
                        k.set_fingers(trial, q_ik + b * (q_end - q_ik))
                        return geom_depth(trial) <= config.penetration_tol

                    k.set_fingers(trial, q_ik + _smallest_blend(clears) * (q_end - q_ik))
                    moves.append(trial.copy())
            home = None if home_wrist is None else home_wrist[side]
            if home is not None and np.abs(qpos[k.wrist_q] - home).max() > 1e-9:
                w0 = qpos[k.wrist_q].copy()  # back towards the mounted wrist, as little as needed
                trial = qpos.copy()
                trial[k.wrist_q] = home
                if geom_depth(trial) <= config.penetration_tol:
                    def clears(b):
                        trial[k.wrist_q] = w0 + b * (home - w0)
                        return geom_depth(trial) <= config.penetration_tol

                    trial[k.wrist_q] = w0 + _smallest_blend(clears) * (home - w0)
                    moves.append(trial.copy())
            # the wrist moved out: along the contact normal, back from the palm, up or away from the
            # object, the smallest multiple of the depth that clears it (else the move that leaves
            # it shallowest, taken only when nothing clears)
            R = wrist_rot(qpos[k.wrist_q[3:]])
            palm_out = R[:, 1] * (1.0 if side == "left" else -1.0)
            best = None
            away = qpos[k.wrist_q[:3]] - d.xpos[obj_body]
            away = away / max(np.linalg.norm(away), 1e-9)
            for mult in (1.0, 2.0, 4.0, 8.0):
                for direction in (normal, -palm_out, np.array([0.0, 0.0, 1.0]), away):
                    trial = qpos.copy()
                    trial[k.wrist_q[:3]] += direction * mult * (-dist + 0.0005)
                    dd = geom_depth(trial)
                    if best is None or dd < best[0]:
                        best = (dd, trial)
                if best[0] <= config.penetration_tol:
                    moves.append(best[1])
                    break
            if moves:
                tips0 = _tip_positions(m, d, qpos, k)
                shift = [np.linalg.norm(_tip_positions(m, d, q, k) - tips0, axis=1).sum() for q in moves]
                if min(shift) <= REPAIR_REACH * -dist:
                    qpos[:] = moves[int(np.argmin(shift))]
                    continue
            if best[0] < geom_depth(qpos) or not np.isfinite(geom_depth(qpos)):
                if np.isfinite(best[0]):
                    qpos[:] = best[1]
        dep, pens = depth(m, d, qpos, hand_of_geom, obj_geoms, config.penetration_tol)
        if dep < best_depth:
            best_q, best_depth = qpos.copy(), dep
        if dep <= config.penetration_tol:
            break
    qpos[:] = best_q  # never leave a step deeper than the best state seen
    return depth(m, d, qpos, hand_of_geom, obj_geoms, 0.0)[0], True


def repair_clip(scene, d, qpos, kin, wrist, fingers, obj_q, config, home=None):
    """The final state of every step: wrists at `wrist`, fingers at `fingers`, object at `obj_q`,
    repaired (`home`: per side (N, 6) the mounted human wrists, see `repair`); the wrist correction
    of one step starts the next (decaying back to `wrist`) and is smoothed over steps. Returns
    (qpos (N, nq), deepest penetration m, repaired steps)."""
    m = scene.model
    N = len(obj_q)
    obj_geoms = set(range(m.ngeom)) - kin["left"].geoms - kin["right"].geoms
    hand_of_geom = {g: s for s in SIDES for g in kin[s].geoms}
    obj_body = scene.obj_bodies["bottom"]
    qpos_all = np.zeros((N, m.nq))
    repaired = 0
    # the wrist correction of one step is the starting point of the next, decaying back to the
    # human wrist when no longer needed, so repaired wrists move smoothly
    delta = {s: np.zeros(6) for s in SIDES}
    for t in range(N):
        place_object(scene, qpos, obj_q[t])
        for side in SIDES:
            qpos[kin[side].wrist_q] = wrist[side][t] + 0.9 * delta[side]
            kin[side].set_fingers(qpos, fingers[side][t])
        _, did = repair(m, d, qpos, kin, hand_of_geom, obj_geoms, config, obj_body, _at(home, t))
        repaired += did
        for side in SIDES:
            delta[side] = qpos[kin[side].wrist_q] - wrist[side][t]
        qpos_all[t] = qpos
    unsmoothed = qpos_all.copy()
    if config.smooth_sigma > 0 and N > 2:
        for side in SIDES:
            wq = kin[side].wrist_q
            qpos_all[:, wq] = wrist[side] + gaussian_filter1d(qpos_all[:, wq] - wrist[side], 2 * config.smooth_sigma,
                                                              axis=0, mode="nearest")
    pen_max = 0.0
    for t in range(N):  # smoothing may push a few steps back in: repair those once more
        dep = depth(m, d, qpos_all[t], hand_of_geom, obj_geoms, 0.0)[0]
        if dep > config.penetration_tol:
            q = qpos_all[t].copy()
            d2, _ = repair(m, d, q, kin, hand_of_geom, obj_geoms, config, obj_body, _at(home, t))
            if d2 < dep:
                qpos_all[t], dep = q, d2
            d0 = depth(m, d, unsmoothed[t], hand_of_geom, obj_geoms, 0.0)[0]
            if dep > config.penetration_tol and d0 < dep:  # smoothing never leaves a step deeper
                qpos_all[t], dep = unsmoothed[t], d0
        pen_max = max(pen_max, dep)
    return qpos_all, pen_max, repaired


def _tip_positions(m, d, qpos, k):
    """(n_tips, 3) world positions of the fingertip sites of `k`'s hand at `qpos`."""
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    return np.array([d.site_xpos[site] for site, _ in k.tips]) if k.tips else np.zeros((0, 3))


def _at(per_side, t):
    return None if per_side is None else {s: per_side[s][t] for s in SIDES}


def _smallest_blend(clears) -> float:
    """The smallest blend b in (0, 1] with clears(b) (to 1/64 of its bracket), given clears(1): the
    first of 1/64, 1/32, ..., 1 that clears, then bisection below it. Clearance need not be
    monotone in b (opening a finger's proximal joint may swing its distal link in first), so a plain
    bisection on [0, 1] could end at a needlessly large move."""
    lo, hi = 0.0, 1.0
    for b in (1 / 64, 1 / 32, 1 / 16, 1 / 8, 1 / 4, 1 / 2):
        if clears(b):
            hi = b
            break
        lo = b
    for _ in range(6):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if clears(mid) else (mid, hi)
    return hi
