"""Zero-assistance evaluation of a trained run (paper App. "Zero-Assistance Evaluation").

VOC gains and force range exactly 0, deterministic actions, no randomisation (start at the clip's
first frame, no early termination), the run's own clip (at its preset's control rate and motion
speed), reference and initial state. The first action already sees the start state's real field and
latent. Beside the run's own policy, every evaluation rolls out the **replay**, so every table shows
what learning added (``Stage.replay``): for the FoLD and DexMachina rows the frozen stage-1
imitator's deterministic actions with a dynamic object, zero residual and zero assistance (residual
mode, field on, VOC off) — the residual policy with its residual output forced to zero; its imitator
is the one a residual policy wraps, the run itself for an imitator run, and the sibling run
``<run>/../imitator`` for a baseline (``eval.json`` says when there is none). For the CHORD rows,
which have no imitator, the actions that command the reference exactly (their residual control's
zero action) in the run's own environment.

The object-tracking metrics of a row are ``metrics.KEYS`` (Contact Mean), or ``metrics.CHORD_KEYS``
for the CHORD rows (reward set ``chord``: CWS Mean, the temporal mean of ``info["cws_reward"]``, in
place of Contact Mean); ``eval.json`` names them under ``metrics``.

Writes ``eval.json`` (per-rollout and aggregate metrics: object tracking and hand tracking, the
``replay`` and the ``static_object`` floor: the scores of an object that never moves) and
``eval_frames.npz`` (per-frame errors, the replay's with a ``replay_`` prefix, and the recorded
rollout: object and reference poses, every body's pose, the field, the per-step contact reward
``contact`` and, for the CHORD rows, CWS reward ``cws``), the input of `fold-warp report` and
`fold-warp export-usd`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fold_warp.errors import FoldError
from fold_warp.eval.metrics import (CHORD_KEYS, HAND_KEYS, KEYS, add_auc, add_auc_mean, cws_mean, frame_errors,
                                    hand_frame_errors, hand_tracking_metrics, sample_part_points, trajectory_metrics)
from fold_warp.geometry import quat_to_mat

FROZEN_IMITATOR = "the frozen imitator inside the residual policy"  # a replay's `source` for a residual run
REPLAY_ENV = ("residual mode: dynamic object, field on, zero residual, VOC gains and force range exactly 0, "
              "deterministic; the imitator reads its stage-1 view (the object at its reference state)")
REPLAY_VIEW = {"imitator_view": True}  # the replay's imitator reads what it was trained on (env.observations)
REFERENCE_REPLAY_ENV = ("the run's own environment (dynamic object, its action mapping) with the actions that "
                        "command the reference wrist and finger targets exactly (zero for residual control), VOC "
                        "gains and force range exactly 0")


def row_keys(stage) -> tuple:
    """The object-tracking metrics of a stage's rows (a ``rl.stages.Stage``): ``CHORD_KEYS`` (CWS Mean in
    place of Contact Mean) for the CHORD rows (reward set "chord"), else ``KEYS``."""
    return CHORD_KEYS if stage.rewards == "chord" else KEYS


def eval_env(scene, clip, ref, episodes: int, device, mode: str, preset, seed: int = 0,
             latent_in_obs: bool | None = None, env: dict | None = None, rewards: str = "fold",
             field: bool | None = None):
    """The zero-assistance evaluation environment of a run (`mode`: a FoldEnv mode, the stage's; `rewards`:
    its reward set, which decides the per-step terms in ``info``, e.g. the CHORD rows' ``cws_reward``):
    start at frame 0, no early termination or auto-reset, the VOC disabled (gains and force range
    exactly 0), the field on (`field` None: except in imitator mode), the run preset's field, env
    settings and latent width (`preset`: a ``rl.preset.Preset`` or a config.yaml's preset mapping),
    then the stage's own env settings (`env`, ``Stage.env``)."""
    from fold_warp.env import FoldEnv
    from fold_warp.rl.preset import Preset
    from fold_warp.sim.voc import VOCCurriculum

    preset = Preset.coerce(preset)
    field = mode != "imitator" if field is None else field
    cfg = preset.env_config(env, mode=mode, rewards=rewards, random_start=False, early_termination=False, field=field,
                            terminate_on_overflow=False, auto_reset=False, latent_in_obs=latent_in_obs, seed=seed)
    env = FoldEnv(scene, clip, ref, episodes, device, cfg, VOCCurriculum(clip.demo.T, enabled=False))
    if float(env.kp_gain.abs().max()) or float(env.kv_gain.abs().max()) or float(env.force_range.abs().max()):
        raise FoldError("evaluation: the VOC is not exactly zero (gains or force range); the protocol needs "
                        "zero assistance")
    return env


def hand_errors(env) -> dict:
    """Per-world hand-tracking errors (`metrics.hand_frame_errors`) of the env's current state
    against the reference at its current step."""
    import torch

    tt = env.t.long().clamp(max=env.T - 1)
    kp, tips, wpos, wquat = env.hand_state()
    ctrl, q = env.views["ctrl"], env.views["qpos"]
    fingers = torch.cat([ctrl[:, fa] for fa in env.finger_act], 1)
    n = lambda x: x.detach().cpu().numpy()  # noqa: E731
    return hand_frame_errors(n(fingers), n(env.r_finger_ctrl[tt]), n(q[:, env.finger_act_qpos]),
                             n(env.r_qpos[tt][:, env.finger_act_qpos]), n(kp), n(env.r_kp[tt]), n(env.kp_valid),
                             n(tips), n(env.r_tips[tt]), n(wpos), n(env.r_wrist_pos[tt]), n(wquat),
                             n(env.r_wrist_quat[tt]))


def rollout(env, act, steps: int, record_field: bool = True, record_bodies: bool = True) -> dict:
    """`steps` control steps from the env's current state with actions `act(obs)` (no gradients),
    every launch on the env's device. Returns (W, steps, ...) numpy arrays: object `pos`, `quat`,
    `alpha`, the `contact` reward, CHORD's `cws` reward (where the env's rewards give one), every
    body's `xpos`/`xquat` (`record_bodies`), the field's `anchors`/`forces` (world frame)/`mask`
    (`record_field`), and the hand-tracking errors `hand_<key>`."""
    import torch
    import warp as wp

    rec = {}

    def put(k, x):
        rec.setdefault(k, []).append(x)

    with wp.ScopedDevice(env.device):
        obs = env.refresh_latent()  # the first action sees the real field and latent, not a reset's zeros
        for _ in range(steps):
            with torch.no_grad():
                a = act(obs)
            obs, _, _, info = env.step(a)
            pos, quat, _, _, al, _ = env.object_state()
            # copies: on the CPU these tensors are views of the simulator's state
            put("pos", pos.cpu().numpy().copy())
            put("quat", quat.cpu().numpy().copy())
            put("alpha", al.cpu().numpy().copy())
            put("contact", info["contact_reward"].cpu().numpy().copy())
            if "cws_reward" in info:
                put("cws", info["cws_reward"].cpu().numpy().copy())
            put("ctrl", env.views["ctrl"].cpu().numpy().copy())  # the actuator targets of this step
            for k, v in hand_errors(env).items():
                put(f"hand_{k}", v)
            if record_bodies:
                put("xpos", env.sim.torch_view("xpos").cpu().numpy().copy())
                put("xquat", env.sim.torch_view("xquat").cpu().numpy().copy())
            if record_field and env.field is not None:
                put("anchors", wp.to_torch(env.field.world_pos).cpu().numpy().copy())
                f = wp.to_torch(env.field.forces).cpu().numpy().copy()
                R = quat_to_mat(quat.cpu().numpy())
                put("forces", np.einsum("wij,wnj->wni", R, f))  # object frame -> world
                put("mask", wp.to_torch(env.field.mask).cpu().numpy().astype(bool))
    return {k: np.stack(v, 1) for k, v in rec.items()}


def score(arr: dict, clip, parts: dict, keys=KEYS) -> tuple[list, dict, dict]:
    """Per-rollout metrics (object tracking, its contact metric: `contact_mean` or, `keys` =
    ``CHORD_KEYS``, `cws_mean`; `add_auc` per part, hand tracking), their aggregate over `keys` and the
    hand tracking keys (`add_auc`: the mean over rollouts of the mean over parts, DexMachina's number),
    and the per-frame object errors, from `rollout`'s arrays (post-action frames 1..n against the
    reference at the same step)."""
    n = arr["pos"].shape[1]
    ref_idx = np.arange(1, n + 1)
    rp, rq, ra = clip.object_pos[ref_idx], clip.object_quat[ref_idx], clip.articulation[ref_idx]
    rollouts, frames = [], {"pos_err_m": [], "rot_err_deg": [], "joint_err_deg": []}
    for w in range(arr["pos"].shape[0]):
        m = trajectory_metrics(arr["pos"][w], arr["quat"][w], arr["alpha"][w], rp, rq, ra)
        if "contact_mean" in keys:
            m["contact_mean"] = float(arr["contact"][w].mean())
        if "cws_mean" in keys:
            if "cws" not in arr:
                raise FoldError("evaluation: CWS Mean needs the env's per-step cws_reward (reward set 'chord')")
            m["cws_mean"] = cws_mean(arr["cws"][w])
        m["add_auc"] = add_auc(parts, arr["pos"][w], arr["quat"][w], arr["alpha"][w], rp, rq, ra)
        m.update(hand_tracking_metrics({k: arr[f"hand_{k}"][w] for k in HAND_KEYS}))
        e = frame_errors(arr["pos"][w], arr["quat"][w], arr["alpha"][w], rp, rq, ra)
        frames["pos_err_m"].append(e["pos_m"])
        frames["rot_err_deg"].append(e["rot_deg"])
        frames["joint_err_deg"].append(e["joint_deg"])
        rollouts.append(m)
    value = lambda r, k: add_auc_mean(r[k]) if k == "add_auc" else r[k]  # noqa: E731
    agg = {k: float(np.mean([value(r, k) for r in rollouts])) for k in tuple(keys) + HAND_KEYS}
    agg["diverged"] = any(r["diverged"] for r in rollouts)
    return rollouts, agg, {k: np.stack(v) for k, v in frames.items()}


def static_object(clip, parts: dict, n: int) -> dict:
    """The object-tracking metrics (``metrics.trajectory_metrics`` and ADD-AUC, the mean over parts) of
    an object that never leaves its start pose (frame 0) over the evaluation's `n` post-action frames:
    what a policy that moves nothing scores. Where its SR is already near 1 (a clip that moves its object
    less than the 15 cm / 40 deg thresholds, as every synthetic clip but box-30-230 did before their lift
    became 18-26 cm), SR cannot tell a policy that carries the object from one that leaves it standing."""
    idx = np.arange(1, n + 1)
    rp, rq, ra = clip.object_pos[idx], clip.object_quat[idx], clip.articulation[idx]
    hold = lambda x: np.repeat(np.asarray(x)[:1], n, 0)  # noqa: E731
    p, q, a = hold(clip.object_pos), hold(clip.object_quat), hold(clip.articulation)
    m = trajectory_metrics(p, q, a, rp, rq, ra)
    return {"sr": m["sr"], "pos_cm": m["pos_cm"], "rot_deg": m["rot_deg"], "joint_deg": m["joint_deg"],
            "add_auc": add_auc_mean(add_auc(parts, p, q, a, rp, rq, ra)), "length": m["length"], "frames": n}


def sim_health(env) -> dict:
    """The simulator's NaN and overflow world counts as `sim_nan_worlds`, `sim_overflow_worlds`."""
    return {f"sim_{k}": v for k, v in env.sim.health().items() if k in ("nan_worlds", "overflow_worlds")}


def policy_obs_dim(policy) -> int:
    """The observation size a loaded policy takes (a residual policy: native + latent columns)."""
    from fold_warp.rl.policies import ResidualPolicy

    if isinstance(policy, ResidualPolicy):
        return int(policy.obs_dim)
    return int(policy.norm.mean.shape[0])


def _mismatch(what, n_pol, n_env, mode, tc, preset_name) -> str:
    return (f"{what} takes {n_pol} observations, but the {mode} evaluation environment gives {n_env} (hand "
            f"{tc.hand}, task {tc.task}, preset {preset_name}): it was probably trained for a different hand, task "
            f"or preset (or with another observation layout) than its run's config.yaml says")


def _encoder(run: Path, tc, stage: str, device, latent_dim: int):
    from fold_warp.rl.checkpoint import load_encoder

    enc = Path(tc.encoder_run) if tc.encoder_run else run.parent / "encoder"
    path = enc / "encoder.pt"
    if not path.exists():
        raise FoldError(f"{run}: the {stage} policy reads the field latent, but the field encoder {path} does not "
                        f"exist (the `encoder` stage writes it: fold-warp train encoder --hand {tc.hand} --task "
                        f"{tc.task} --root {tc.root} --run-dir {enc}; or set encoder_run)")
    model = load_encoder(path, device)
    if model.latent_dim != latent_dim:
        raise FoldError(f"{run}: its preset's latent_dim is {latent_dim}, but the field encoder {path} gives "
                        f"{model.latent_dim}-d latents (another encoder run than the one it was trained with?)")
    return model


def _replay_imitator(run: Path, st, policy, ppath, device):
    """(imitator ActorCritic, its file, where it came from) or (None, None, why there is none)."""
    from fold_warp.rl.checkpoint import load_policy
    from fold_warp.rl.policies import ResidualPolicy

    if isinstance(policy, ResidualPolicy):
        return policy.imitator, ppath, FROZEN_IMITATOR
    if st.mode == "imitator":
        return policy, ppath, "this run's policy"
    sib = run.parent / "imitator" / "checkpoints" / "policy.pt"
    if not sib.exists():
        return None, None, (f"no imitator run beside this {st.name} run ({sib} does not exist); train one there "
                            f"(fold-warp train imitator --run-dir {sib.parent.parent} ...) for the replay row")
    return load_policy(sib, device), sib, "the sibling imitator run"


def replay_actions(imitator, native_dim: int):
    """The replay's actions: the imitator's deterministic mean on its view of the native observation
    (the last `native_dim` columns of the replay environment's, ``REPLAY_VIEW``), clipped as the
    residual composition clips it (= a residual policy whose residual output is zero)."""
    import torch

    from fold_warp.env.observations import imitator_columns

    def act(obs):
        return torch.clamp(imitator.mean_action(imitator_columns(obs, native_dim, True)), -1.0, 1.0)

    return act


def evaluate(run_dir, episodes: int = 1, device: str | None = None, record_field: bool = True,
             steps: int | None = None, replay: bool = True) -> dict:
    """Evaluate a run (and its replay row, `replay=True`) at zero assistance; writes eval.json and
    eval_frames.npz. `steps`: control steps (None: the whole clip, the paper's protocol; fewer only
    for quick checks)."""
    import warp as wp

    from fold_warp.field.encoder import field_latent_fn
    from fold_warp.rl.checkpoint import load_run_policy
    from fold_warp.rl.preset import Preset
    from fold_warp.rl.setup import TrainConfig, read_run_config, setup_run
    from fold_warp.rl.stages import get_stage
    from fold_warp.sim.batch import resolve_device

    run = Path(run_dir)
    cfg = read_run_config(run)
    stage = cfg["stage"]
    st = get_stage(stage)
    if st.trainer != "ppo":
        raise FoldError(f"{run}: an {stage} run has no policy to evaluate (evaluate the runs that read it)")
    preset = Preset.from_record(cfg.get("preset") or {})
    tc = TrainConfig(**{k: v for k, v in cfg["train"].items()})
    if device is not None:
        tc.device = device
    dev = resolve_device(tc.device)
    scene, clip, ref = setup_run(tc, stage, preset)
    mode, latent, keys = st.mode, st.latent_source(preset), row_keys(st)
    T = clip.n_steps
    n = T - 1 if steps is None else max(1, min(int(steps), T - 1))
    parts = sample_part_points(scene.obj, 300, 0)
    with wp.ScopedDevice(dev):  # every Warp / MuJoCo-Warp launch on the device that owns the arrays
        env = eval_env(scene, clip, ref, episodes, dev, mode, preset, tc.seed, latent != "none", st.env, st.rewards)
        policy, ppath = load_run_policy(run, env.tdev)
        n_env, n_pol = env.obs_dim, policy_obs_dim(policy)
        if n_pol != n_env:
            raise FoldError(f"{ppath}: " + _mismatch("the policy", n_pol, n_env, mode, tc, tc.preset))
        if latent == "encoder":
            env.latent_fn = field_latent_fn(_encoder(run, tc, stage, env.tdev, preset.latent_dim), preset.encoder_bf16)
        arr = rollout(env, lambda o: policy.act(o, deterministic=True), n, record_field)
        health = sim_health(env)
        rollouts, agg, frames = score(arr, clip, parts, keys)
        rep, rep_frames = None, {}
        if replay:
            rep, rep_frames = _replay(run, st, policy, ppath, tc, scene, clip, ref, episodes, dev, preset, n, parts)
    agg.update(health)
    out = {"run": str(run), "method": stage, "hand": scene.hand_name, "task": clip.task.name, "policy": str(ppath),
           "episodes": episodes, "voc": "off (gains and force range exactly 0)", "deterministic": True,
           "metrics": list(keys), "rollouts": rollouts, "aggregate": agg, "frames": n, "rate_hz": clip.rate_hz,
           "motion_speed": clip.task.motion_speed,
           "static_object": {"what": "the object held at its start pose (frame 0): the scores of moving nothing",
                             **static_object(clip, parts, n)}}
    if st.mode == "imitator":
        out["object"] = ("prescribed: the object follows the reference, so the object metrics are zero by "
                         "construction; this row's result is the hand tracking (" + ", ".join(HAND_KEYS) + ")")
    if rep is not None:
        out["replay"] = rep
    (run / "eval.json").write_text(json.dumps(out, indent=2))
    ref_idx = np.arange(1, n + 1)
    np.savez_compressed(run / "eval_frames.npz", **frames, **{f"replay_{k}": v for k, v in rep_frames.items()},
                        ref_pos=clip.object_pos[ref_idx], ref_quat=clip.object_quat[ref_idx],
                        ref_alpha=clip.articulation[ref_idx], rate_hz=clip.rate_hz, **arr)
    return out


def _replay(run, st, policy, ppath, tc, scene, clip, ref, episodes, dev, preset, n, parts):
    """The replay row (``Stage.replay``): (eval.json's `replay` dict, its per-frame errors)."""
    if st.replay == "reference":
        return _reference_replay(st, tc, scene, clip, ref, episodes, dev, preset, n, parts)
    imitator, ipath, source = _replay_imitator(run, st, policy, ppath, dev)
    if imitator is None:
        return {"method": "replay", "available": False, "reason": source}, {}
    env = eval_env(scene, clip, ref, episodes, dev, "residual", preset, tc.seed, env=REPLAY_VIEW)
    from fold_warp.env.observations import native_dim

    native = native_dim(env.obs_dim, preset.latent_dim, True)  # REPLAY_VIEW
    n_imi = int(imitator.norm.mean.shape[0])
    if n_imi != native:
        why = _mismatch(f"the imitator {ipath}", n_imi, native, "residual (native part)", tc, tc.preset)
        if source == "the sibling imitator run":  # not this run's own policy: say so, do not fail
            return {"method": "replay", "available": False, "imitator": str(ipath), "reason": why}, {}
        raise FoldError(why)
    arr = rollout(env, replay_actions(imitator, native), n, record_field=False, record_bodies=False)
    rollouts, agg, frames = score(arr, clip, parts)
    agg.update(sim_health(env))
    return {"method": "replay", "available": True, "imitator": str(ipath), "source": source, "env": REPLAY_ENV,
            "rollouts": rollouts, "aggregate": agg}, frames


def _reference_replay(st, tc, scene, clip, ref, episodes, dev, preset, n, parts):
    """The replay of a stage without an imitator (the CHORD rows): the actions that command the
    reference exactly (``FoldEnv.reference_action``; zero for residual control) in the stage's own
    environment at zero assistance, scored like the run (`row_keys`)."""
    env = eval_env(scene, clip, ref, episodes, dev, st.mode, preset, tc.seed, False, st.env, st.rewards, field=False)
    arr = rollout(env, lambda obs: env.reference_action(), n, record_field=False, record_bodies=False)
    rollouts, agg, frames = score(arr, clip, parts, row_keys(st))
    agg.update(sim_health(env))
    zero = env.config.finger_action == "residual"
    return {"method": "replay (zero action)" if zero else "replay (reference actions)", "available": True,
            "source": "the zero action on the reference targets" if zero else "the reference actions",
            "env": REFERENCE_REPLAY_ENV, "rollouts": rollouts, "aggregate": agg}, frames
