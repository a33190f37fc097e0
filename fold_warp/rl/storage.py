"""Rollout storage: one epoch's transitions (horizon x worlds) on the device, with GAE."""

from __future__ import annotations

import torch


class Rollout:
    """Fixed-size rollout storage (horizon x num_envs) with GAE."""

    def __init__(self, horizon: int, n: int, obs_dim: int, act_dim: int, device):
        z = lambda *s: torch.zeros(*s, device=device)  # noqa: E731
        self.obs, self.act = z(horizon, n, obs_dim), z(horizon, n, act_dim)
        self.logp, self.val, self.rew, self.done = z(horizon, n), z(horizon, n), z(horizon, n), z(horizon, n)
        self.ret, self.adv = z(horizon, n), z(horizon, n)
        self.base = None  # (horizon, n, act_dim): the policy's frozen action part, where it has one
        self.k = 0

    def add(self, obs, act, logp, val, rew, done, base=None):
        k = self.k
        self.obs[k], self.act[k], self.logp[k], self.val[k] = obs, act, logp, val
        self.rew[k], self.done[k] = rew, done.float()
        if base is not None:
            if self.base is None:
                self.base = torch.zeros_like(self.act)
            self.base[k] = base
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
