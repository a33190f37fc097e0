"""The rollout's policy step as one CUDA graph (``PPOConfig.policy_graph``; off by default, always eager
on the CPU).

At 4096 worlds on an H100 the eager policy step (the frozen imitator's mean, the residual's mean and
std, the noisy action, its log-probability and the critic's value: some 60 small kernels) took 4.0 ms
of a 14.7 ms captured rollout step (``benchmarks/results/h100_2026-12-23/profile_train.json``), all of
it launch gaps. Captured, it is one launch.

What the graph reads, and why replaying it stays correct:
- the observations and the exploration noise through static input buffers, copied in each call (the
  noise is drawn outside, eagerly, from the run's own generator: one launch, and no generator state
  inside the graph);
- the policy's parameters and buffers at the addresses they had at capture. The optimiser updates
  parameters in place and the normalisers their statistics (``RunningNorm.update``), so the replay reads
  the new values. ``.to`` or an assignment may still move a tensor, so every call compares the storage
  addresses of all parameters and buffers (and the input shapes) with the capture's, and captures again
  when any differs. (Until round 3's ninth session the normalisers rebound their statistics, so the step
  was captured again after every epoch's update, and on the H100 it trained 8 % slower than eager.)

The outputs are copied out of the graph's static buffers (the rollout keeps them across steps). A
capture that fails leaves the policy step eager for the rest of the run, with one warning (`failed`).
"""

from __future__ import annotations

import logging

import torch

from fold_warp.env.step_graph import clone_outputs

log = logging.getLogger(__name__)


def policy_step(policy, obs, noise):
    """(action, log-prob, value, base) for observations `obs` (W, D) and standard-normal `noise` (W, A):
    the frozen part of the mean (``policy.base_action``; None where there is none), the action
    mean + std x noise, its log-probability summed over dimensions and the critic's value. The
    distribution is not validated: its NaN check reads the mean back to the host, a synchronisation
    in every eager step and an invalidated capture (the first H200 run of the captured step). A NaN
    observation gives NaN actions, which the environment's terminations catch (a NaN state)."""
    base = policy.base_action(obs)
    d = policy.dist(obs, base, validate=False)
    a = d.mean + d.stddev * noise
    return a, d.log_prob(a).sum(-1), policy.value(obs), base


def storage_key(policy, *inputs) -> tuple:
    """What a captured policy step depends on besides the values: the storage address of every
    parameter and buffer of `policy` and the shape, dtype and device of each input."""
    return (tuple(t.data_ptr() for t in policy.parameters()), tuple(t.data_ptr() for t in policy.buffers()),
            tuple((tuple(x.shape), x.dtype, str(x.device)) for x in inputs))


class PolicyStepGraph:
    """``policy_step`` of one policy, replayed from a CUDA graph where `enabled` and the inputs are on a
    GPU, else run eagerly (the same function: the CPU path is identical)."""

    def __init__(self, policy, enabled: bool = False):
        self.policy, self.enabled = policy, bool(enabled)
        self.graph = self.key = None
        self.captures = self.replays = 0
        self.failed = None  # the capture's error, after which the step stays eager
        self._obs = self._noise = self._out = None

    def status(self) -> str:
        if not self.enabled:
            return "eager"
        if self.failed is not None:
            return f"eager: {self.failed}"
        return f"captured ({self.captures} captures, {self.replays} replays)" if self.replays else "not captured yet"

    @torch.no_grad()
    def __call__(self, obs, noise):
        if not self.enabled or self.failed is not None or obs.device.type != "cuda":
            return policy_step(self.policy, obs, noise)
        key = storage_key(self.policy, obs, noise)
        if key != self.key and not self._capture(obs, noise, key):
            return policy_step(self.policy, obs, noise)
        self._obs.copy_(obs)
        self._noise.copy_(noise)
        self.graph.replay()
        self.replays += 1
        return clone_outputs(self._out)

    def _capture(self, obs, noise, key) -> bool:
        self.graph = self._out = None  # the old graph's pool goes first
        self._obs, self._noise = obs.clone(), noise.clone()
        try:
            side = torch.cuda.Stream(device=obs.device)  # warm-up off the capture (cuBLAS workspaces)
            side.wait_stream(torch.cuda.current_stream(obs.device))
            with torch.cuda.stream(side):
                for _ in range(2):
                    policy_step(self.policy, self._obs, self._noise)
            torch.cuda.current_stream(obs.device).wait_stream(side)
            g = torch.cuda.CUDAGraph()
            with torch.cuda.graph(g):
                out = policy_step(self.policy, self._obs, self._noise)
        except Exception as e:  # noqa: BLE001 - any capture error: stay eager, say why once
            first = e.__context__ or e  # an error inside the capture surfaces as the invalidated capture's
            self.failed = f"{type(first).__name__}: {first}"
            log.warning("the rollout's policy step runs eagerly: its CUDA graph capture failed (%s)", self.failed)
            return False
        self.graph, self._out, self.key = g, out, key
        self.captures += 1
        return True
