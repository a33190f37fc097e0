"""Resets of finished worlds, on the device: each starts at a clip step (the first, or a random one
at least `min_episode` steps before the end) in the reference state there: the retargeted robot
pose and targets, the object at its reference pose moving at its reference velocity (optionally the
hands parked at home)."""

from __future__ import annotations


def start_frames(config, T: int, draws):
    """(W,) int32 start steps for every world (the resetting ones take theirs): the first, or with
    `config.random_start` one drawn from `draws` (env/draws.WorldDraws) at least `min_episode` steps
    before the end."""
    import torch

    if config.random_start:
        return draws.integers(max(1, T - config.min_episode), stream=0).to(torch.int32)
    return torch.zeros(len(draws.world), dtype=torch.int32, device=draws.world.device)


def reset_state(tables, t0, nv: int, home_qpos=None, hand_qpos=None):
    """The reset state at clip steps `t0` (n,): qpos (n, nq), qvel (n, nv), ctrl (n, nu). With
    `home_qpos` (nq,) and `hand_qpos` (indices), those qpos are set to the home pose."""
    import torch

    from fold_warp.sim import rewards as R

    tb = tables
    tl = t0.long()
    q = tb.r_qpos[tl].clone()
    if home_qpos is not None:  # hands parked at their home pose, away from the object
        q[:, hand_qpos] = home_qpos[hand_qpos]
    qv = torch.zeros(len(tl), nv, device=q.device)
    qv[:, tb.obj_v.start:tb.obj_v.start + 3] = tb.r_linvel[tl]
    qv[:, tb.obj_v.start + 3:tb.obj_v.stop] = R.quat_apply_inv(tb.r_quat[tl], tb.r_angvel[tl])
    qv[:, tb.hinge_v] = tb.r_alpha_vel[tl]
    return q, qv, tb.r_ctrl[tl]
