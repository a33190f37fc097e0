"""Policies: the hand imitator (an ActorCritic) and FoLD's force-informed residual composition

    mu = clip(pi_imit(o_imit), -1, 1) + s * pi_res(o, z_field),   s = 0.1,

with the imitator frozen and the residual actor's output layer initialised to zero, so training
starts exactly at the imitator's (clipped) action mean. The environment clips the executed action
to [-1, 1]; the Gaussian's mean is not clipped again (the paper clips the sum: wherever the sum
left [-1, 1], 36-39 % of the imitator's mean actions on the quickstart clip, the residual got no
gradient; rl_games keeps the mean unclipped and clips in the environment). The Gaussian's standard
deviation is the residual's, scaled like its mean: s * exp(log_std).

The imitator reads its own view of the native observation (``EnvConfig.imitator_view``: the object
at its reference state, what stage 1 showed it), the residual the real native observation and the
field latent."""

from __future__ import annotations

import torch
from torch import nn

from fold_warp.env import LATENT_DIM
from fold_warp.env.observations import imitator_columns, observation_dim
from fold_warp.rl.modules import ActorCritic


class ResidualPolicy(ActorCritic):
    """Frozen imitator + residual actor on (native obs, field latent); its own critic and log-std.

    Observations are the residual environment's: the native observation, the latent (`latent_dim`
    columns) and, with `imitator_view`, the imitator's view of the native part (``env.observations``);
    the imitator reads that view (else the native part), the residual the native part and, with
    `use_latent`, the latent. An ``ActorCritic`` over those inputs (its normaliser, actor, critic,
    log-std, distribution, value and act) whose mean is the imitator's clipped mean plus `scale` x the
    actor's, and whose standard deviation is `scale` x exp(log_std)."""

    def __init__(self, imitator: ActorCritic, obs_dim: int, act_dim: int, latent_dim: int = LATENT_DIM,
                 scale: float = 0.1, hidden=(512, 256, 128), init_log_std: float = 0.0, use_latent: bool = True,
                 imitator_view: bool = False):
        for p in imitator.parameters():
            p.requires_grad_(False)
        imitator.norm.frozen = True
        native_dim = int(imitator.norm.mean.shape[0])
        expected = observation_dim(native_dim, latent_dim, imitator_view)
        if obs_dim != expected:
            raise ValueError(f"residual policy: {obs_dim} observations, expected {expected} (native "
                             f"{native_dim} + latent {latent_dim}" + (" + the imitator's view" if imitator_view
                                                                       else "") + ")")
        in_dim = native_dim + (latent_dim if use_latent else 0)
        super().__init__(in_dim, act_dim, hidden, init_log_std)  # log_std: of the residual, before s
        nn.init.zeros_(self.actor[-1].weight)
        nn.init.zeros_(self.actor[-1].bias)
        self.imitator = imitator
        self.latent_dim, self.scale, self.use_latent = latent_dim, scale, use_latent
        self.imitator_view = bool(imitator_view)
        self.native_dim = native_dim

    @property
    def obs_dim(self) -> int:
        return observation_dim(self.native_dim, self.latent_dim, self.imitator_view)

    def _inputs(self, obs):
        return obs[:, :self.native_dim + (self.latent_dim if self.use_latent else 0)]

    def imitator_obs(self, obs):
        """The imitator's input: its view of the native observation (or the native part itself)."""
        return imitator_columns(obs, self.native_dim, self.imitator_view)

    def base_action(self, obs):
        """The frozen imitator's action mean, clipped to [-1, 1] (the replay's action)."""
        return torch.clamp(self.imitator.mean_action(self.imitator_obs(obs)), -1.0, 1.0)

    def mean_action(self, obs, base=None):
        return (self.base_action(obs) if base is None else base) + self.scale * super().mean_action(obs)

    def action_std(self):
        return self.scale * super().action_std()
