"""`fold-warp sim check`: a scripted finger open/close run of the batched simulator, with world 0
stepped in parallel by C MuJoCo as the reference."""

from __future__ import annotations

import time

import numpy as np


def scripted_ctrl(scene, t: float, period: float = 1.0) -> np.ndarray:
    """Wrists held at home, fingers cycling open -> closed -> open over `period` seconds."""
    ctrl = scene.home_ctrl.copy()
    s = 0.5 * (1.0 - np.cos(2.0 * np.pi * t / period))
    m = scene.model
    for h in scene.hands.values():
        lo, hi = h.ctrl_lo[len(h.wrist_act):].copy(), h.ctrl_hi[len(h.wrist_act):].copy()
        # an actuator without a control range cycles over its joint's range (never a NaN target)
        jr = m.jnt_range[m.actuator_trnid[np.asarray(h.finger_act), 0]]
        bad = ~(np.isfinite(lo) & np.isfinite(hi)) | (hi <= lo)
        lo[bad], hi[bad] = jr[bad, 0], jr[bad, 1]
        ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        ctrl[np.asarray(h.finger_act)[ok]] = (lo + s * (hi - lo))[ok]
    return ctrl


def sim_check(hand: str = "allegro", obj: str = "box", nworld: int = 8, steps: int = 100,
              device: str | None = None, hand_mjcf=None, hand_spec=None, nconmax: int = 64) -> dict:
    import mujoco

    from fold_warp.sim.batch import BatchSim
    from fold_warp.sim.scene import SUBSTEPS, build_scene

    scene = build_scene(hand, obj, hand_mjcf=hand_mjcf, hand_spec=hand_spec)
    sim = BatchSim(scene.model, nworld, device, nconmax=nconmax, home_qpos=scene.home_qpos,
                   home_ctrl=scene.home_ctrl)
    ref = mujoco.MjData(scene.model)
    ref.qpos[:] = scene.home_qpos
    ref.ctrl[:] = scene.home_ctrl
    ctrl_view = sim.torch_view("ctrl")
    qvel_max, err_max = 0.0, 0.0
    t0 = time.perf_counter()
    for k in range(steps):
        ctrl = scripted_ctrl(scene, k / 60.0)
        ctrl_view[:] = ctrl_view.new_tensor(ctrl)
        ref.ctrl[:] = ctrl
        sim.step()
        for _ in range(SUBSTEPS):
            mujoco.mj_step(scene.model, ref)
        qpos = sim.torch_view("qpos")[0].cpu().numpy()
        err_max = max(err_max, float(np.abs(qpos - ref.qpos).max()))
        qvel_max = max(qvel_max, float(sim.torch_view("qvel").abs().max()))
    wall = time.perf_counter() - t0
    out = {"hand": scene.hand_name, "object": obj, "nworld": nworld, "device": sim.device, **sim.health(),
           "max_abs_qvel": qvel_max, "max_qpos_err_vs_mujoco": err_max, "wall_s": wall}
    out["steps"] = steps
    return out
