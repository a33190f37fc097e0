"""Zero-assistance evaluation of a trained run (paper App. "Zero-Assistance Evaluation").

VOC gains and force range exactly 0, deterministic actions, no randomisation (start at the clip's
first frame, no early termination), the run's own clip/reference/initial state. Writes
``eval.json`` (per-rollout and aggregate metrics) and ``eval_frames.npz`` (per-frame errors and
the recorded rollout: object and reference poses, every body's pose, the field), the input of
`fold-warp report` and `fold-warp export-usd`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fold_warp.eval.metrics import add_auc, frame_errors, sample_part_points, trajectory_metrics
from fold_warp.geometry import quat_to_mat


def _run_config(run: Path) -> dict:
    import yaml

    p = run / "config.yaml"
    if not p.exists():
        from fold_warp.rl.runner import TrainError

        raise TrainError(f"{run}: not a training run (no config.yaml)")
    return yaml.safe_load(p.read_text())


def evaluate(run_dir, episodes: int = 1, device: str | None = None, record_field: bool = True) -> dict:
    import torch

    from fold_warp.rl.runner import TrainConfig, _setup, load_encoder, load_run_policy
    from fold_warp.sim.env import EnvConfig, FoldEnv
    from fold_warp.sim.voc import VOCCurriculum

    run = Path(run_dir)
    cfg = _run_config(run)
    stage = cfg["stage"]
    tc = TrainConfig(**{k: v for k, v in cfg["train"].items()})
    if device is not None:
        tc.device = device
    scene, clip, ref = _setup(tc, stage)
    mode = {"imitator": "imitator", "baseline": "baseline"}.get(stage, "residual")
    chord = bool(cfg["preset"].get("append_field_latent", False)) and stage == "baseline"
    env = FoldEnv(scene, clip, ref, episodes, tc.device,
                  EnvConfig(mode=mode, random_start=False, early_termination=False, field=mode != "imitator",
                            terminate_on_overflow=False, auto_reset=False,
                            latent_in_obs=True if chord else None, seed=tc.seed),
                  VOCCurriculum(clip.demo.T, enabled=False))
    policy, ppath = load_run_policy(run, env.tdev)
    if mode == "residual" and getattr(policy, "use_latent", False) or chord:
        enc = Path(tc.encoder_run) if tc.encoder_run else run.parent / "encoder"
        if (enc / "encoder.pt").exists():
            from fold_warp.field.encoder import field_latent_fn

            env.latent_fn = field_latent_fn(load_encoder(enc / "encoder.pt", env.tdev))
    import warp as wp

    T = clip.n_steps
    rec = {k: [] for k in ("pos", "quat", "alpha", "contact", "xpos", "xquat", "anchors", "forces", "mask")}
    obs = env.observations()
    for _ in range(T - 1):
        with torch.no_grad():
            a = policy.act(obs, deterministic=True)
        obs, _, _, info = env.step(a)
        pos, quat, _, _, al, _ = env._object_state()
        # copies: on the CPU these tensors are views of the simulator's state
        rec["pos"].append(pos.cpu().numpy().copy())
        rec["quat"].append(quat.cpu().numpy().copy())
        rec["alpha"].append(al.cpu().numpy().copy())
        rec["contact"].append(info["contact_reward"].cpu().numpy().copy())
        rec["xpos"].append(env.sim.torch_view("xpos").cpu().numpy().copy())
        rec["xquat"].append(env.sim.torch_view("xquat").cpu().numpy().copy())
        if record_field and env.field is not None:
            rec["anchors"].append(wp.to_torch(env.field.world_pos).cpu().numpy().copy())
            f = wp.to_torch(env.field.forces).cpu().numpy().copy()
            R = quat_to_mat(quat.cpu().numpy())
            rec["forces"].append(np.einsum("wij,wnj->wni", R, f))  # object frame -> world
            rec["mask"].append(wp.to_torch(env.field.mask).cpu().numpy().astype(bool))
    arr = {k: np.stack(v, 1) for k, v in rec.items() if v}  # (W, T-1, ...)
    ref_idx = np.arange(1, T)  # post-action samples against the reference at the same step
    parts = sample_part_points(scene.obj, 300, 0)
    rollouts, frames = [], {"pos_err_m": [], "rot_err_deg": [], "joint_err_deg": []}
    for w in range(episodes):
        m = trajectory_metrics(arr["pos"][w], arr["quat"][w], arr["alpha"][w], clip.object_pos[ref_idx],
                               clip.object_quat[ref_idx], clip.articulation[ref_idx])
        m["contact_mean"] = float(arr["contact"][w].mean())
        m["add_auc"] = add_auc(parts, arr["pos"][w], arr["quat"][w], arr["alpha"][w], clip.object_pos[ref_idx],
                               clip.object_quat[ref_idx], clip.articulation[ref_idx])
        e = frame_errors(arr["pos"][w], arr["quat"][w], arr["alpha"][w], clip.object_pos[ref_idx],
                         clip.object_quat[ref_idx], clip.articulation[ref_idx])
        frames["pos_err_m"].append(e["pos_m"])
        frames["rot_err_deg"].append(e["rot_deg"])
        frames["joint_err_deg"].append(e["joint_deg"])
        rollouts.append(m)
    keys = ("sr", "pos_cm", "rot_deg", "joint_deg", "contact_mean")
    agg = {k: float(np.mean([r[k] for r in rollouts])) for k in keys}
    agg["diverged"] = any(r["diverged"] for r in rollouts)
    agg.update({f"sim_{k}": v for k, v in env.sim.health().items() if k in ("nan_worlds", "overflow_worlds")})
    out = {"run": str(run), "method": stage, "hand": tc.hand, "task": clip.task.name, "policy": str(ppath),
           "episodes": episodes, "voc": "off (gains and force range exactly 0)", "deterministic": True,
           "rollouts": rollouts, "aggregate": agg, "frames": T - 1, "rate_hz": clip.rate_hz}
    (run / "eval.json").write_text(json.dumps(out, indent=2))
    np.savez_compressed(run / "eval_frames.npz", **{k: np.stack(v) for k, v in frames.items()},
                        ref_pos=clip.object_pos[ref_idx], ref_quat=clip.object_quat[ref_idx],
                        ref_alpha=clip.articulation[ref_idx], rate_hz=clip.rate_hz, **arr)
    return out
