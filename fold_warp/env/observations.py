"""The policy's observation vector (W, D), in this order:

finger joint positions and velocities; wrist positions and orientations; object position,
orientation, linear and (body-frame) angular velocity, articulation and its velocity; the next
reference as deltas: object position, rotation vector, articulation, wrist positions, wrist rotation
vectors, actuated finger targets minus positions; each fingertip's distance to the nearest surface
anchor at the parts' current pose (computed the same way in every mode, so the frozen imitator sees
in stage 2 what it saw in stage 1); episode progress t / (T - 1); optionally the field latent.

With ``EnvConfig.imitator_view`` the frozen imitator's own view of that native part follows (after
the latent): the same vector with the object at its reference state at step t, as the prescribed
object of stage 1 showed it (pose at t, the velocity of the step it arrived by, anchors at the
reference pose), the hands as they are. The imitator was trained only on an object on its reference,
where the object-error inputs are one step of reference motion (std 0.6 mm / 0.05 deg); fed the
dynamic object's real errors at zero assistance they sat 130-180 std out, at the normaliser's clip,
and its actions moved by 0.21 on average, twice what the residual (0.1 per unit) can correct. The
residual policy reads the real errors; its imitator reads this view (``rl.policies.ResidualPolicy``).
"""

from __future__ import annotations

from fold_warp.env.state import ObjectState
from fold_warp.sim import rewards as R


def observation_dim(native: int, latent_dim: int, imitator_view: bool) -> int:
    """FoldEnv's observation width: the columns are [native, latent (`latent_dim`; 0 where the latent is
    not observed), the imitator's view of the native part (`imitator_view`)] (``FoldEnv.observations``)."""
    return int(native) * (2 if imitator_view else 1) + int(latent_dim)


def native_dim(obs_dim: int, latent_dim: int, imitator_view: bool) -> int:
    """The native part's width in an observation of `obs_dim` columns (`observation_dim`'s inverse)."""
    return (int(obs_dim) - int(latent_dim)) // (2 if imitator_view else 1)


def imitator_columns(obs, native: int, imitator_view: bool):
    """The frozen imitator's input in an observation (W, obs_dim): its view of the native part (the last
    `native` columns) with `imitator_view`, else the native part itself (the first)."""
    return obs[:, -native:] if imitator_view else obs[:, :native]


def reference_object_state(tables, t, ep_start) -> ObjectState:
    """The object as stage 1 prescribes it at clip steps `t` (W,): the reference pose at t and the
    velocity of the step t-1 -> t it was moved by (`prescribe_object`), or step t's own at an
    episode's first step (`t` == `ep_start`, the reset state's)."""
    import torch

    tb = tables
    tt = t.long().clamp(max=tb.T - 1)
    tv = torch.where(t > ep_start, tt - 1, tt).clamp(min=0)
    quat = tb.r_quat[tt]
    return ObjectState(tb.r_pos[tt], quat, tb.r_linvel[tv], R.quat_apply_inv(quat, tb.r_angvel[tv]), tb.r_alpha[tt],
                       tb.r_alpha_vel[tv])


def observations(tables, t, qpos, qvel, obj, hands, anchors, latent=None, views=()):
    """`tables` the env's, `t` (W,) the current clip steps, `obj`/`hands` state.ObjectState/HandState,
    `anchors` (W, N, 3) world anchor positions, `latent` (W, L) or None; `views` more (obj, anchors)
    pairs, each appended as another native part after the latent (the imitator's view: the same hands,
    another object). The hand parts are computed once for all of them."""
    import torch

    tb = tables
    W = qpos.shape[0]
    tt = t.long().clamp(max=tb.T - 1)
    tn = (tt + 1).clamp(max=tb.T - 1)
    tips = hands.tips.reshape(W, -1, 3)
    hand_state = [qpos[:, tb.finger_qpos], qvel[:, tb.finger_qvel], hands.wpos.reshape(W, -1),
                  hands.wquat.reshape(W, -1)]
    hand_deltas = [(tb.r_wrist_pos[tn] - hands.wpos).reshape(W, -1),
                   R.quat_err_rotvec(tb.r_wrist_quat[tn], hands.wquat).reshape(W, -1),
                   tb.r_finger_ctrl[tn] - qpos[:, tb.finger_act_qpos]]
    progress = (tt.float() / max(tb.T - 1, 1))[:, None]

    def native(o, anc):
        return hand_state + [o.pos, o.quat, o.linvel, o.angvel_b, o.alpha[:, None], o.alpha_vel[:, None],
                             tb.r_pos[tn] - o.pos, R.quat_err_rotvec(tb.r_quat[tn], o.quat),
                             (tb.r_alpha[tn] - o.alpha)[:, None]] + hand_deltas + [
            torch.cdist(tips, anc).min(-1).values, progress]

    parts = native(obj, anchors)
    if latent is not None:
        parts.append(latent)
    for o, anc in views:
        parts += native(o, anc)
    return torch.cat(parts, 1)
