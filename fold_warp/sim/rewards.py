"""Reward terms (torch, batched over worlds; the contact statistics come from a Warp kernel).

DexMachina's terms as the paper uses them (DESIGN §4), with d_p the root position error (m), d_r the
geodesic rotation error (rad) and d_a = (alpha - alpha*)^2 / 2:

- object tracking   r_task = exp(-10 d_p) exp(-1 d_r) exp(-5 d_a)
- hand imitation    per hand 0.5 * 0.5 [exp(-3 d_r,wrist) + exp(-10 d_p,wrist)] + 0.5 mean_k exp(-20 |x_k - x*_k|)
- joint reference   mean_j exp(-500 * 0.5 (q_target_j - q*_j)^2 / range_j)
- contact           per (hand, part, robot link): exp(-10 |c - c*|) with c the force-weighted mean contact
                    point in the part frame and c* the retargeted demo contact; exp(-10) when exactly one
                    side has contact, 1 when neither; mean over links, then over the four hand-part pairs
- motion consistency (FoLD): mean of exp(-100 |dtip - dtip*|) over fingertips (m per step),
                    exp(-100 |dwrist - dwrist*|), exp(-10 | |dtheta| - |dtheta*| |) (wrist rotation per step)
- high-force penalty mean over hand-part pairs of max(0, |F| - 500 N); action penalty mean(a^2)

CHORD's terms (arXiv 2607.00033, Sec. 3.1; preset ``chord``), with sigma_h / sigma_r the contact
wrench supports of the demonstration / the robot per hand, part and direction (kernels/wrench_support):

- contact wrench support per direction b where both support it (> eps):
                    exp(-(max(0, (1-beta) s_h - s_r)^2 + max(0, s_r - (1+beta) s_h)^2) / v), summed over
                    those directions / the demo's directions; mean over the parts the demo touches, then over
                    the hands that touch (0 where the demo has no contact)
- unintended contact per hand: mean over parts of [demo none, robot some] + mean over the demo-free
                    parts of mean_b s_r^2; summed over hands
- missed contact    the fraction of the demo's directions the robot does not support, averaged as above
- object keypoints  mean over both parts and their 6 keypoints (+-1 m along the part axes) of
                    exp(-|x - x*|^2 / 0.1)
- hand keypoints    mean over hands and their wrist + fingertips of exp(-|x - x*|^2 / 0.1)
- hand joints       mean over hands of exp(-sum_j (q_j - q*_j)^2 / 1.0)

Weights: ``REWARD_WEIGHTS`` (paper Table "reward coefficients"; DexMachina and FoLD columns; CHORD's
released training configuration).
"""

from __future__ import annotations

import math

import torch

REWARD_WEIGHTS = {
    "dexmachina": {"task": 1.0, "imitation": 0.3, "motion": 0.0, "joint_ref": 0.3, "contact": 3.0,
                   "high_force": 0.1, "action": 0.01},
    "fold": {"task": 1.0, "imitation": 0.3, "motion": 0.1, "joint_ref": 0.3, "contact": 3.0,
             "high_force": 0.1, "action": 0.01},
    # stage 1: the object is prescribed, the hands learn to track their references
    "imitator": {"task": 0.0, "imitation": 1.0, "motion": 0.0, "joint_ref": 0.5, "contact": 0.0,
                 "high_force": 0.0, "action": 0.01, "penetration": 10.0},
    # CHORD: its object, hand and contact-wrench terms at the weights of its final training stage
    # (the action term stands in for its action-rate penalty)
    "chord": {"object_keypoints": 20.0, "hand_keypoints": 0.25, "hand_joints": 0.25, "cws": 10.0,
              "unintended_contact": 10.0, "missed_contact": 1.0, "action": 0.01},
}
PENALTIES = ("high_force", "action", "penetration", "unintended_contact", "missed_contact")
CHORD_TERMS = ("object_keypoints", "hand_keypoints", "hand_joints", "cws", "unintended_contact", "missed_contact")


# ------------------------------------------------------------------ quaternions (w, x, y, z)
def quat_mul(a, b):
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def quat_conj(q):
    return torch.cat([q[..., :1], -q[..., 1:]], -1)


def _rotate(q, v, sign: float):
    """q v q* (sign +1) or q* v q (sign -1) in closed form, (w^2 - |u|^2) v + 2 (u.v) u +- 2 w (u x v)
    with q = (w, u): the same as the two quaternion products for any q (unit or not), in ~15 tensor
    operations instead of ~70 (each one a kernel launch on a GPU; the VOC, rewards and observations
    rotate a dozen vectors per control step)."""
    w, u = q[..., :1], q[..., 1:]
    u, v = torch.broadcast_tensors(u, v)
    w = w.expand(u.shape[:-1] + (1,))
    return ((w * w - (u * u).sum(-1, keepdim=True)) * v + (2.0 * (u * v).sum(-1, keepdim=True)) * u
            + (2.0 * sign) * w * torch.linalg.cross(u, v, dim=-1))


def quat_apply(q, v):
    return _rotate(q, v, 1.0)


def quat_apply_inv(q, v):
    return _rotate(q, v, -1.0)


def quat_err_rotvec(q_target, q):
    """Rotation vector of q_target q^-1 (world frame), shortest way."""
    e = quat_mul(q_target, quat_conj(q))
    e = torch.where(e[..., :1] < 0, -e, e)
    v = e[..., 1:]
    n = v.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(n, e[..., :1])
    scale = torch.where(n > 1e-7, angle / n.clamp_min(1e-12), 2.0 / e[..., :1].clamp_min(1e-12))
    return v * scale


def quat_angle(q_target, q):
    return quat_err_rotvec(q_target, q).norm(dim=-1)


# ------------------------------------------------------------------ terms
def task_reward(pos, quat, alpha, rpos, rquat, ralpha, scales=(10.0, 1.0, 5.0)):
    d_p = (pos - rpos).norm(dim=-1)
    d_r = quat_angle(rquat, quat)
    d_a = 0.5 * (alpha - ralpha) ** 2
    r = torch.exp(-scales[0] * d_p) * torch.exp(-scales[1] * d_r) * torch.exp(-scales[2] * d_a)
    return r, d_p, d_r


def imitation_reward(wpos, wquat, kp, rwpos, rwquat, rkp, kp_valid):
    """wpos (W, 2, 3), wquat (W, 2, 4), kp (W, 2, K, 3), kp_valid (2, K) bool."""
    d_p = (wpos - rwpos).norm(dim=-1)
    d_r = quat_angle(rwquat, wquat)
    wrist = 0.5 * (torch.exp(-3.0 * d_r) + torch.exp(-10.0 * d_p))
    e = torch.exp(-20.0 * (kp - rkp).norm(dim=-1))  # (W, 2, K)
    v = kp_valid.to(e.dtype)
    keyp = (e * v).sum(-1) / v.sum(-1).clamp_min(1.0)
    return (0.5 * wrist + 0.5 * keyp).mean(-1)


def joint_ref_reward(q_target, q_ref, ranges):
    return torch.exp(-500.0 * 0.5 * (q_target - q_ref) ** 2 / ranges).mean(-1)


def contact_reward(acc_pos, acc_w, ref, slot_side, scale: float = 10.0, eps: float = 1e-6):
    """acc_pos (W, S, 2, 3) force-weighted sums (part frames), acc_w (W, S, 2) weights; ref (W, S, 4)
    demo contact per slot (part-frame xyz + part id); slot_side (S,) 0 left / 1 right."""
    robot_has = acc_w > eps  # (W, S, 2)
    c = acc_pos / acc_w.clamp_min(eps)[..., None]
    parts = torch.arange(2, device=ref.device)
    demo_has = ref[..., 3:4] == parts  # (W, S, 2)
    d = (c - ref[..., None, :3].nan_to_num(0.0)).norm(dim=-1)
    both = robot_has & demo_has
    one = robot_has ^ demo_has
    r = torch.where(both, torch.exp(-scale * d), torch.where(one, math.exp(-scale), torch.ones_like(d)))
    # the mean over the parts of each side's slot mean, over the sides that have slots, as masked sums
    # (no boolean indexing: that synchronises with the host, and the step is captured as a graph)
    w = torch.stack([slot_side == side for side in (0, 1)]).to(r.dtype)  # (2, S)
    cnt = w.sum(1)
    per_side = torch.einsum("wsp,ks->wkp", r, w) / cnt.clamp_min(1.0)[None, :, None]  # (W, 2 sides, 2 parts)
    present = (cnt > 0).to(r.dtype)
    return (per_side.mean(2) * present).sum(1) / present.sum()


def motion_reward(tips, prev_tips, rtips, prev_rtips, wpos, prev_wpos, rwpos, prev_rwpos, wquat, prev_wquat,
                  rwquat, prev_rwquat):
    dt = ((tips - prev_tips) - (rtips - prev_rtips)).norm(dim=-1).mean((-1, -2))
    dw = ((wpos - prev_wpos) - (rwpos - prev_rwpos)).norm(dim=-1).mean(-1)
    th = quat_angle(wquat, prev_wquat)
    rth = quat_angle(rwquat, prev_rwquat)
    da = (th - rth).abs().mean(-1)
    return (torch.exp(-100.0 * dt) + torch.exp(-100.0 * dw) + torch.exp(-10.0 * da)) / 3.0


def high_force_penalty(pair_force, threshold: float = 500.0):
    return torch.relu(pair_force - threshold).mean((-1, -2))


def action_penalty(actions):
    return (actions ** 2).mean(-1)


# ------------------------------------------------------------------ CHORD
def _demo_mean(per_part, part_on):
    """(W, 2, 2) per hand and part -> (W,): mean over the parts where `part_on`, then over the hands
    with any such part (0 where none)."""
    on = part_on.to(per_part.dtype)
    hand = (per_part * on).sum(-1) / on.sum(-1).clamp_min(1.0)
    hand_on = part_on.any(-1).to(per_part.dtype)
    return (hand * hand_on).sum(-1) / hand_on.sum(-1).clamp_min(1.0)


def cws_reward(sig_h, sig_r, beta: float = 0.1, var: float = 0.1, eps: float = 1e-3):
    """CHORD's contact wrench support reward from supports (W, 2, 2, B) of the demo / the robot."""
    act_h, act_r = sig_h > eps, sig_r > eps
    under = ((1.0 - beta) * sig_h - sig_r).clamp_min(0.0)
    over = (sig_r - (1.0 + beta) * sig_h).clamp_min(0.0)
    k = torch.exp(-(under ** 2 + over ** 2) / var)
    n_h = act_h.sum(-1)
    per_part = ((act_h & act_r).to(k.dtype) * k).sum(-1) / n_h.clamp_min(1).to(k.dtype)
    return _demo_mean(per_part, n_h > 0)


def missed_contact_penalty(sig_h, sig_r, eps: float = 1e-3):
    """The fraction of the demo's supported directions the robot leaves unsupported (W,)."""
    act_h, act_r = sig_h > eps, sig_r > eps
    n_h = act_h.sum(-1)
    per_part = (act_h & ~act_r).sum(-1).to(sig_h.dtype) / n_h.clamp_min(1).to(sig_h.dtype)
    return _demo_mean(per_part, n_h > 0)


def unintended_contact_penalty(sig_h, sig_r, eps: float = 1e-3):
    """Robot support on parts the demo leaves free (W,): per hand the fraction of parts touched
    against the demo plus the mean squared support there, summed over hands."""
    free = ~(sig_h > eps).any(-1)  # (W, 2, 2)
    touched = (sig_r > eps).any(-1)
    f = free.to(sig_r.dtype)
    flag = (free & touched).to(sig_r.dtype).mean(-1)
    mag = (f * (sig_r ** 2).mean(-1)).sum(-1) / f.sum(-1).clamp_min(1.0)
    return (flag + mag).sum(-1)


def part_keypoint_reward(pos, quat, alpha, rpos, rquat, ralpha, var: float = 0.1):
    """CHORD's object tracking on both parts (bottom: the root pose; top: the root pose turned about
    the hinge by alpha): mean over 6 keypoints at +-1 m along each part's axes of exp(-d^2 / var)."""
    from fold_warp.kernels.types import HINGE_AXIS

    eye = torch.eye(3, dtype=pos.dtype, device=pos.device)  # made on the device: a capturable step
    axes = torch.cat([eye, -eye])  # (6, 3)          takes no host tensor (tests/test_step_graph.py)
    ax = HINGE_AXIS[0] * eye[0] + HINGE_AXIS[1] * eye[1] + HINGE_AXIS[2] * eye[2]

    def points(p, q, a):
        h = torch.cat([torch.cos(0.5 * a)[:, None], torch.sin(0.5 * a)[:, None] * ax], -1)  # HINGE_AXIS * a
        qs = torch.stack([quat_mul(q, h), q], 1)  # (W, 2, 4): top, bottom
        return p[:, None, None] + quat_apply(qs[:, :, None].expand(-1, -1, 6, -1), axes.expand(len(p), 2, 6, 3))

    d2 = ((points(pos, quat, alpha) - points(rpos, rquat, ralpha)) ** 2).sum(-1)
    return torch.exp(-d2 / var).mean((-1, -2))


def hand_keypoint_reward(wpos, tips, rwpos, rtips, var: float = 0.1):
    """CHORD's hand imitation: mean over hands and their wrist + fingertips of exp(-d^2 / var);
    wpos (W, 2, 3), tips (W, 2, F, 3)."""
    d2 = ((torch.cat([wpos[:, :, None], tips], 2) - torch.cat([rwpos[:, :, None], rtips], 2)) ** 2).sum(-1)
    return torch.exp(-d2 / var).mean((-1, -2))


def hand_joint_reward(q, q_ref, sizes, var: float = 1.0):
    """CHORD's joint tracking: mean over hands of exp(-sum_j (q_j - q*_j)^2 / var); q (W, J) both
    hands' joints, `sizes` the joints per hand."""
    e = ((q - q_ref) ** 2).split(list(sizes), dim=1)
    return torch.stack([torch.exp(-x.sum(-1) / var) for x in e], -1).mean(-1)


def total_reward(terms: dict, weights: dict):
    r = torch.zeros_like(next(iter(terms.values())))
    for k, w in weights.items():
        if k in terms and w:
            r = r - w * terms[k] if k in PENALTIES else r + w * terms[k]
    return r
