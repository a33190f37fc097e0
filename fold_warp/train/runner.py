"""Training stages as a Python API: ``train(stage, config)`` returns the run's summary.

The stages are the rows of ``rl.stages.STAGES`` (``imitator``: stage 1 PPO, object prescribed;
``encoder``: offline field dataset + field encoder; ``residual``: stage 2, the frozen imitator + a
residual policy on the field latent, VOC curriculum; ``baseline``: DexMachina, one full policy, VOC
curriculum, DexMachina rewards; the ablations ``residual-novoc`` / ``residual-nofield``). Their
settings are the typed preset (``rl.preset.Preset``), the run folder (``config.yaml``,
``checkpoints/``, ``scalars.jsonl``, ``summary.json``, the resume checks) is ``rl.run_folder``'s, an
epoch's rollout, record and scalars are ``train.epoch``'s; this module builds a stage's environment and
policy and runs the loop.
``resume=True`` continues a run exactly (policy, optimiser, normaliser, curriculum, environment and
RNG states), so long runs can be done in 10-minute chunks.
"""

from __future__ import annotations

import logging
import random
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from fold_warp.env.observations import native_dim
from fold_warp.errors import TrainError
from fold_warp.rl import checkpoint as C
from fold_warp.rl import distributed as D
from fold_warp.rl import run_folder as RF
from fold_warp.rl.logger import Logger
from fold_warp.rl.modules import ActorCritic
from fold_warp.rl.policy_graph import PolicyStepGraph
from fold_warp.rl.ppo import PPO
from fold_warp.rl.preset import Preset
from fold_warp.rl.setup import TrainConfig, setup_run
from fold_warp.rl.stages import STAGES, Stage, get_stage
from fold_warp.rl.storage import Rollout
from fold_warp.train.epoch import EpochRecord, ZeroAssistanceProbe, collect, epoch_scalars, update_norm, window_mean

log = logging.getLogger(__name__)


def _make_env(st: Stage, scene, clip, ref, preset: Preset, config):
    """The stage's training environment: this process's share of the preset's worlds."""
    from fold_warp.env import FoldEnv
    from fold_warp.sim.voc import VOCCurriculum

    n, K, r = preset.ppo.num_envs, D.world_size(), D.rank()
    if n % K:
        raise TrainError(f"num_envs {n} must divide among {K} processes")
    local = n // K
    env_cfg = preset.env_config(st.env, mode=st.mode, rewards=st.rewards, random_start=True, field=st.field,
                                seed=config.seed, latent_in_obs=st.latent_source(preset) != "none",
                                world_offset=r * local)
    voc = VOCCurriculum(clip.demo.T, replace(preset.voc), enabled=st.voc, episode_steps=clip.n_steps)
    if preset.forced_zero_epoch is not None:
        voc.forced_zero = preset.forced_zero_epoch
    return FoldEnv(scene, clip, ref, local, config.device, env_cfg, voc)


def _attach_encoder(env, config, run, stage: str, dev, latent_dim: int, bf16: bool = False) -> None:
    """The frozen field encoder of `<run>/../encoder` (or `encoder_run`) as the env's latent; a missing
    one is an error (a silent zero latent would train a residual without its field input)."""
    from fold_warp.field.encoder import field_latent_fn

    enc = Path(config.encoder_run) if config.encoder_run else run.parent / "encoder"
    path = enc / "encoder.pt"
    if not path.exists():
        raise TrainError(f"{stage}: field encoder not found: {path} (the `encoder` stage writes it: "
                         f"fold-warp train encoder --run-dir {enc} ...; or pass encoder_run)")
    model = C.load_encoder(path, dev)
    if model.latent_dim != latent_dim:
        raise TrainError(f"{stage}: the field encoder {path} gives {model.latent_dim}-d latents, the preset's "
                         f"latent_dim is {latent_dim}: train the encoder with this preset (or latent_dim="
                         f"{model.latent_dim})")
    env.latent_fn = field_latent_fn(model, bf16)


def _build_policy(st: Stage, env, obs_dim: int, act_dim: int, ppo_cfg, preset: Preset, config, run, dev):
    """The stage's policy (a residual one wraps the stage-1 imitator's run), and the encoder latent
    attached to the env where the stage reads one."""
    from fold_warp.rl.policies import ResidualPolicy

    latent = st.latent_source(preset)
    if st.policy == "residual":
        imit = Path(config.imitator_run) if config.imitator_run else run.parent / "imitator"
        imitator = C.load_policy(imit / "checkpoints" / "policy.pt", dev)
        view = bool(env.config.imitator_view)
        native = native_dim(obs_dim, preset.latent_dim, view)
        if imitator.norm.mean.shape[0] != native:
            raise TrainError(f"imitator {imit} expects {imitator.norm.mean.shape[0]} observations, this "
                             f"environment gives {native}: different hand or task?")
        policy = ResidualPolicy(imitator, obs_dim, act_dim, latent_dim=preset.latent_dim, scale=preset.residual_scale,
                                hidden=ppo_cfg.hidden, init_log_std=preset.residual_init_log_std,
                                use_latent=latent == "encoder", imitator_view=view).to(dev)
    else:
        policy = ActorCritic(obs_dim, act_dim, ppo_cfg.hidden, ppo_cfg.init_log_std).to(dev)
    if latent == "encoder":
        _attach_encoder(env, config, run, st.name, dev, preset.latent_dim, preset.encoder_bf16)
    return policy


def _budget(st: Stage, preset: Preset, clip, config) -> int:
    from fold_warp.sim.voc import max_epochs

    if config.epochs is not None:
        return int(config.epochs)
    e = preset.epochs_for(st)
    return int(e) if e is not None else max_epochs(clip.demo.T)


def _check_device(device) -> str:
    """The device type ('cpu' or 'cuda') of `--device`, checked before any work (a missing GPU is
    an error at once, not after retargeting)."""
    import re

    if device is None:
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cpu":
        return "cpu"
    m = re.fullmatch(r"cuda(?::(\d+))?", str(device))
    if not m:
        raise TrainError(f"--device {device!r}: expected cpu, cuda or cuda:N")
    if not torch.cuda.is_available():
        raise TrainError(f"--device {device}: this machine has no usable CUDA device (torch sees none); "
                         f"use --device cpu")
    n, i = torch.cuda.device_count(), int(m.group(1) or 0)
    if i >= n:
        raise TrainError(f"--device {device}: this machine has {n} CUDA device(s) (cuda:0 .. cuda:{n - 1})")
    return "cuda"


def _saved_preset(p: dict) -> dict:
    """A config.yaml preset written before the preset was typed, as the typed record."""
    return Preset.from_record(p).to_dict()


def train(stage: str, config: TrainConfig, resume: bool = False, progress: bool = True,
          from_last_good: bool = False, override_config: bool = False) -> dict:
    """Run (or continue) one training stage; returns its summary (also written to summary.json).

    A fresh start needs a folder without a run in it (a failed start removes what it wrote). A
    resume needs a checkpoint, and compares the saved config.yaml with this call's settings before
    it writes anything: a difference is an error naming the keys, unless `override_config` and only
    the epoch budget changed (``run_folder.RESUME_SAFE_KEYS``). The resumed run's record (scalars,
    selection state, best.pt, summary) is the one an uninterrupted run would have. A resume of a
    finished run with unchanged settings returns its summary and trains nothing. An unreadable
    latest.pt is an error unless `from_last_good` (then the newest readable epoch_*.pt). One
    process writes a run folder at a time (``run_folder.RunLock``).
    """
    st = get_stage(stage)
    device_type = _check_device(config.device)
    if config.distributed:
        config.device = D.init(config.device)
    run = Path(config.run_dir)
    main = D.is_main()
    created = not run.exists()
    lock, err, ck, changes, finished = None, None, None, {}, None
    try:  # checks only: nothing is written before every rank passed them
        preset = Preset.load(config.preset, config.overrides)
        cfg_dump = RF.config_dump(stage, asdict(config), preset.to_dict(), device_type)
        if main:
            lock = RF.RunLock(run).acquire()
        if resume:
            ck, changes, finished = RF.check_resume(
                run, stage, cfg_dump, checkpoints=st.trainer == "ppo", from_last_good=from_last_good,
                override=override_config, train_defaults=asdict(TrainConfig()), preset_upgrade=_saved_preset)
        elif RF.holds_run(run):
            raise TrainError(f"{run} already holds a run ({', '.join(RF.holds_run(run))}); pass --resume to continue "
                             f"it or choose another --run-dir")
    except Exception as e:  # noqa: BLE001 - every rank must hear of it (D.agree)
        err = e
    except BaseException:
        if lock is not None:
            lock.release(remove=lock.created)
            if created:
                RF.remove_empty_dir(run)
        raise
    err = D.agree(err, config.device)
    if err is not None:
        if lock is not None:
            lock.release(remove=lock.created)
            if created:
                RF.remove_empty_dir(run)
        raise err
    cleaned = False
    try:
        if main and finished is not None:
            log.info(f"{stage}: {run} finished ({finished.get('epochs')} epochs): nothing to do")
        elif main and ck is not None:
            log.info(f"{stage}: resuming {run} from {Path(ck['_path']).name} (epoch {ck['epoch']})")
            RF.prepare_resume(run, ck, changes, cfg_dump)
        elif main:
            if st.trainer == "ppo":
                (run / "checkpoints").mkdir(parents=True, exist_ok=True)
            RF.write_config(run, cfg_dump)
        D.barrier()  # rank 0 has prepared the folder
        if finished is not None:
            return finished
        torch.manual_seed(config.seed)
        np.random.seed(config.seed)
        random.seed(config.seed)
        if st.trainer == "encoder":
            return _train_encoder(config, preset, run, progress)
        return _train_ppo(st, config, preset, run, resume, progress, ck=ck)
    except BaseException:
        if main and not resume:
            cleaned = RF.clean_failed_start(run)
        raise
    finally:
        if lock is not None:
            lock.release(remove=cleaned)
            if cleaned and created:
                RF.remove_empty_dir(run)


def _train_encoder(config, preset: Preset, run, progress):
    from fold_warp.field.dataset import build_field_dataset, save_dataset
    from fold_warp.field.encoder import train_encoder

    t0 = time.time()
    scene, clip, ref = setup_run(config, "encoder", preset)
    e = preset.encoder
    # the contact map of the online field (one threshold, the preset's `field` section, for both)
    ds = build_field_dataset(scene, clip, ref, e.samples_per_step, threshold=preset.field.contact_threshold,
                             seed=config.seed)
    save_dataset(ds, run / "field_dataset.npz")
    dev = "cuda" if (config.device or "").startswith("cuda") else "cpu"
    epochs = _budget(STAGES["encoder"], preset, clip, config)
    model, hist = train_encoder(ds, epochs, e.batch, e.lr, e.beta_w, e.beta_d, dev, config.seed, preset.latent_dim,
                                progress)
    C.save_encoder(model, run / "encoder.pt")
    log = Logger(run)
    for i, h in enumerate(hist):
        log.log(i, {"encoder/loss": h})
    log.close()
    summary = {"stage": "encoder", "epochs": epochs, "samples": int(len(ds["gen"])), "final_loss": hist[-1],
               "first_loss": hist[0], "wall_s": time.time() - t0, "encoder": str(run / "encoder.pt")}
    return C.write_json(run / "summary.json", summary)  # strict JSON (a diverged loss is null)


def _train_ppo(st: Stage, config, preset: Preset, run, resume, progress, ck=None):
    t_start = time.time()
    ppo_cfg = replace(preset.ppo)
    scene, clip, ref = setup_run(config, st.name, preset)
    env = _make_env(st, scene, clip, ref, preset, config)
    dev = env.tdev
    if dev.type == "cuda" and preset.tf32:  # TF32 matmuls for the policy, critic and encoder
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    obs = env.observations()
    obs_dim, act_dim = obs.shape[1], env.action_dim
    policy = _build_policy(st, env, obs_dim, act_dim, ppo_cfg, preset, config, run, dev)
    if env.latent_fn is not None:  # the first observation carries the real latent, not zeros
        obs = env.refresh_latent()
    if D.enabled():  # each rank holds its share of the global minibatch
        ppo_cfg.minibatch = max(ppo_cfg.minibatch // D.world_size(), 1)
    algo = PPO(policy, ppo_cfg)
    gen = torch.Generator(device=dev).manual_seed(config.seed + 1)
    bc_steps = preset.bc_warmstart_steps if st.name in preset.bc_warmstart_stages else 0
    if not resume and st.policy == "actor_critic" and bc_steps > 0:
        obs = _bc_warmstart(env, policy, bc_steps, ppo_cfg)
    epoch0 = 0
    # checkpoint selection (paper App. "Zero-Assistance Evaluation"): the best mean episode return over
    # the last `window` episodes that ran entirely without VOC assistance, after the VOC reached zero
    sel = {"best": {"reward": None, "epoch": None}, "e_zero": None, "returns": [], "window": preset.selection_window}
    voc_stage = env.voc.enabled_at_start
    frozen_kl = None  # the critic warm-up's largest KL (check_frozen_actor_kl), carried across resumes
    if ck is not None:  # checked and loaded (on the CPU) by train() before anything was written
        if ck["obs_dim"] != obs_dim or ck["act_dim"] != act_dim:
            raise TrainError(f"{ck['_path']}: checkpoint of {ck['obs_dim']} observations and {ck['act_dim']} actions, "
                             f"this {st.name} environment has {obs_dim} and {act_dim}")
        policy.load_state_dict(ck["policy"])  # load_state_dict / set_state copy to the device
        algo.opt.load_state_dict(ck["optimizer"])
        env.load_state_dict(ck["env"])  # this rank's worlds (train() put env_rank<r>.pt there)
        if ck["env"].get("portable"):
            logging.getLogger(__name__).info(f"{st.name}: {ck['_path']} is portable (fold-warp pack): every world "
                                             f"restarts at a fresh start frame; the policy, optimiser, curriculum and "
                                             f"selection continue from epoch {ck['epoch']}")
        gen.set_state(ck["gen"])
        C.set_rng_state(ck["rng"])
        epoch0, sel = ck["epoch"], ck["selection"]
        frozen_kl = ck.get("frozen_actor_kl_max")  # absent from checkpoints written before it existed
        obs = env.observations()
    saved_epoch, event = epoch0, None

    def save_checkpoint(epoch_done, event):
        """Everything the run needs to continue exactly, its selection state included."""
        return C.save_training_state(run, {
            "stage": st.name, "epoch": epoch_done, "obs_dim": obs_dim, "act_dim": act_dim,
            "policy": policy.state_dict(), "optimizer": algo.opt.state_dict(), "env": env.state_dict(),
            "gen": gen.get_state(), "rng": C.rng_state(), "selection": sel, "event": event,
            "frozen_actor_kl_max": frozen_kl})

    off = D.rank() * env.nworld
    budget = _budget(st, preset, clip, config)
    log = Logger(run, purge_step=epoch0 if ck is not None else None)
    buf = Rollout(ppo_cfg.horizon, env.nworld, obs_dim, act_dim, dev)
    rollout_policy = PolicyStepGraph(policy, ppo_cfg.policy_graph)
    probe = ZeroAssistanceProbe(st, env, preset, preset.eval_every) if preset.eval_every > 0 and D.is_main() else None
    it = range(epoch0, budget)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(it, desc=f"{st.name} {scene.hand_name} {clip.task.name}", unit="epoch", initial=epoch0,
                   total=budget)
        it = bar
    mean_r, done_epoch = window_mean(sel), epoch0
    for epoch in it:
        t0 = time.perf_counter()
        buf.k = 0
        rec = EpochRecord()
        obs = collect(env, policy, buf, rec, gen, obs, ppo_cfg, off, rollout_policy)
        with torch.no_grad():
            last_v = policy.value(obs)
        buf.compute_gae(last_v, ppo_cfg.gamma, ppo_cfg.gae_lambda)
        frozen = epoch < ppo_cfg.critic_warmup_epochs
        stats = algo.update(buf, gen, critic_only=frozen)
        if frozen:
            frozen_kl = check_frozen_actor_kl(stats["approx_kl"], frozen_kl, epoch, run)
        update_norm(policy, buf)
        eps = rec.finished()  # one host transfer per epoch
        if len(eps["length"]):
            env.voc.add_episodes(**{k: eps[k] / eps["length"] for k in EpochRecord.TERMS}, length=eps["end"],
                                 steps=eps["length"])
        event = env.voc.update(epoch) if voc_stage else None
        if event is not None:  # running episodes follow the new bounds at once (zero: zero for all)
            env.apply_voc_gains()
        if env.voc.zero and sel["e_zero"] is None:
            sel["e_zero"] = epoch
        sel["returns"] = (sel["returns"] + eps["return"][~eps["assisted"]].tolist())[-sel["window"]:]
        mean_r = window_mean(sel)
        sps = env.nworld * ppo_cfg.horizon / (time.perf_counter() - t0)
        scalars = epoch_scalars(env, rec, eps, stats, sps, mean_r)
        if probe is not None and (epoch == epoch0 or (epoch + 1) % probe.every == 0):
            scalars.update(probe(policy))
        if D.is_main():
            log.log(epoch, scalars)
        if bar is not None:
            bar.set_postfix(sps=f"{sps:,.0f}", ret=f"{mean_r:.2f}" if sel["returns"] else "-",  # none finished yet
                            voc_kp=f"{env.voc.kp_hi:.2f}")
        done_epoch = epoch + 1
        best = sel["best"]
        full = len(sel["returns"]) >= sel["window"]
        if sel["e_zero"] is not None and full and (best["reward"] is None or mean_r > best["reward"]):
            sel["best"] = {"reward": mean_r, "epoch": done_epoch}
            if D.is_main():
                C.save_policy(policy, run / "checkpoints" / "best.pt", st.name, obs_dim, act_dim, ppo_cfg.hidden)
        if done_epoch % preset.checkpoint_every == 0 or done_epoch == budget:
            saved_epoch = save_checkpoint(done_epoch, event)
        # the paper's stop: e0 + 1500 epochs after the VOC reached zero (only for stages that had a VOC;
        # the no-VOC ablation and the imitator get their whole budget)
        if voc_stage and sel["e_zero"] is not None and done_epoch >= sel["e_zero"] + preset.after_zero_epochs:
            break
    if done_epoch != saved_epoch:  # stopped between checkpoints (the after-zero stop): keep the final state
        saved_epoch = save_checkpoint(done_epoch, event)
    if D.is_main():
        C.save_policy(policy, run / "checkpoints" / "policy.pt", st.name, obs_dim, act_dim, ppo_cfg.hidden)
    log.close()
    summary = {"stage": st.name, "hand": scene.hand_name, "task": clip.task.name, "epochs": done_epoch,
               "env_steps": int(env.nworld * D.world_size() * ppo_cfg.horizon * done_epoch),
               "wall_s": time.time() - t_start, "final_mean_reward": mean_r,
               "selected_checkpoint": str(run / "checkpoints" / ("best.pt" if sel["best"]["epoch"] else "policy.pt")),
               "best": sel["best"], "voc_zero_epoch": sel["e_zero"], "voc_history": env.voc.history,
               "bc_warmstart_steps": bc_steps,  # the run's setting (a resume does not repeat the warm start)
               "step_mode": env.step_mode,  # captured as a CUDA graph, or eager and why
               "policy_step_mode": rollout_policy.status(),  # the rollout's policy step (ppo.policy_graph)
               "frozen_actor_kl_max": frozen_kl}  # the critic warm-up's KL: ~0 unless the rollout is inconsistent
    summary["processes"] = D.world_size()
    summary = C.json_safe(summary)  # strict JSON: a NaN mean (no finished episode) is null
    if D.is_main():
        C.write_json(run / "summary.json", summary)
    D.barrier()
    return summary


FROZEN_ACTOR_KL = 1e-3


def check_frozen_actor_kl(kl: float, worst, epoch: int, run) -> float:
    """The critic warm-up's invariant: with the actor frozen, the update recomputes exactly the
    log-probabilities the rollout stored, so its KL is ~0 (float noise: < 1e-6). A larger one means the
    stored observations or actions are not those the policy acted on: the captured step once handed out
    its static output buffers, so each stored observation was the next step's (KL 11.6 on the H100 of
    2026-12-23, found only by reading the curves). Warns on the first such epoch; returns the largest
    KL so far (the summary's `frozen_actor_kl_max`)."""
    kl = float(kl)
    if kl > FROZEN_ACTOR_KL and (worst is None or worst <= FROZEN_ACTOR_KL):
        log.warning("%s: epoch %d: the actor is frozen (critic warm-up) but the update's KL is %.3g (> %.0e): the "
                    "rollout's stored observations or actions are not the ones the policy acted on", run, epoch, kl,
                    FROZEN_ACTOR_KL)
    return kl if worst is None else max(worst, kl)


def _bc_warmstart(env, policy, steps: int, ppo_cfg):
    """Regress the actor's mean onto the reference actions (``FoldEnv.reference_action``) on states
    visited by following them: PPO then starts from a policy that already tracks the reference."""
    obs_l, act_l = [], []
    obs = env.observations()
    for _ in range(ppo_cfg.horizon * 2):
        a = env.reference_action()
        policy.update_norm(obs)
        obs_l.append(obs)
        act_l.append(a)
        obs, _, _, _ = env.step(a)
    X, Y = torch.cat(obs_l), torch.cat(act_l)
    opt = torch.optim.Adam(policy.actor.parameters(), lr=1e-3)
    for _ in range(steps):
        i = torch.randint(0, len(X), (min(1024, len(X)),), device=X.device)
        loss = ((policy.mean_action(X[i]) - Y[i]) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        D.average_gradients(policy.actor.parameters())
        opt.step()
    env.reset()
    return env.observations()
