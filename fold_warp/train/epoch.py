"""One PPO epoch around the update: the rollout into the buffer (``collect``), what it records on the
device and reads back once (``EpochRecord``: reward terms, finished episodes), the scalars it logs
(``epoch_scalars``), the checkpoint selection's window mean (``window_mean``) and the learning curve's
zero-assistance probe (``ZeroAssistanceProbe``)."""

from __future__ import annotations

import numpy as np
import torch

from fold_warp.rl.policy_graph import PolicyStepGraph
from fold_warp.rl.preset import Preset
from fold_warp.rl.stages import Stage


def window_mean(sel) -> float:
    """The mean return of the selection window (the last unassisted episodes); NaN while it is empty."""
    r = sel["returns"]
    return float(np.mean(r)) if r else float("nan")


class EpochRecord:
    """Per-step reward terms and finished episodes, kept on the device during the rollout and read
    back once per epoch (no host synchronisation inside the control loop)."""

    TERMS = ("task", "contact", "imitation", "joint_ref")

    def __init__(self):
        self.term_sums, self.n, self.steps = {}, 0, []

    def add(self, info, done) -> None:
        for k, x in info["terms"].items():
            m = x.mean()
            self.term_sums[k] = self.term_sums[k] + m if k in self.term_sums else m
        self.n += 1
        self.steps.append({"done": done, "return": info["episode_return"], "end": info["episode_end"],
                           "length": info["episode_length"], "assisted": info["episode_assisted"],
                           **{k: info["episode_terms"][k] for k in self.TERMS}})

    def term_means(self) -> dict:
        return {k: float(v) / max(self.n, 1) for k, v in self.term_sums.items()}

    def finished(self) -> dict:
        """Every episode that ended in this epoch, in time order: numpy arrays of return, length,
        end (clip step reached), assisted, and the curriculum's term sums."""
        if not self.steps:
            return {k: np.zeros(0) for k in ("return", "length", "end", "assisted", *self.TERMS)}
        done = torch.stack([s["done"] for s in self.steps])
        out = {}
        for k in ("return", "length", "end", "assisted", *self.TERMS):
            x = torch.stack([s[k] for s in self.steps])[done]
            out[k] = x.cpu().numpy()
        out["length"] = np.maximum(out["length"].astype(np.float64), 1.0)
        out["end"] = out["end"].astype(np.float64)
        out["assisted"] = out["assisted"].astype(bool)
        return out

    @staticmethod
    def mean_return(eps) -> float:
        return float(np.mean(eps["return"])) if len(eps["return"]) else float("nan")


class ZeroAssistanceProbe:
    """The learning curve's evaluation (preset `eval_every: N`): every N epochs one deterministic
    rollout of the whole clip from frame 0 with the VOC exactly zero and no early termination, on a
    one-world copy of the environment (without randomisation every world would repeat it), logged as
    `eval/sr`, `eval/pos_cm`, `eval/rot_deg`, `eval/joint_deg`. The imitator is probed on the dynamic
    object (its replay, reading its stage-1 view of the object as the replay does): what stage 2 starts
    from (``Stage.probe_mode``)."""

    def __init__(self, st: Stage, env, preset: Preset, every: int):
        from fold_warp.eval.evaluate import REPLAY_VIEW, eval_env

        self.every = int(every)
        self.replay = st.mode == "imitator"
        self.env = eval_env(env.scene, env.clip, env.ref, 1, env.device, st.probe_mode, preset,
                            latent_in_obs=env.latent_in_obs, env=REPLAY_VIEW if self.replay else st.env)
        self.env.latent_fn = env.latent_fn

    def __call__(self, policy) -> dict:
        from fold_warp.eval.evaluate import rollout
        from fold_warp.eval.metrics import trajectory_metrics

        e, clip = self.env, self.env.clip
        e.reset()
        was_training = policy.training
        policy.eval()
        if self.replay:
            from fold_warp.eval.evaluate import replay_actions

            act = replay_actions(policy, int(policy.norm.mean.shape[0]))
        else:
            act = lambda o: policy.act(o, deterministic=True)  # noqa: E731
        arr = rollout(e, act, e.T - 1, record_field=False, record_bodies=False)
        policy.train(was_training)
        idx = np.arange(1, e.T)
        m = trajectory_metrics(arr["pos"][0], arr["quat"][0], arr["alpha"][0], clip.object_pos[idx],
                               clip.object_quat[idx], clip.articulation[idx])
        return {f"eval/{k}": float(m[k]) for k in ("sr", "pos_cm", "rot_deg", "joint_deg")}


def collect(env, policy, buf, rec, gen, obs, ppo_cfg, off: int, step=None):
    """One epoch's rollout of `ppo_cfg.horizon` steps into `buf` (exploration noise drawn for the global
    batch, this rank's slice used); returns the last observations. `step`: the policy step
    (``rl.policy_graph.PolicyStepGraph``; default eager). The observation normaliser is not touched
    here: it is updated once per epoch, after the PPO update (``update_norm``), so the rollout's
    log-probabilities and the update's see the same statistics."""
    step = step or PolicyStepGraph(policy)
    for _ in range(ppo_cfg.horizon):
        with torch.no_grad():
            noise = torch.randn((ppo_cfg.num_envs, env.action_dim), generator=gen, device=env.tdev)
            # base: the frozen imitator's part, stored for the update
            a, logp, v, base = step(obs, noise[off:off + env.nworld])
        nobs, r, done, info = env.step(a)
        r_ppo = r * ppo_cfg.reward_scale
        if ppo_cfg.bootstrap_timeouts:  # a time-out is a truncation: bootstrap from the final state
            with torch.no_grad():
                r_ppo = r_ppo + ppo_cfg.gamma * policy.value(info["final_obs"]) * info["time_out"].float()
        buf.add(obs, a, logp, v, r_ppo, done, base)
        rec.add(info, done)
        obs = nobs
    return obs


def update_norm(policy, buf) -> None:
    """The observation normaliser's once-per-epoch update on the epoch's rollout (after the PPO update).
    Updated at every rollout step instead, the statistics the old log-probabilities were taken with
    were not the update's: at the imitator's first epoch, actor frozen, the logged KL was 8.9 and the
    clip fraction 0.84, and the adaptive rate fell to its floor in three epochs."""
    policy.update_norm(buf.obs[:buf.k].reshape(buf.k * buf.obs.shape[1], -1))


def epoch_scalars(env, rec, eps, stats, sps, mean_r) -> dict:
    """One line of scalars.jsonl: reward terms, PPO losses, throughput, episodes, the VOC's bounds, the
    field's active anchors."""
    out = {f"reward/{k}": v for k, v in rec.term_means().items()}
    out.update({f"loss/{k}": v for k, v in stats.items()}, **{
        "perf/env_steps_per_s": sps, "episode/mean_return_unassisted": mean_r,
        "episode/mean_return": rec.mean_return(eps),
        "episode/mean_length": float(eps["length"].mean()) if len(eps["length"]) else float("nan"),
        "voc/kp_upper": env.voc.kp_hi, "voc/kv_upper": env.voc.kv_hi, "voc/zero": float(env.voc.zero),
        "voc/kp_mean": float(env.kp_gain.mean())})
    if env.field is not None:
        out["field/active_anchors"] = float(torch.as_tensor(env.field.mask.numpy()).float().sum(1).mean())
    return out
