"""Contact statistics for the rewards: per world, hand link and object part, the force-weighted
contact position and inward contact normal (in the part's frame), the total normal force per
hand-part pair, and the deepest hand-object penetration per hand. One thread per active contact
(atomic sums).
"""

from __future__ import annotations

import warp as wp
from mujoco_warp._src.support import contact_force_fn  # noqa: PLC2701 - per-contact force decode

from fold_warp.kernels.types import vec5
from fold_warp.kernels.wrench import rotvec_of


@wp.kernel
def _contact_stats(
    opt_cone: int, njmax: int, nacon: wp.array(dtype=int), c_pos: wp.array(dtype=wp.vec3),
    c_frame: wp.array(dtype=wp.mat33), c_friction: wp.array(dtype=vec5), c_dim: wp.array(dtype=int),
    c_efc: wp.array2d(dtype=int), c_adhesion: wp.array(dtype=float), c_geom: wp.array(dtype=wp.vec2i),
    c_dist: wp.array(dtype=float), c_world: wp.array(dtype=int), efc_force: wp.array2d(dtype=float),
    geom_slot: wp.array(dtype=int), geom_side: wp.array(dtype=int), geom_part: wp.array(dtype=int),
    body_top: int, body_bottom: int, xpos: wp.array2d(dtype=wp.vec3), xmat: wp.array2d(dtype=wp.mat33),
    acc_pos: wp.array3d(dtype=wp.vec3), acc_w: wp.array3d(dtype=float), pair_force: wp.array3d(dtype=float),
    depth: wp.array2d(dtype=float), acc_nrm: wp.array3d(dtype=wp.vec3),
):
    i = wp.tid()
    if i >= nacon[0]:
        return
    g = c_geom[i]
    hand = int(-1)
    part = int(-1)
    inward = float(1.0)  # the contact normal points from geom 0 to geom 1: into the object if it is geom 1
    if geom_side[g[0]] >= 0 and geom_part[g[1]] >= 0:
        hand = g[0]
        part = geom_part[g[1]]
    elif geom_side[g[1]] >= 0 and geom_part[g[0]] >= 0:
        hand = g[1]
        part = geom_part[g[0]]
        inward = -1.0
    if hand < 0:
        return
    w = c_world[i]
    side = geom_side[hand]
    f = contact_force_fn(opt_cone, c_frame, c_friction, c_dim, c_efc, c_adhesion, efc_force, njmax, nacon, w, i,
                         False)
    fn = wp.max(f[0], 0.0)
    wp.atomic_add(pair_force, w, side, part, fn)
    wp.atomic_max(depth, w, side, -c_dist[i])
    slot = geom_slot[hand]
    if slot >= 0 and fn > 0.0:
        body = body_bottom
        if part == 0:
            body = body_top
        rt = wp.transpose(xmat[w, body])
        local = rt * (c_pos[i] - xpos[w, body])
        fr = c_frame[i]
        wp.atomic_add(acc_pos, w, slot, part, local * fn)
        wp.atomic_add(acc_w, w, slot, part, fn)
        wp.atomic_add(acc_nrm, w, slot, part, rt * wp.vec3(fr[0, 0], fr[0, 1], fr[0, 2]) * (inward * fn))


def contact_stats(m, d, tables: dict, body_top: int, body_bottom: int, out: dict) -> None:
    """`tables`: geom_slot/geom_side/geom_part (ngeom,) int device arrays; `out`: acc_pos (W, S, 2)
    vec3, acc_w (W, S, 2), pair_force (W, 2, 2), depth (W, 2), acc_nrm (W, S, 2) vec3: zeroed here,
    then accumulated."""
    for k in ("acc_pos", "acc_w", "pair_force", "depth", "acc_nrm"):
        out[k].zero_()
    c = d.contact
    wp.launch(_contact_stats, dim=c.dist.shape[0],
              inputs=[int(m.opt.cone), int(d.njmax), d.nacon, c.pos, c.frame, c.friction, c.dim, c.efc_address,
                      c.adhesion, c.geom, c.dist, c.worldid, d.efc.force, tables["geom_slot"], tables["geom_side"],
                      tables["geom_part"], int(body_top), int(body_bottom), d.xpos, d.xmat],
              outputs=[out["acc_pos"], out["acc_w"], out["pair_force"], out["depth"], out["acc_nrm"]],
              device=c.dist.device)


# ------------------------------------------------------------------ the reward terms, one thread per world
@wp.func
def _quat_angle(a0: float, a1: float, a2: float, a3: float, b0: float, b1: float, b2: float, b3: float) -> float:
    """Angle of the rotation a b^-1 (w, x, y, z quaternions), the shorter way (sim/rewards.quat_angle):
    the length of the wrench kernel's log map."""
    return wp.length(rotvec_of(wp.quat(a1, a2, a3, a0) * wp.quat(-b1, -b2, -b3, b0)))  # a conj(b)


@wp.kernel
def _reward_terms(
    T: int, t: wp.array(dtype=wp.int32),
    pos: wp.array2d(dtype=float), quat: wp.array2d(dtype=float), alpha: wp.array(dtype=float),
    r_pos: wp.array2d(dtype=float), r_quat: wp.array2d(dtype=float), r_alpha: wp.array(dtype=float),
    wpos: wp.array3d(dtype=float), wquat: wp.array3d(dtype=float), pts: wp.array4d(dtype=float),
    r_wpos: wp.array3d(dtype=float), r_wquat: wp.array3d(dtype=float), r_pts: wp.array4d(dtype=float),
    pts_valid: wp.array2d(dtype=wp.int32),
    fingers: wp.array2d(dtype=float), r_fingers: wp.array2d(dtype=float), ranges: wp.array(dtype=float),
    acc_pos: wp.array4d(dtype=float), acc_w: wp.array3d(dtype=float), r_contacts: wp.array3d(dtype=float),
    slot_side: wp.array(dtype=wp.int32), pair_force: wp.array3d(dtype=float), depth: wp.array2d(dtype=float),
    actions: wp.array2d(dtype=float),
    tips: wp.array4d(dtype=float), prev_tips: wp.array4d(dtype=float), r_tips: wp.array4d(dtype=float),
    prev_wpos: wp.array3d(dtype=float), prev_wquat: wp.array3d(dtype=float),
    terms: wp.array2d(dtype=float), info: wp.array2d(dtype=float),
):
    w = wp.tid()
    tt = wp.min(int(t[w]), T - 1)
    tp = wp.max(tt - 1, 0)
    # object tracking: exp(-10 d_p) exp(-d_r) exp(-5 d_a)
    dx = pos[w, 0] - r_pos[tt, 0]
    dy = pos[w, 1] - r_pos[tt, 1]
    dz = pos[w, 2] - r_pos[tt, 2]
    d_p = wp.sqrt(dx * dx + dy * dy + dz * dz)
    d_r = _quat_angle(r_quat[tt, 0], r_quat[tt, 1], r_quat[tt, 2], r_quat[tt, 3],
                      quat[w, 0], quat[w, 1], quat[w, 2], quat[w, 3])
    da = alpha[w] - r_alpha[tt]
    task = wp.exp(-10.0 * d_p) * wp.exp(-1.0 * d_r) * wp.exp(-5.0 * (0.5 * da * da))
    # hand imitation, per hand 0.5 wrist + 0.5 keypoints, mean over the hands
    imi = float(0.0)
    K = pts.shape[2]
    for h in range(2):
        ex = wpos[w, h, 0] - r_wpos[tt, h, 0]
        ey = wpos[w, h, 1] - r_wpos[tt, h, 1]
        ez = wpos[w, h, 2] - r_wpos[tt, h, 2]
        hp = wp.sqrt(ex * ex + ey * ey + ez * ez)
        hr = _quat_angle(r_wquat[tt, h, 0], r_wquat[tt, h, 1], r_wquat[tt, h, 2], r_wquat[tt, h, 3],
                         wquat[w, h, 0], wquat[w, h, 1], wquat[w, h, 2], wquat[w, h, 3])
        wrist = 0.5 * (wp.exp(-3.0 * hr) + wp.exp(-10.0 * hp))
        s = float(0.0)
        nv = float(0.0)
        for k in range(K):
            if pts_valid[h, k] != 0:
                kx = pts[w, h, k, 0] - r_pts[tt, h, k, 0]
                ky = pts[w, h, k, 1] - r_pts[tt, h, k, 1]
                kz = pts[w, h, k, 2] - r_pts[tt, h, k, 2]
                s += wp.exp(-20.0 * wp.sqrt(kx * kx + ky * ky + kz * kz))
                nv += 1.0
        imi += 0.5 * (0.5 * wrist + 0.5 * s / wp.max(nv, 1.0))
    # joint reference: mean_j exp(-500 * 0.5 (q - q*)^2 / range_j)
    J = fingers.shape[1]
    bc = float(0.0)
    for j in range(J):
        e = fingers[w, j] - r_fingers[tt, j]
        bc += wp.exp(-250.0 * e * e / ranges[j])
    bc = bc / float(J)
    # contact: per (slot, part) exp(-10 |c - c*|), exp(-10) where one side touches, 1 where neither; the
    # mean over each hand's slots, then the parts, then the hands that have slots
    S = acc_w.shape[1]
    side_sum0 = float(0.0)
    side_sum1 = float(0.0)
    cnt0 = float(0.0)
    cnt1 = float(0.0)
    for sl in range(S):
        rs = float(0.0)
        for p in range(2):
            wt = acc_w[w, sl, p]
            robot = wt > 1.0e-6
            demo = r_contacts[tt, sl, 3] == float(p)
            r = float(1.0)
            if robot and demo:
                inv = 1.0 / wp.max(wt, 1.0e-6)
                cx = acc_pos[w, sl, p, 0] * inv - r_contacts[tt, sl, 0]
                cy = acc_pos[w, sl, p, 1] * inv - r_contacts[tt, sl, 1]
                cz = acc_pos[w, sl, p, 2] * inv - r_contacts[tt, sl, 2]
                r = wp.exp(-10.0 * wp.sqrt(cx * cx + cy * cy + cz * cz))
            elif robot != demo:
                r = wp.exp(-10.0)
            rs += 0.5 * r
        if slot_side[sl] == 0:
            side_sum0 += rs
            cnt0 += 1.0
        else:
            side_sum1 += rs
            cnt1 += 1.0
    con = float(0.0)
    present = float(0.0)
    if cnt0 > 0.0:
        con += side_sum0 / cnt0
        present += 1.0
    if cnt1 > 0.0:
        con += side_sum1 / cnt1
        present += 1.0
    con = con / present
    # penalties: force above 500 N per hand-part pair (mean), actions squared (mean), penetration (sum)
    hf = float(0.0)
    pen = float(0.0)
    for h in range(2):
        hf += wp.max(pair_force[w, h, 0] - 500.0, 0.0) + wp.max(pair_force[w, h, 1] - 500.0, 0.0)
        pen += wp.max(depth[w, h], 0.0)
    A = actions.shape[1]
    act = float(0.0)
    for i in range(A):
        act += actions[w, i] * actions[w, i]
    # motion consistency: fingertip and wrist displacements and wrist rotation per step against the reference's
    F = tips.shape[2]
    dt = float(0.0)
    dwr = float(0.0)
    dth = float(0.0)
    for h in range(2):
        for f in range(F):
            mx = (tips[w, h, f, 0] - prev_tips[w, h, f, 0]) - (r_tips[tt, h, f, 0] - r_tips[tp, h, f, 0])
            my = (tips[w, h, f, 1] - prev_tips[w, h, f, 1]) - (r_tips[tt, h, f, 1] - r_tips[tp, h, f, 1])
            mz = (tips[w, h, f, 2] - prev_tips[w, h, f, 2]) - (r_tips[tt, h, f, 2] - r_tips[tp, h, f, 2])
            dt += wp.sqrt(mx * mx + my * my + mz * mz)
        vx = (wpos[w, h, 0] - prev_wpos[w, h, 0]) - (r_wpos[tt, h, 0] - r_wpos[tp, h, 0])
        vy = (wpos[w, h, 1] - prev_wpos[w, h, 1]) - (r_wpos[tt, h, 1] - r_wpos[tp, h, 1])
        vz = (wpos[w, h, 2] - prev_wpos[w, h, 2]) - (r_wpos[tt, h, 2] - r_wpos[tp, h, 2])
        dwr += wp.sqrt(vx * vx + vy * vy + vz * vz)
        th = _quat_angle(wquat[w, h, 0], wquat[w, h, 1], wquat[w, h, 2], wquat[w, h, 3],
                         prev_wquat[w, h, 0], prev_wquat[w, h, 1], prev_wquat[w, h, 2], prev_wquat[w, h, 3])
        rth = _quat_angle(r_wquat[tt, h, 0], r_wquat[tt, h, 1], r_wquat[tt, h, 2], r_wquat[tt, h, 3],
                          r_wquat[tp, h, 0], r_wquat[tp, h, 1], r_wquat[tp, h, 2], r_wquat[tp, h, 3])
        dth += wp.abs(th - rth)
    motion = (wp.exp(-100.0 * dt / float(2 * F)) + wp.exp(-100.0 * dwr / 2.0) + wp.exp(-10.0 * dth / 2.0)) / 3.0
    terms[w, 0] = task
    terms[w, 1] = imi
    terms[w, 2] = bc
    terms[w, 3] = con
    terms[w, 4] = hf / 4.0
    terms[w, 5] = act / float(A)
    terms[w, 6] = pen
    terms[w, 7] = motion
    info[w, 0] = d_p
    info[w, 1] = d_r * (180.0 / wp.pi)
    info[w, 2] = wp.abs(da) * (180.0 / wp.pi)
    info[w, 3] = float(tt)


REWARD_TERMS = ("task", "imitation", "joint_ref", "contact", "high_force", "action", "penetration", "motion")


def reward_terms(tables, t, obj, hands, fingers, contacts: dict, a, prev: dict, imitation_points: str = "fingertips"):
    """The reward stage of ``env/reward_terms.reward_terms`` (without CHORD's terms) in one launch: the
    same arguments (torch tensors on the env's device), the same (terms, info); every output a view of
    one (W, 8) / (W, 4) float32 tensor."""
    import torch

    tb = tables
    W = t.shape[0]
    dev = t.device
    pts, r_pts, valid = ((hands.tips, tb.r_tips, tb.tips_valid) if imitation_points == "fingertips"
                         else (hands.kp, tb.r_kp, tb.kp_valid))
    out = torch.empty((W, len(REWARD_TERMS)), dtype=torch.float32, device=dev)
    inf = torch.empty((W, 4), dtype=torch.float32, device=dev)
    f = wp.from_torch
    args = [int(tb.T), f(t.to(torch.int32)), f(obj.pos), f(obj.quat), f(obj.alpha), f(tb.r_pos), f(tb.r_quat),
            f(tb.r_alpha), f(hands.wpos), f(hands.wquat), f(pts), f(tb.r_wrist_pos), f(tb.r_wrist_quat), f(r_pts),
            f(valid.to(torch.int32)), f(fingers), f(tb.r_finger_ctrl), f(tb.joint_ranges), f(contacts["acc_pos"]),
            f(contacts["acc_w"]), f(tb.r_contacts), f(tb.slot_side.to(torch.int32)), f(contacts["pair_force"]),
            f(contacts["depth"]), f(a), f(hands.tips), f(prev["tips"]), f(tb.r_tips), f(prev["wpos"]),
            f(prev["wquat"])]
    wp.launch(_reward_terms, dim=W, inputs=args, outputs=[f(out), f(inf)], device=wp.device_from_torch(dev))
    terms = {k: out[:, i] for i, k in enumerate(REWARD_TERMS)}
    info = {"pos_err": inf[:, 0], "rot_err_deg": inf[:, 1], "joint_err_deg": inf[:, 2], "contact_reward": terms["contact"],
            "step": inf[:, 3].long()}
    return terms, info
