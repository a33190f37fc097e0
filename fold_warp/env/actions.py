"""Actions -> actuator targets (DexMachina's "hybrid" mapping), per hand, left then right.

An action is [-1, 1] per dimension: per hand 6 wrist dimensions then its finger actuators. The wrist
target is the reference wrist at t+1 plus [scale_pos, scale_rot] x action (a residual on the
reference); fingers map absolutely over their actuator range (coupled joints follow their drivers
through the model's equalities), or with ``finger_action="residual"`` (CHORD's control) to the
reference finger targets at t+1 plus finger_scale x action, clipped to the range. `hands_away`
parks the hands at their home pose instead.
"""

from __future__ import annotations

from fold_warp.errors import SimulationError


def clamp_actions(actions, nworld: int, action_dim: int, device):
    """`actions` as a float32 tensor on `device`, clipped to [-1, 1], shape-checked (W, action_dim)."""
    import torch

    a = torch.clamp(torch.as_tensor(actions, dtype=torch.float32, device=device), -1.0, 1.0)
    if a.shape != (nworld, action_dim):
        raise SimulationError(f"actions: shape {tuple(a.shape)}, expected ({nworld}, {action_dim})")
    return a


def write_targets(ctrl, a, wrist_next, tables, wrist_scale, hands_away: bool = False, ctrl_next=None,
                  finger_scale: float = 0.15) -> None:
    """Write the actuator targets of actions `a` (W, action_dim) into `ctrl` (W, nu) in place;
    `wrist_next` (W, 2, 6) is the reference wrist at t+1, `tables` the env's (wrist_act,
    finger_act, finger_lo, finger_hi, n_act, home_wrist); `ctrl_next` (W, nu), the reference targets
    at t+1, makes the fingers residual on them."""
    import torch

    sw, sr = (float(x) for x in wrist_scale)  # scalars, not a tensor built from the host each step (a sync)
    o = 0
    for s in range(2):
        aw, af = a[:, o:o + 6], a[:, o + 6:o + tables.n_act[s]]
        o += tables.n_act[s]
        lo, hi = tables.finger_lo[s], tables.finger_hi[s]
        if hands_away:
            ctrl[:, tables.wrist_act[s]] = tables.home_wrist[6 * s:6 * s + 6]
            ctrl[:, tables.finger_act[s]] = lo
        else:
            ctrl[:, tables.wrist_act[s]] = wrist_next[:, s] + torch.cat([sw * aw[:, :3], sr * aw[:, 3:]], 1)
            if ctrl_next is None:
                ctrl[:, tables.finger_act[s]] = lo + 0.5 * (af + 1.0) * (hi - lo)
            else:
                ctrl[:, tables.finger_act[s]] = torch.minimum(torch.maximum(
                    ctrl_next[:, tables.finger_act[s]] + finger_scale * af, lo), hi)


def reference_actions(ctrl_next, tables, residual_fingers: bool = False):
    """The actions that command `ctrl_next` (W, nu) exactly: zero wrist offsets and the finger targets
    mapped back onto [-1, 1] (residual fingers: zero)."""
    import torch

    out = []
    for s in range(2):
        out.append(torch.zeros(ctrl_next.shape[0], 6, device=ctrl_next.device))
        if residual_fingers:
            out.append(torch.zeros(ctrl_next.shape[0], len(tables.finger_act[s]), device=ctrl_next.device))
            continue
        ref = ctrl_next[:, tables.finger_act[s]]
        span = (tables.finger_hi[s] - tables.finger_lo[s]).clamp_min(1e-9)
        out.append(2.0 * (ref - tables.finger_lo[s]) / span - 1.0)
    return torch.cat(out, 1).clamp(-1.0, 1.0)
