"""The policy network modules: observation normalisation (``RunningNorm``, saved with the policy),
the critic's return normalisation (``ValueNorm``) and the Gaussian actor-critic (``ActorCritic``,
state-independent log-std), which ``rl.policies.ResidualPolicy`` extends."""

from __future__ import annotations

import torch
from torch import nn

from fold_warp.nets import mlp
from fold_warp.rl import distributed as D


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
        # in place: the statistics keep their storage, so a captured policy step that reads them stays
        # valid (rebinding them made ``rl.policy_graph`` capture again after every epoch's update)
        self.mean += delta * n / tot
        self.var.copy_((self.var * self.count + b_var * n + delta ** 2 * self.count * n / tot) / tot)
        self.count.copy_(tot)

    def forward(self, x):
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + 1e-8), -self.clip, self.clip)


class ActorCritic(nn.Module):
    """Gaussian actor and value critic over normalised observations.

    A subclass changes what the networks read (``_inputs``: here the whole observation), the action
    mean (``mean_action``) or the standard deviation (``action_std``); the distribution, the value
    and the action follow from them (``rl.policies.ResidualPolicy``)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden=(512, 256, 128), init_log_std: float = -1.0):
        super().__init__()
        self.norm = RunningNorm(obs_dim)
        self.actor = mlp(obs_dim, hidden, act_dim)
        self.critic = mlp(obs_dim, hidden, 1)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))
        self.value_norm = ValueNorm()

    def _inputs(self, obs):
        """The columns of `obs` the normaliser, the actor and the critic read."""
        return obs

    def update_norm(self, obs):
        self.norm.update(self._inputs(obs))

    def base_action(self, obs):
        """The frozen part of the action mean (a function of `obs` that training never changes), or
        None where there is none. The rollout computes it once per transition and stores it
        (``rl.storage.Rollout``), so the PPO update's minibatches do not evaluate it again."""
        return None

    def mean_action(self, obs, base=None):
        """The action mean; `base`: ``base_action(obs)`` where the caller already has it."""
        return self.actor(self.norm(self._inputs(obs)))

    def action_std(self):
        return self.log_std.exp()

    def dist(self, obs, base=None, validate: bool | None = None):
        """The action distribution. `validate=False` skips torch's argument check (a NaN test of the mean
        read back to the host: one synchronisation per call, which a CUDA graph capture cannot hold);
        None keeps torch's default (on)."""
        return torch.distributions.Normal(self.mean_action(obs, base), self.action_std(), validate_args=validate)

    def value_normalised(self, obs):
        return self.critic(self.norm(self._inputs(obs))).squeeze(-1)

    def value(self, obs):
        return self.value_norm.denormalise(self.value_normalised(obs))

    @torch.no_grad()
    def act(self, obs, deterministic: bool = False):
        if deterministic:
            return self.mean_action(obs)
        return self.dist(obs).sample()


class ValueNorm(nn.Module):
    """Running mean / std of the returns (rl_games' ``normalize_value``): the critic predicts
    (R - mean) / std. Identity until `update` is called, so a policy trained without it is unchanged."""

    def __init__(self):
        super().__init__()
        self.stats = RunningNorm(1, clip=float("inf"))

    @property
    def std(self):
        return torch.sqrt(self.stats.var + 1e-8)

    def update(self, returns):
        self.stats.update(returns.reshape(-1, 1))

    def normalise(self, x):
        return (x - self.stats.mean) / self.std

    def denormalise(self, x):
        return x * self.std + self.stats.mean
