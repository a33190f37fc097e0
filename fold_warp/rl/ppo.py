"""The smallest correct PPO for FoLD (clipped surrogate, clipped value loss, GAE, global grad-norm
clipping, Gaussian policy with state-independent log-std), batched over environments on one device.

Observation normalisation lives with the policy (``RunningNorm``) and is saved with it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from fold_warp.rl import distributed as D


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
    value_coef: float = 1.0
    init_log_std: float = -1.0
    hidden: tuple = (512, 256, 128)

    def to_dict(self):
        return asdict(self)


class RunningNorm(nn.Module):
    """Running mean/variance of observations (Chan's parallel update), clipped normalised output."""

    def __init__(self, dim: int, clip: float = 10.0):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(1e-4))
        self.clip = clip
        self.frozen = False

    @torch.no_grad()
    def update(self, x):
        if self.frozen:
            return
        if D.enabled():  # the global batch's moments over every rank's worlds (two passes: exact)
            n = D.all_reduce_sum(torch.tensor(float(x.shape[0]), device=x.device)).item()
            b_mean = D.all_reduce_sum(x.sum(0)) / n
            b_var = D.all_reduce_sum(((x - b_mean) ** 2).sum(0)) / n
        else:
            b_mean, b_var, n = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta = b_mean - self.mean
        tot = self.count + n
        self.mean += delta * n / tot
        self.var = (self.var * self.count + b_var * n + delta ** 2 * self.count * n / tot) / tot
        self.count = tot

    def forward(self, x):
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + 1e-8), -self.clip, self.clip)


def mlp(inp: int, hidden, out: int, act=nn.ELU) -> nn.Sequential:
    layers, d = [], inp
    for h in hidden:
        layers += [nn.Linear(d, h), act()]
        d = h
    layers.append(nn.Linear(d, out))
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Gaussian actor and value critic over normalised observations."""

    def __init__(self, obs_dim: int, act_dim: int, hidden=(512, 256, 128), init_log_std: float = -1.0):
        super().__init__()
        self.norm = RunningNorm(obs_dim)
        self.actor = mlp(obs_dim, hidden, act_dim)
        self.critic = mlp(obs_dim, hidden, 1)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    def update_norm(self, obs):
        self.norm.update(obs)

    def mean_action(self, obs):
        return self.actor(self.norm(obs))

    def dist(self, obs):
        return torch.distributions.Normal(self.mean_action(obs), self.log_std.exp())

    def value(self, obs):
        return self.critic(self.norm(obs)).squeeze(-1)

    @torch.no_grad()
    def act(self, obs, deterministic: bool = False):
        if deterministic:
            return self.mean_action(obs)
        return self.dist(obs).sample()


class Rollout:
    """Fixed-size rollout storage (horizon x num_envs) with GAE."""

    def __init__(self, horizon: int, n: int, obs_dim: int, act_dim: int, device):
        z = lambda *s: torch.zeros(*s, device=device)  # noqa: E731
        self.obs, self.act = z(horizon, n, obs_dim), z(horizon, n, act_dim)
        self.logp, self.val, self.rew, self.done = z(horizon, n), z(horizon, n), z(horizon, n), z(horizon, n)
        self.ret, self.adv = z(horizon, n), z(horizon, n)
        self.k = 0

    def add(self, obs, act, logp, val, rew, done):
        k = self.k
        self.obs[k], self.act[k], self.logp[k], self.val[k] = obs, act, logp, val
        self.rew[k], self.done[k] = rew, done.float()
        self.k += 1

    def compute_gae(self, last_val, gamma: float, lam: float):
        gae = torch.zeros_like(last_val)
        H = self.k
        for t in reversed(range(H)):
            nxt = last_val if t == H - 1 else self.val[t + 1]
            nonterm = 1.0 - self.done[t]
            delta = self.rew[t] + gamma * nxt * nonterm - self.val[t]
            gae = delta + gamma * lam * nonterm * gae
            self.adv[t] = gae
        self.ret[:H] = self.adv[:H] + self.val[:H]


class PPO:
    def __init__(self, policy: ActorCritic, config: PPOConfig, params=None):
        self.policy, self.cfg = policy, config
        self.params = list(params) if params is not None else [p for p in policy.parameters() if p.requires_grad]
        self.opt = torch.optim.Adam(self.params, lr=config.lr)

    def update(self, buf: Rollout, generator: torch.Generator | None = None) -> dict:
        c = self.cfg
        H, n = buf.k, buf.obs.shape[1]
        obs = buf.obs[:H].reshape(H * n, -1)
        act = buf.act[:H].reshape(H * n, -1)
        logp_old, val_old = buf.logp[:H].reshape(-1), buf.val[:H].reshape(-1)
        ret, adv = buf.ret[:H].reshape(-1), buf.adv[:H].reshape(-1)
        if D.enabled():  # global advantage statistics (two passes)
            cnt = D.all_reduce_sum(torch.tensor(float(adv.numel()), device=adv.device))
            mean = D.all_reduce_sum(adv.sum()) / cnt
            std = torch.sqrt(D.all_reduce_sum(((adv - mean) ** 2).sum()) / (cnt - 1))
            adv = (adv - mean) / (std + 1e-8)
        else:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        total = H * n
        mb = min(c.minibatch, total)
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clip_frac": 0.0}
        count = 0
        for _ in range(c.mini_epochs):
            perm = torch.randperm(total, device=obs.device, generator=generator)
            for s in range(0, total - mb + 1, mb):
                i = perm[s:s + mb]
                d = self.policy.dist(obs[i])
                logp = d.log_prob(act[i]).sum(-1)
                ratio = torch.exp(logp - logp_old[i])
                s1 = ratio * adv[i]
                s2 = torch.clamp(ratio, 1 - c.clip, 1 + c.clip) * adv[i]
                pol = -torch.min(s1, s2).mean()
                v = self.policy.value(obs[i])
                v_clip = val_old[i] + torch.clamp(v - val_old[i], -c.value_clip, c.value_clip)
                vl = 0.5 * torch.max((v - ret[i]) ** 2, (v_clip - ret[i]) ** 2).mean()
                ent = d.entropy().sum(-1).mean()
                loss = pol + c.value_coef * vl - c.entropy * ent
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                D.average_gradients(self.params)
                nn.utils.clip_grad_norm_(self.params, c.grad_norm)
                self.opt.step()
                with torch.no_grad():
                    stats["policy_loss"] += pol.item()
                    stats["value_loss"] += vl.item()
                    stats["entropy"] += ent.item()
                    stats["approx_kl"] += (logp_old[i] - logp).mean().item()
                    stats["clip_frac"] += ((ratio - 1).abs() > c.clip).float().mean().item()
                count += 1
        return {k: v / max(count, 1) for k, v in stats.items()}
