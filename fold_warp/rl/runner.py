"""Training stages as a Python API: ``train(stage, config)`` returns the run's summary.

Stages: ``imitator`` (stage 1 PPO, object prescribed), ``encoder`` (offline field dataset + field
encoder), ``residual`` (stage 2: frozen imitator + residual policy on the field latent, VOC
curriculum), ``baseline`` (DexMachina: one full policy, VOC curriculum, DexMachina rewards), and the
ablations ``residual-novoc`` / ``residual-nofield``. A run folder holds ``config.yaml``,
``checkpoints/`` (atomic writes; ``latest.pt`` + every K epochs), ``scalars.jsonl`` (TensorBoard
events too when `tensorboard` is installed) and ``summary.json``. ``resume=True`` continues a run
exactly (policy, optimiser, normaliser, curriculum, environment and RNG states), so long runs can
be done in 10-minute chunks.
"""

from __future__ import annotations

import json
import os
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from fold_warp.errors import FoldError
from fold_warp.paths import configs_dir
from fold_warp.rl import distributed as D
from fold_warp.rl.ppo import PPO, ActorCritic, PPOConfig, Rollout

STAGES = ("imitator", "encoder", "residual", "baseline", "residual-novoc", "residual-nofield")


class TrainError(FoldError):
    """A training run cannot start or continue (missing inputs, incompatible checkpoint)."""


@dataclass
class TrainConfig:
    hand: str = "allegro"
    task: str = "box-30-230-s01-use_01"
    root: str = ""
    run_dir: str = "runs/fold"
    preset: str = "quickstart"
    device: str | None = None
    seed: int = 0
    epochs: int | None = None  # None: the preset's budget for the stage
    imitator_run: str | None = None  # residual: the stage-1 run folder (default: <run_dir>/../imitator)
    encoder_run: str | None = None  # residual: the encoder run folder (default: <run_dir>/../encoder)
    overrides: dict = field(default_factory=dict)
    format: str = ""  # demo format ('arctic', 'dexmachina'); empty: the task YAML's, else detected from root
    distributed: bool = False  # torchrun: one process per GPU (gloo on CPU), see fold_warp.rl.distributed


def load_preset(name: str) -> dict:
    import yaml

    p = Path(name) if str(name).endswith((".yaml", ".yml")) else configs_dir() / "train" / f"{name}.yaml"
    if not p.exists():
        raise TrainError(f"training preset not found: {p} (presets: "
                         f"{', '.join(x.stem for x in (configs_dir() / 'train').glob('*.yaml'))})")
    return yaml.safe_load(p.read_text())


def _apply_overrides(cfg: dict, overrides: dict) -> dict:
    """`a.b=value` strings or a dict -> nested keys (YAML-parsed values)."""
    import yaml

    for k, v in overrides.items():
        node = cfg
        keys = k.split(".")
        for kk in keys[:-1]:
            node = node.setdefault(kk, {})
        node[keys[-1]] = yaml.safe_load(v) if isinstance(v, str) else v
    return cfg


def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _rng_state():
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None}


def _set_rng_state(s):
    torch.set_rng_state(s["torch"])
    np.random.set_state(s["numpy"])
    random.setstate(s["python"])
    if s.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(s["cuda"])


class Logger:
    def __init__(self, run_dir: Path):
        self.path = run_dir / "scalars.jsonl"
        self.tb = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(run_dir / "tb"))
        except Exception:  # noqa: BLE001 - TensorBoard is optional
            self.tb = None

    def close(self) -> None:
        if self.tb is not None:
            self.tb.flush()
            self.tb.close()

    def log(self, epoch: int, scalars: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps({"epoch": epoch, **{k: float(v) for k, v in scalars.items()}}) + "\n")
        if self.tb is not None:
            for k, v in scalars.items():
                self.tb.add_scalar(k, float(v), epoch)


def _setup(config: TrainConfig, stage: str):
    from fold_warp.data.clips import load_task
    from fold_warp.retarget import cached_retarget
    from fold_warp.sim.scene import load_task_scene

    task = load_task(config.task)
    if not (config.root or task.root):
        raise TrainError("training needs --root: a demo root (ARCTIC layout or DexMachina folder; `fold-warp demo "
                         "synth` makes one), or a task YAML naming one (root:)")
    clip, scene = load_task_scene(task, config.root or None, config.format or None, config.hand)
    cache = Path(config.run_dir).parent / "cache"
    ref = cached_retarget(scene, clip, cache)
    return scene, clip, ref


def _make_env(stage, scene, clip, ref, ppo_cfg, preset, config):
    from fold_warp.sim.env import EnvConfig, FoldEnv
    from fold_warp.sim.voc import VOCCurriculum

    K, r = D.world_size(), D.rank()
    if ppo_cfg.num_envs % K:
        raise TrainError(f"num_envs {ppo_cfg.num_envs} must divide among {K} processes")
    local = ppo_cfg.num_envs // K

    mode = {"imitator": "imitator", "baseline": "baseline"}.get(stage, "residual")
    chord = bool(preset.get("append_field_latent", False)) and stage == "baseline"
    env_cfg = EnvConfig(mode=mode, rewards="dexmachina" if stage == "baseline" else "fold", random_start=True,
                        field=stage in ("residual", "residual-novoc", "residual-nofield", "baseline"),
                        seed=config.seed, latent_in_obs=True if chord else None, world_offset=r * local,
                        global_nworld=ppo_cfg.num_envs)
    voc = VOCCurriculum(clip.demo.T, enabled=stage in ("residual", "residual-nofield", "baseline"))
    if "forced_zero_epoch" in preset:
        voc.forced_zero = int(preset["forced_zero_epoch"])
    return FoldEnv(scene, clip, ref, local, config.device, env_cfg, voc)


def _budget(stage, preset, clip, config):
    from fold_warp.sim.voc import max_epochs

    if config.epochs is not None:
        return int(config.epochs)
    key = "residual" if stage.startswith("residual") else stage
    e = preset.get("epochs", {}).get(key)
    return int(e) if e is not None else max_epochs(clip.demo.T)


def train(stage: str, config: TrainConfig, resume: bool = False, progress: bool = True) -> dict:
    """Run (or continue) one training stage; returns its summary (also written to summary.json)."""
    import yaml

    if stage not in STAGES:
        raise TrainError(f"stage {stage!r}: expected one of {STAGES}")
    if config.distributed:
        config.device = D.init(config.device)
    run = Path(config.run_dir)
    ckdir = run / "checkpoints"
    latest = ckdir / "latest.pt"
    if resume and not latest.exists():
        raise TrainError(f"--resume: no checkpoint at {latest}")
    if not resume and latest.exists():
        raise TrainError(f"{run} already holds a run; pass --resume to continue it or choose another --run-dir")
    D.barrier()  # every rank has checked for an existing run before rank 0 writes one
    ckdir.mkdir(parents=True, exist_ok=True)
    preset = _apply_overrides(load_preset(config.preset), config.overrides)
    cfg_dump = {"stage": stage, "train": asdict(config), "preset": preset}
    if D.is_main():
        (run / "config.yaml").write_text(yaml.safe_dump(cfg_dump, sort_keys=False))
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)
    random.seed(config.seed)
    if stage == "encoder":
        return _train_encoder(config, preset, run, progress)
    return _train_ppo(stage, config, preset, run, resume, progress)


def _train_encoder(config, preset, run, progress):
    from fold_warp.field.dataset import build_field_dataset, save_dataset
    from fold_warp.field.encoder import train_encoder

    t0 = time.time()
    scene, clip, ref = _setup(config, "encoder")
    e = preset.get("encoder", {})
    ds = build_field_dataset(scene, clip, ref, int(e.get("samples_per_step", 4)), seed=config.seed)
    save_dataset(ds, run / "field_dataset.npz")
    dev = "cuda" if (config.device or "").startswith("cuda") else "cpu"
    epochs = config.epochs if config.epochs is not None else int(preset.get("epochs", {}).get("encoder", 300))
    model, hist = train_encoder(ds, epochs, int(e.get("batch", 256)), float(e.get("lr", 1e-3)),
                                float(e.get("beta_w", 0.1)), float(e.get("beta_d", 0.1)), dev, config.seed,
                                int(e.get("latent_dim", 128)), progress)
    _atomic_save({"model": model.state_dict(), "latent_dim": model.latent_dim,
                  "force_scale": float(model.force_scale)}, run / "encoder.pt")
    log = Logger(run)
    for i, h in enumerate(hist):
        log.log(i, {"encoder/loss": h})
    log.close()
    summary = {"stage": "encoder", "epochs": epochs, "samples": int(len(ds["gen"])), "final_loss": hist[-1],
               "first_loss": hist[0], "wall_s": time.time() - t0, "encoder": str(run / "encoder.pt")}
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def load_encoder(path, device="cpu"):
    from fold_warp.field.encoder import FieldEncoder

    path = Path(path)
    if not path.exists():
        raise TrainError(f"field encoder not found: {path} (train it first: fold-warp train encoder ...)")
    s = torch.load(path, map_location=device, weights_only=False)
    m = FieldEncoder(s["latent_dim"], force_scale=s["force_scale"]).to(device)
    m.load_state_dict(s["model"])
    return m


def load_policy(path, device="cpu") -> ActorCritic:
    path = Path(path)
    if not path.exists():
        raise TrainError(f"policy checkpoint not found: {path}")
    s = torch.load(path, map_location=device, weights_only=False)
    p = ActorCritic(s["obs_dim"], s["act_dim"], tuple(s["hidden"])).to(device)
    p.load_state_dict(s["policy"])
    return p


def _train_ppo(stage, config, preset, run, resume, progress):
    from fold_warp.rl.policies import ResidualPolicy

    t_start = time.time()
    ppo_cfg = PPOConfig(**{k: (tuple(v) if k == "hidden" else v) for k, v in preset.get("ppo", {}).items()})
    scene, clip, ref = _setup(config, stage)
    env = _make_env(stage, scene, clip, ref, ppo_cfg, preset, config)
    dev = env.tdev
    obs = env.observations()
    obs_dim, act_dim = obs.shape[1], env.action_dim
    if stage.startswith("residual"):
        base = run.parent
        imit = Path(config.imitator_run) if config.imitator_run else base / "imitator"
        imitator = load_policy(imit / "checkpoints" / "policy.pt", dev)
        if imitator.norm.mean.shape[0] != obs_dim - 128:
            raise TrainError(f"imitator {imit} expects {imitator.norm.mean.shape[0]} observations, this "
                             f"environment gives {obs_dim - 128}: different hand or task?")
        policy = ResidualPolicy(imitator, obs_dim, act_dim, scale=float(preset.get("residual_scale", 0.1)),
                                hidden=ppo_cfg.hidden, use_latent=stage != "residual-nofield").to(dev)
        if stage != "residual-nofield":
            enc = Path(config.encoder_run) if config.encoder_run else base / "encoder"
            if (enc / "encoder.pt").exists():
                from fold_warp.field.encoder import field_latent_fn

                env.latent_fn = field_latent_fn(load_encoder(enc / "encoder.pt", dev))
    else:
        policy = ActorCritic(obs_dim, act_dim, ppo_cfg.hidden, ppo_cfg.init_log_std).to(dev)
        if env.latent_in_obs:  # the CHORD-style switch: the baseline also sees the field latent
            enc = Path(config.encoder_run) if config.encoder_run else run.parent / "encoder"
            from fold_warp.field.encoder import field_latent_fn

            env.latent_fn = field_latent_fn(load_encoder(enc / "encoder.pt", dev))
    if D.enabled():  # each rank holds its share of the global minibatch
        ppo_cfg.minibatch = max(ppo_cfg.minibatch // D.world_size(), 1)
    algo = PPO(policy, ppo_cfg)
    gen = torch.Generator(device=dev).manual_seed(config.seed + 1)
    bc_steps = int(preset.get("bc_warmstart_steps", 0))
    if not resume and stage in ("imitator", "baseline") and bc_steps > 0:
        obs = _bc_warmstart(env, policy, bc_steps, ppo_cfg)
    epoch0, best, e_zero = 0, {"reward": -np.inf, "epoch": None}, None
    latest = run / "checkpoints" / "latest.pt"
    if resume:
        ck = torch.load(latest, map_location=dev, weights_only=False)
        if ck["stage"] != stage or ck["obs_dim"] != obs_dim or ck["act_dim"] != act_dim:
            raise TrainError(f"{latest}: checkpoint of stage {ck['stage']} ({ck['obs_dim']} obs, {ck['act_dim']} "
                             f"actions) does not match this {stage} run ({obs_dim}, {act_dim})")
        policy.load_state_dict(ck["policy"])
        algo.opt.load_state_dict(ck["optimizer"])
        if ck.get("world_size", 1) != D.world_size():
            raise TrainError(f"{latest}: saved by {ck.get('world_size', 1)} processes, resumed with {D.world_size()}")
        env.load_state_dict(torch.load(run / "checkpoints" / f"env_rank{D.rank()}.pt", map_location=dev,
                                       weights_only=False) if D.world_size() > 1 else ck["env"])
        gen.set_state(ck["gen"])
        _set_rng_state(ck["rng"])
        epoch0, best, e_zero = ck["epoch"], ck["best"], ck["e_zero"]
        obs = env.observations()
    off = D.rank() * env.nworld
    budget = _budget(stage, preset, clip, config)
    every = int(preset.get("checkpoint_every", 100))
    log = Logger(run)
    buf = Rollout(ppo_cfg.horizon, env.nworld, obs_dim, act_dim, dev)
    it = range(epoch0, budget)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(it, desc=f"{stage} {config.hand} {clip.task.name}", unit="epoch", initial=epoch0, total=budget)
        it = bar
    ep_rewards, mean_r, done_epoch = [], float("nan"), epoch0
    for epoch in it:
        t0 = time.perf_counter()
        buf.k = 0
        term_sums, n_steps, finished = {}, 0, []
        for _ in range(ppo_cfg.horizon):
            policy.update_norm(obs)
            with torch.no_grad():
                d = policy.dist(obs)
                noise = torch.randn((ppo_cfg.num_envs, act_dim), generator=gen, device=dev)[off:off + env.nworld]
                a = d.mean + d.stddev * noise
                logp = d.log_prob(a).sum(-1)
                v = policy.value(obs)
            nobs, r, done, info = env.step(a)
            buf.add(obs, a, logp, v, r, done)
            for k, x in info["terms"].items():
                term_sums[k] = term_sums.get(k, 0.0) + float(x.mean())
            n_steps += 1
            if done.any():
                n = info["episode_length"][done].float().clamp_min(1.0)
                finished += (info["episode_return"][done] / n).tolist()
                env.voc.add_episodes(**{k: (info["episode_terms"][k][done] / n).cpu().numpy()
                                        for k in ("task", "contact", "imitation", "joint_ref")},
                                     length=n.cpu().numpy())
            obs = nobs
        with torch.no_grad():
            last_v = policy.value(obs)
        buf.compute_gae(last_v, ppo_cfg.gamma, ppo_cfg.gae_lambda)
        stats = algo.update(buf, gen)
        event = env.voc.update(epoch) if not stage == "imitator" else None
        if env.voc.zero and e_zero is None and stage not in ("imitator",):
            e_zero = epoch
        ep_rewards = (ep_rewards + finished)[-30:]
        mean_r = float(np.mean(ep_rewards)) if ep_rewards else float("nan")
        sps = env.nworld * ppo_cfg.horizon / (time.perf_counter() - t0)
        scalars = {f"reward/{k}": v / n_steps for k, v in term_sums.items()}
        scalars.update({f"loss/{k}": v for k, v in stats.items()}, **{"perf/env_steps_per_s": sps,
                       "episode/mean_step_reward": mean_r, "voc/kp_upper": env.voc.kp_hi, "voc/kv_upper": env.voc.kv_hi,
                       "voc/zero": float(env.voc.zero)})
        if env.field is not None:
            o = env.field
            scalars["field/active_anchors"] = float(torch.as_tensor(o.mask.numpy()).float().sum(1).mean())
        if D.is_main():
            log.log(epoch, scalars)
        if bar is not None:
            bar.set_postfix(sps=f"{sps:,.0f}", reward=f"{mean_r:.3f}", voc_kp=f"{env.voc.kp_hi:.2f}")
        done_epoch = epoch + 1
        after_zero = e_zero is not None and done_epoch > e_zero
        if after_zero and np.isfinite(mean_r) and mean_r > best["reward"] and stage != "imitator":
            best = {"reward": mean_r, "epoch": done_epoch}
            if D.is_main():
                _save_policy(policy, obs_dim, act_dim, ppo_cfg, run / "checkpoints" / "best.pt", stage)
        if done_epoch % every == 0 or done_epoch == budget:
            ck = {"stage": stage, "epoch": done_epoch, "obs_dim": obs_dim, "act_dim": act_dim,
                  "policy": policy.state_dict(), "optimizer": algo.opt.state_dict(), "env": env.state_dict(),
                  "gen": gen.get_state(), "rng": _rng_state(), "best": best, "e_zero": e_zero, "event": event,
                  "world_size": D.world_size()}
            if D.world_size() > 1:  # every rank's own worlds
                _atomic_save(ck["env"], run / "checkpoints" / f"env_rank{D.rank()}.pt")
            D.barrier()
            if D.is_main():
                _atomic_save(ck, latest)
                _atomic_save(ck, run / "checkpoints" / f"epoch_{done_epoch:06d}.pt")
        if e_zero is not None and done_epoch >= e_zero + int(preset.get("after_zero_epochs", 1500)):
            break
    if D.is_main():
        _save_policy(policy, obs_dim, act_dim, ppo_cfg, run / "checkpoints" / "policy.pt", stage)
    log.close()
    summary = {"stage": stage, "hand": config.hand, "task": clip.task.name, "epochs": done_epoch,
               "env_steps": int(env.nworld * D.world_size() * ppo_cfg.horizon * done_epoch),
               "wall_s": time.time() - t_start, "final_mean_reward": mean_r,
               "selected_checkpoint": str(run / "checkpoints" / ("best.pt" if best["epoch"] else "policy.pt")),
               "best": best, "voc_zero_epoch": e_zero, "voc_history": env.voc.history}
    summary["processes"] = D.world_size()
    if D.is_main():
        (run / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    D.barrier()
    return summary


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


def _save_policy(policy, obs_dim, act_dim, ppo_cfg, path, stage):
    from fold_warp.rl.policies import ResidualPolicy

    meta = {"stage": stage, "policy": policy.state_dict(), "obs_dim": obs_dim, "act_dim": act_dim,
            "hidden": list(ppo_cfg.hidden), "kind": "actor_critic"}
    if isinstance(policy, ResidualPolicy):
        meta.update(kind="residual", scale=policy.scale, use_latent=policy.use_latent,
                    imitator_obs_dim=int(policy.imitator.norm.mean.shape[0]),
                    imitator_hidden=[m.out_features for m in policy.imitator.actor if hasattr(m, "out_features")][:-1])
    _atomic_save(meta, path)


def load_run_policy(run_dir, device="cpu"):
    """The selected policy of a run (best.pt after the VOC reached zero, else policy.pt)."""
    from fold_warp.rl.policies import ResidualPolicy

    run = Path(run_dir)
    path = run / "checkpoints" / "best.pt"
    if not path.exists():
        path = run / "checkpoints" / "policy.pt"
    if not path.exists():
        raise TrainError(f"{run}: no trained policy (checkpoints/policy.pt); train it first")
    s = torch.load(path, map_location=device, weights_only=False)
    if s.get("kind") == "residual":
        imit = ActorCritic(s["imitator_obs_dim"], s["act_dim"], tuple(s["imitator_hidden"])).to(device)
        p = ResidualPolicy(imit, s["obs_dim"], s["act_dim"], scale=s["scale"], hidden=tuple(s["hidden"]),
                           use_latent=s["use_latent"]).to(device)
    else:
        p = ActorCritic(s["obs_dim"], s["act_dim"], tuple(s["hidden"])).to(device)
    p.load_state_dict(s["policy"])
    p.eval()
    return p, path
