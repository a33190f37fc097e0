"""Offline field dataset: what the object needs to follow the demonstration, spread over the
anchors the demo's hands touch.

Per control step of a clip: object inverse dynamics with MuJoCo on the object alone (demo pose,
velocity and finite-difference acceleration) gives the 7-d generalized force (root force and torque
about the object origin, object frame, + the hinge torque); the anchors within the contact
threshold of the retargeted robot hands at the reference state are active; the generalized force is
allocated over them with the 7-row QP (ProxSuite). Extra samples per step perturb the target
(scale 0.5-1.5 and 10 % noise) and drop 20 % of the active anchors, for variety.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fold_warp.errors import DataError


def object_generalized_force(scene, clip) -> np.ndarray:
    """(N, 7) generalized force that makes the free object follow the clip (MuJoCo inverse dynamics)."""
    import mujoco

    from fold_warp.geometry import quat_to_mat

    m = scene.obj.build_spec().compile()
    d = mujoco.MjData(m)
    N = clip.n_steps
    R = quat_to_mat(clip.object_quat)
    qvel = np.concatenate([clip.object_lin_vel, np.einsum("nji,nj->ni", R, clip.object_ang_vel),
                           clip.articulation_vel[:, None]], 1)
    qacc = np.zeros_like(qvel)
    qacc[:-1] = (qvel[1:] - qvel[:-1]) * clip.rate_hz
    qacc[-1] = qacc[-2]
    out = np.zeros((N, 7))
    for t in range(N):
        d.qpos[:] = np.concatenate([clip.object_pos[t], clip.object_quat[t], [clip.articulation[t]]])
        d.qvel[:] = qvel[t]
        d.qacc[:] = qacc[t]
        mujoco.mj_inverse(m, d)
        f = d.qfrc_inverse.copy()
        out[t, :3] = R[t].T @ f[:3]  # world force -> object frame
        out[t, 3:6] = f[3:6]  # free-joint rotational DoFs: torque about the origin, body frame
        out[t, 6] = f[6]
    return out


def contact_region(scene, clip, ref, threshold: float | None = None):
    """Per step the anchors within `threshold` of the robot hands at the reference state, with the
    anchors' object-frame positions/normals at the reference articulation (all steps batched)."""
    from fold_warp.field.force_field import FieldConfig, ForceField
    from fold_warp.sim.batch import BatchSim

    N = clip.n_steps
    threshold = FieldConfig().contact_threshold if threshold is None else float(threshold)
    sim = BatchSim.posed(scene, ref.qpos, "cpu")  # every launch below runs on the CPU arrays' device
    import warp as wp

    with wp.ScopedDevice(sim.device):
        ff = ForceField(scene, sim, clip, FieldConfig(contact_threshold=threshold, anchor_articulation="current"))
        ff._set_step(np.minimum(np.arange(N), N - 1))
        ff.compute()
        o = ff.outputs()
    return o["anchor_pos"], o["anchor_normal"], o["mask"]


def build_field_dataset(scene, clip, ref, samples_per_step: int = 4, threshold: float | None = None, seed: int = 0,
                        progress: bool = False) -> dict:
    """`threshold`: the contact-map distance (m); None = `FieldConfig`'s, the one the online field uses."""
    from fold_warp.field.allocation import ProxSuiteAllocator

    rng = np.random.default_rng(seed)
    gen = object_generalized_force(scene, clip)
    pos, nrm, mask = contact_region(scene, clip, ref, threshold)
    part = np.asarray(scene.anchors.part)
    N = clip.n_steps
    reps = []
    for k in range(samples_per_step):
        g = gen.copy()
        m = mask.copy()
        if k:
            g = g * rng.uniform(0.5, 1.5, (N, 1)) + rng.normal(0, 0.1, (N, 7)) * np.linalg.norm(g, axis=1, keepdims=True)
            m &= rng.uniform(size=m.shape) > 0.2
        reps.append((g, m))
    G = np.concatenate([r[0] for r in reps])
    M = np.concatenate([r[1] for r in reps])
    P, Nn = np.tile(pos, (samples_per_step, 1, 1)), np.tile(nrm, (samples_per_step, 1, 1))
    forces, info = ProxSuiteAllocator(eps_abs=1e-5)(P, Nn, M, G, part=part)
    bad = info.status == 4
    if bad.any():
        raise DataError(f"field dataset: ProxSuite failed on {int(bad.sum())} of {len(G)} samples")
    return {"pos": P.astype(np.float32), "normal": Nn.astype(np.float32), "force": forces.astype(np.float32),
            "active": M, "part": part.astype(np.int64), "gen": G.astype(np.float32),
            "step": np.tile(np.arange(N), samples_per_step)}


def save_dataset(ds: dict, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **ds)
    tmp.replace(path)
    return path


def load_dataset(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise DataError(f"field dataset not found: {path}")
    z = np.load(path)
    need = {"pos", "normal", "force", "active", "part", "gen"}
    if not need <= set(z.files):
        raise DataError(f"{path}: missing arrays {sorted(need - set(z.files))}")
    return {k: z[k] for k in z.files}
