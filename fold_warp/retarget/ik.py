"""Inverse kinematics of the hands: damped least squares (Levenberg-Marquardt, a step taken only
where it lowers the cost) on each hand's actuated (driver) joints, coupled joints following their
equality constraints, limits by projection, fingertips weighted 1 and the intermediate keypoints
0.2 (scaled by the robot/human finger-length ratio); warm-started from the previous step, then
smoothed over steps.

Human hands are smaller than the robot hands and shaped differently (finger lengths, the thumb's
base and reach), so with the palm at the human wrist shifted by the knuckle-row offset alone the
robot fingertips cannot reach the human ones. Three additions, all terms of one IK objective:

- the mounting offset (hand frame, one per side and clip) is refitted to the clip
  (`fit_mount_offsets`: Gauss-Newton on the offset with the fingers' reply eliminated, the fingers
  re-solved each round, the best round kept);
- per step, the wrist joins the IK (`solve_hand` with a prior): it may leave the mounted human
  wrist where that brings the fingertips closer, each metre costing `wrist_weight` m of fingertip
  error and each radian `wrist_weight` x the hand's length (the rotation's effect at the tips);
- the hand's contacts with the object and the support (MuJoCo's collision detection at the demo
  object pose) are rows of the objective, weighted `collision_weight`, so the IK chooses a posture
  out of the object instead of leaving the fingertips inside it for the penetration repair.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.ndimage import gaussian_filter1d

from fold_warp.data.demo import SIDES
from fold_warp.retarget.kinematics import BASE, place_object, wrist_targets

FIT_STEPS = 50  # steps of a clip (spread over it) the mounting offset is fitted on


def finger_targets(clip, side, k, scales):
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


def solve_hand(m, d, qpos, k, targets, q, jacp, iters, damping, wrist_prior=None, collide=None):
    """Levenberg-Marquardt on one hand's driver joints (projected onto the limits) from `q`; with
    `wrist_prior` = (reference (6,), weights (6,)) also on its wrist joints (from qpos's), held
    near the reference by the rows weights * (reference - wrist); with `collide` = (other geoms,
    weight, tol) every contact of the hand's geoms with those deeper than tol adds the row
    weight * (-tol - dist) (MuJoCo's collision detection, linearised along the contact normal).
    A step is taken only where it lowers the cost (else the damping grows tenfold and the step is
    tried again; after a taken step it shrinks back towards `damping`), so contacts that appear
    and vanish between iterations cannot make it cycle. Leaves the solution in `qpos`; returns
    (drivers, cost)."""
    n = len(q)
    free = wrist_prior is not None

    def evaluate(x):
        k.set_fingers(qpos, x[:n])
        if free:
            qpos[k.wrist_q] = x[n:]
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        rows, jac = [], []
        for (site, w, tgt) in targets:
            mujoco.mj_jacSite(m, d, jacp, None, site)
            rows.append(w * (tgt - d.site_xpos[site]))
            J = k.driver_jac(jacp)
            jac.append(w * (np.concatenate([J, jacp[:, k.wrist_v]], axis=1) if free else J))
        if free:
            ref, W = wrist_prior
            rows.append(W * (ref - x[n:]))
            jac.append(np.concatenate([np.zeros((6, n)), np.diag(W)], axis=1))
        if collide is not None:
            _contact_rows(m, d, k, collide, jacp, rows, jac, free)
        e = np.concatenate(rows)
        return e, np.concatenate(jac), float(e @ e)

    x = np.concatenate([q, qpos[k.wrist_q]]) if free else np.asarray(q, float)
    e, J, cost = evaluate(x)
    lam, moved = damping, False
    for _ in range(iters):
        step = np.linalg.solve(J.T @ J + lam * np.eye(J.shape[1]), J.T @ e)
        x_new = x + step
        x_new[:n] = np.clip(x_new[:n], k.lo, k.hi)
        e_new, J_new, cost_new = evaluate(x_new)
        if cost_new < cost:
            x, e, J, cost, moved = x_new, e_new, J_new, cost_new, False
            lam = max(0.1 * lam, damping)
            if np.abs(step).max() < 1e-5:
                break
        else:
            moved = True  # qpos holds the rejected trial
            lam *= 10.0
            if lam > 1e6 * max(damping, 1e-12):
                break
    if moved:
        k.set_fingers(qpos, x[:n])
        if free:
            qpos[k.wrist_q] = x[n:]
    return x[:n], cost


def _contact_rows(m, d, k, collide, jacp, rows, jac, with_wrist):
    """Rows weight * (-tol - dist) for the hand's contacts deeper than tol, d dist / dx along the
    normal (MuJoCo's normal points from geom1 to geom2)."""
    others, weight, tol = collide
    mujoco.mj_collision(m, d)
    for i in range(d.ncon):
        c = d.contact[i]
        if c.dist >= -tol:
            continue
        g1, g2 = int(c.geom1), int(c.geom2)
        if g2 in k.geoms and g1 in others:
            g, sign = g2, 1.0
        elif g1 in k.geoms and g2 in others:
            g, sign = g1, -1.0
        else:
            continue
        mujoco.mj_jac(m, d, jacp, None, c.pos, m.geom_bodyid[g])
        jd = sign * (c.frame[:3] @ jacp)[None, :]
        J = k.driver_jac(jd)
        rows.append(np.array([weight * (-tol - c.dist)]))
        jac.append(weight * (np.concatenate([J, jd[:, k.wrist_v]], axis=1) if with_wrist else J))


def _pass(scene, d, qpos, kin, wrist, obj_q, targets, config, frames, wrist_w=None, progress=None):
    """One IK sweep over `frames` (each warm-started from the previous): per side the drivers and
    wrists (len(frames), .) and the summed cost. `wrist_w` per side (6,) frees the wrist; with
    `config.collision_weight` the hand's contacts deeper than 3/4 of penetration_tol are rows (a
    margin for the penalty's own give, yet deep enough that a grasp keeps squeezing the object)."""
    m = scene.model
    collide = None
    if config.collision_weight is not None:
        others = set(range(m.ngeom)) - kin["left"].geoms - kin["right"].geoms
        collide = (others, config.collision_weight, 0.75 * config.penetration_tol)
    drivers = {s: np.clip(np.zeros(len(kin[s].drivers)), kin[s].lo, kin[s].hi) for s in SIDES}
    fingers = {s: np.zeros((len(frames), len(kin[s].drivers))) for s in SIDES}
    wrists = {s: np.zeros((len(frames), 6)) for s in SIDES}
    dev = {s: np.zeros(6) for s in SIDES}  # the previous step's wrist correction
    jacp = np.zeros((3, m.nv))
    total = 0.0
    for i, t in enumerate(frames if progress is None else progress(frames)):
        place_object(scene, qpos, obj_q[t])
        for side in SIDES:
            k = kin[side]
            prior = None if wrist_w is None else (wrist[side][t], wrist_w[side])
            # the first step starts from several postures (straight, a quarter and half curled, zero),
            # later steps from the previous solution, each with the wrist at the mounted human wrist
            # plus `keep` x the previous step's correction; every `wrist_reset_every`-th step the
            # previous posture also starts from the mounted wrist itself, so a correction the contact
            # rows pushed into a local minimum (a finger held on the far side of a part) is not
            # carried through the rest of the clip
            starts = [(k.lo + f * (k.hi - k.lo), 0.0) for f in (0.0, 0.25, 0.5)] + [(np.clip(0, k.lo, k.hi), 0.0)] \
                if i == 0 else [(drivers[side], 1.0)]
            if i > 0 and prior is not None and config.wrist_reset_every and i % config.wrist_reset_every == 0:
                starts.append((drivers[side], 0.0))
            best = None
            for q0, keep in starts:
                qpos[k.wrist_q] = wrist[side][t] + keep * dev[side]
                q, cost = solve_hand(m, d, qpos, k, targets[side][t], q0, jacp,
                                     config.iters_first if i == 0 else config.iters, config.damping, prior, collide)
                if best is None or cost < best[1]:
                    best = (q, cost, qpos[k.wrist_q].copy())
            drivers[side] = best[0]
            fingers[side][i] = best[0]
            wrists[side][i] = best[2]
            dev[side] = best[2] - wrist[side][t]
            total += best[1]
    return fingers, wrists, total


def fit_mount_offsets(scene, d, qpos, clip, kin, offsets, obj_q, targets, config) -> dict:
    """The hand-frame mounting offsets (per side) refitted to the clip by `config.mount_fit_rounds`
    Gauss-Newton rounds on the IK objective (wrist at the mounted human wrist). Per round: the
    fingers solved with the offset fixed, then the offset step of the fingertip rows with the
    fingers' own reply eliminated (the Schur complement over the steps: the offset moves every
    point of the hand by R_t d_offset, the free drivers J_q dq; drivers at a limit stay), so the
    fingers' compensation does not hide the offset's error. The round with the lowest cost wins.
    Fitted on about `FIT_STEPS` steps spread over the clip."""
    m = scene.model
    frames = list(range(0, clip.n_steps, max(1, clip.n_steps // FIT_STEPS)))
    jacp = np.zeros((3, m.nv))
    best = None
    for r in range(config.mount_fit_rounds + 1):
        wrist = wrist_targets(clip, offsets)
        fingers, _, cost = _pass(scene, d, qpos, kin, wrist, obj_q, targets, config, frames)
        if best is None or cost < best[0]:
            best = (cost, {s: offsets[s].copy() for s in SIDES})
        if r == config.mount_fit_rounds:
            break
        new = {}
        for side in SIDES:
            k, H, g = kin[side], np.zeros((3, 3)), np.zeros(3)
            for i, t in enumerate(frames):
                q = fingers[side][i]
                qpos[k.wrist_q] = wrist[side][t]
                k.set_fingers(qpos, q)
                d.qpos[:] = qpos
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                R = clip.wrist_rot[side][t]
                e, Jq, Jo = [], [], []
                for site, w, tgt in targets[side][t]:
                    mujoco.mj_jacSite(m, d, jacp, None, site)
                    e.append(w * (tgt - d.site_xpos[site]))
                    Jq.append(w * k.driver_jac(jacp))
                    Jo.append(w * R)
                e, Jq, Jo = np.concatenate(e), np.concatenate(Jq), np.concatenate(Jo)
                Jq = Jq[:, (q > k.lo + 1e-6) & (q < k.hi - 1e-6)]
                A = Jq.T @ Jq + config.damping * np.eye(Jq.shape[1])
                B = np.linalg.solve(A, Jq.T @ np.concatenate([Jo, e[:, None]], axis=1))
                P = np.concatenate([Jo, e[:, None]], axis=1) - Jq @ B  # rows with the fingers' reply removed
                H += Jo.T @ P[:, :3]
                g += Jo.T @ P[:, 3]
            new[side] = offsets[side] + np.linalg.solve(H + config.damping * np.eye(3), g)
        offsets = new
    return best[1]


def solve_clip(scene, d, qpos, clip, kin, wrist, obj_q, targets, config, hand_length, progress=False):
    """Per side the driver joints (N, n_drivers) and wrists (N, 6) over the clip, the wrists at
    `wrist` (or, with `config.wrist_weight`, corrected per step), object at `obj_q` (`qpos` is the
    working state, left at the last step); the fingers smoothed by `config.smooth_sigma`, the wrist
    corrections twice as wide (as the repair's)."""
    N = clip.n_steps
    wrist_w = None
    if config.wrist_weight is not None:
        wrist_w = {s: config.wrist_weight * np.array([1.0, 1.0, 1.0, *(3 * [hand_length[s]])]) for s in SIDES}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = lambda it: tqdm(it, desc=f"retarget {scene.hand_name} {clip.task.name}", unit="step")  # noqa: E731
    fingers, wrists, _ = _pass(scene, d, qpos, kin, wrist, obj_q, targets, config, range(N), wrist_w, bar)
    if config.smooth_sigma > 0 and N > 2:
        for side in SIDES:
            fingers[side] = np.clip(gaussian_filter1d(fingers[side], config.smooth_sigma, axis=0, mode="nearest"),
                                    kin[side].lo, kin[side].hi)
            wrists[side] = wrist[side] + gaussian_filter1d(wrists[side] - wrist[side], 2 * config.smooth_sigma,
                                                           axis=0, mode="nearest")
    return fingers, wrists
