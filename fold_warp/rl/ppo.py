"""The smallest correct PPO for FoLD (clipped surrogate, clipped value loss, GAE, global grad-norm
clipping, Gaussian policy with state-independent log-std), batched over environments on one device:
its settings (``PPOConfig``) and its update (``PPO``). The networks are ``rl.modules``' (observation
normalisation lives with the policy, ``RunningNorm``, and is saved with it), the rollout storage
``rl.storage.Rollout``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from fold_warp.rl import distributed as D
from fold_warp.rl.modules import ActorCritic
from fold_warp.rl.storage import Rollout


@dataclass
class PPOConfig:
    num_envs: int = 4096
    horizon: int = 16
    lr: float = 3e-4
    mini_epochs: int = 5
    minibatch: int = 32768
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    value_clip: float = 0.2
    grad_norm: float = 1.0
    entropy: float = 0.0
    value_coef: float = 1.0  # x 0.5 (v - R)^2; rl_games' critic_coef
    init_log_std: float = -1.0
    hidden: tuple = (512, 256, 128)
    lr_schedule: str = "fixed"  # or "adaptive": rl_games' KL-driven learning rate of the actor
    desired_kl: float = 0.008  # adaptive: lr / 1.5 above 2 x this KL, x 1.5 below half of it (once per mini-epoch)
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    value_norm: bool = False  # the critic predicts returns normalised by their running mean / std
    reward_scale: float = 1.0  # rewards are multiplied by this before PPO sees them
    bootstrap_timeouts: bool = True  # time-outs (clip end) add gamma * V(final obs): truncated, not terminal
    critic_warmup_epochs: int = 0  # epochs at the start that train the critic only (actor frozen)
    policy_graph: bool = False  # CUDA: the rollout's policy step as one CUDA graph (rl.policy_graph)

    def to_dict(self):
        return asdict(self)


class PPO:
    """Clipped PPO over `policy`'s trainable parameters in two Adam groups: the actor's (its network and
    log-std; the adaptive schedule moves this rate) and the critic's (``critic.*``; always ``cfg.lr``).
    The critic used to share the actor's adapted rate: a zero-initialised residual's near-zero KL drove it
    x1.5 per minibatch to 14x the base rate in three epochs, the critic with it."""

    def __init__(self, policy: ActorCritic, config: PPOConfig, params=None):
        self.policy, self.cfg = policy, config
        if params is not None:
            self.params = list(params)
            groups = [{"params": self.params}]
        else:
            named = [(n, p) for n, p in policy.named_parameters() if p.requires_grad]
            actor = [p for n, p in named if not n.startswith("critic.")]
            critic = [p for n, p in named if n.startswith("critic.")]
            self.params = actor + critic
            groups = [{"params": actor}] + ([{"params": critic, "fixed_lr": True}] if critic else [])
        if config.lr_schedule not in ("fixed", "adaptive"):
            raise ValueError(f"ppo.lr_schedule {config.lr_schedule!r}: expected 'fixed' or 'adaptive'")
        cuda = bool(self.params) and self.params[0].is_cuda
        self.opt = torch.optim.Adam(groups, lr=config.lr, fused=cuda)  # one fused kernel per step on CUDA

    @property
    def lr(self) -> float:
        """The actor's learning rate."""
        return float(self.opt.param_groups[0]["lr"])

    def _adapt_lr(self, kl: float) -> None:
        """rl_games' adaptive schedule ("standard": on a mini-epoch's mean KL, the same on every rank: KL
        is all-reduced), on the actor's rate only. The rate rises only once the KL has reached half the
        target at least once (the actor group's ``kl_engaged``, saved with the optimiser): a
        zero-initialised residual starts at KL ~0 (its output layer is zero, so only that layer learns at
        first), and the schedule read that as a cue to raise the rate x1.5 a step to its ceiling."""
        c = self.cfg
        lr = self.lr
        g0 = self.opt.param_groups[0]
        if kl >= 0.5 * c.desired_kl:
            g0["kl_engaged"] = True
        if kl > 2.0 * c.desired_kl:
            lr = max(c.lr_min, lr / 1.5)
        elif 0.0 < kl < 0.5 * c.desired_kl and g0.get("kl_engaged", False):
            lr = min(c.lr_max, lr * 1.5)
        for g in self.opt.param_groups:
            if not g.get("fixed_lr"):
                g["lr"] = lr

    def update(self, buf: Rollout, generator: torch.Generator | None = None, critic_only: bool = False) -> dict:
        """Mini-epochs of clipped-surrogate + clipped value loss over the rollout. With value
        normalisation the returns' running statistics are updated first and the critic is fit to
        normalised targets; `critic_only`: the actor's loss is left out (critic warm-up)."""
        c = self.cfg
        H, n = buf.k, buf.obs.shape[1]
        vn = getattr(self.policy, "value_norm", None) if c.value_norm else None
        obs = buf.obs[:H].reshape(H * n, -1)
        act = buf.act[:H].reshape(H * n, -1)
        logp_old, val_old = buf.logp[:H].reshape(-1), buf.val[:H].reshape(-1)
        ret, adv = buf.ret[:H].reshape(-1), buf.adv[:H].reshape(-1)
        base = None if buf.base is None else buf.base[:H].reshape(H * n, -1)  # the frozen part, from the rollout
        if vn is not None:  # fit normalised targets; the old values in the same (updated) units
            vn.update(ret)
            ret, val_old = vn.normalise(ret), vn.normalise(val_old)
        if D.enabled():  # global advantage statistics (two passes)
            cnt = D.all_reduce_sum(torch.tensor(float(adv.numel()), device=adv.device))
            mean = D.all_reduce_sum(adv.sum()) / cnt
            std = torch.sqrt(D.all_reduce_sum(((adv - mean) ** 2).sum()) / (cnt - 1))
            adv = (adv - mean) / (std + 1e-8)
        else:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        total = H * n
        mb = min(c.minibatch, total)
        # the statistics stay on the device (float64 sums) and are read once, after the last mini-epoch;
        # the adaptive rate reads its mini-epoch's mean KL once per mini-epoch (one host read each)
        keys = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac")
        sums = torch.zeros(len(keys), dtype=torch.float64, device=obs.device)
        lr_sum = 0.0
        value_fn = self.policy.value_normalised if vn is not None else self.policy.value
        count = 0
        for _ in range(c.mini_epochs):
            perm = torch.randperm(total, device=obs.device, generator=generator)
            ep_kl, ep_n = torch.zeros((), dtype=torch.float64, device=obs.device), 0
            for s in range(0, total - mb + 1, mb):
                i = perm[s:s + mb]
                d = self.policy.dist(obs[i], None if base is None else base[i])
                logp = d.log_prob(act[i]).sum(-1)
                ratio = torch.exp(logp - logp_old[i])
                s1 = ratio * adv[i]
                s2 = torch.clamp(ratio, 1 - c.clip, 1 + c.clip) * adv[i]
                pol = -torch.min(s1, s2).mean()
                v = value_fn(obs[i])
                v_clip = val_old[i] + torch.clamp(v - val_old[i], -c.value_clip, c.value_clip)
                vl = 0.5 * torch.max((v - ret[i]) ** 2, (v_clip - ret[i]) ** 2).mean()
                ent = d.entropy().sum(-1).mean()
                loss = c.value_coef * vl if critic_only else pol + c.value_coef * vl - c.entropy * ent
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                D.average_gradients(self.params)
                nn.utils.clip_grad_norm_(self.params, c.grad_norm)
                self.opt.step()
                with torch.no_grad():
                    log_ratio = logp - logp_old[i]
                    kl = ((torch.exp(log_ratio) - 1.0) - log_ratio).mean()  # the k3 estimator, >= 0
                    if D.enabled():
                        kl = D.all_reduce_sum(kl) / D.world_size()
                    clip_frac = ((ratio - 1).abs() > c.clip).float().mean()
                    sums += torch.stack([pol.detach(), vl.detach(), ent.detach(), kl, clip_frac]).double()
                    ep_kl += kl.double()
                lr_sum += self.lr
                ep_n += 1
                count += 1
            if c.lr_schedule == "adaptive" and not critic_only and ep_n:
                self._adapt_lr(float(ep_kl) / ep_n)
        n_mb = max(count, 1)
        stats = {k: v / n_mb for k, v in zip(keys, sums.tolist())}
        stats["lr"] = lr_sum / n_mb
        return stats
