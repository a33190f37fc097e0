"""When episodes end: the clip end (a time-out, truncated: PPO bootstraps it), tracking failure
(root position / rotation error past the thresholds, or, with ``task_termination``, DexMachina's rule:
the episode's summed task reward below that fraction of its steps, checked every
``task_check_every`` steps; neither in imitator mode), a non-finite world or a contact/constraint
buffer overflow during this step (that world only).

DexMachina's rule ends the episodes that hold the object but not the task: with the box's lid shut
the task reward is ~0.11 a step and the contact term pays ~2.4 of ~3, so at 15 cm / 40 deg alone a
policy was paid to hold the box and ignore the lid."""

from __future__ import annotations

import numpy as np


class Terminations:
    """Keeps the overflow counters of the previous step (an overflow is a counter that grew)."""

    def __init__(self, config, imitator: bool):
        self.config, self.imitator = config, imitator
        self.overflow_prev = None

    def __call__(self, t, T: int, info: dict, bad, overflow_count, steps=None, task_sum=None):
        """`t` (W,) clip steps after this step, `info` with pos_err (m) and rot_err_deg, `bad` (W,)
        worlds found non-finite, `overflow_count` (W,) the simulator's overflow counters, `steps` (W,)
        the episodes' steps so far and `task_sum` (W,) their summed task reward (this step's included;
        for ``task_termination``). Returns done (W,) bool and `info` with overflow, failed, nan,
        timeout and time_out added."""
        import torch

        end = t >= T - 1
        fail = torch.zeros_like(end)
        c = self.config
        if c.early_termination and not self.imitator:
            fail = (info["pos_err"] > c.term_pos) | (info["rot_err_deg"] > np.degrees(c.term_rot))
            if c.task_termination > 0 and steps is not None:
                check = (steps > 0) & (steps % c.task_check_every == 0)
                fail = fail | (check & (task_sum < c.task_termination * steps))
        bad = bad.to(torch.bool)
        if self.overflow_prev is None:
            self.overflow_prev = torch.zeros_like(overflow_count)
        overflow = overflow_count > self.overflow_prev  # overflowed during this step
        self.overflow_prev.copy_(overflow_count)  # in place: a captured step reads this tensor
        info["overflow"] = overflow
        if c.terminate_on_overflow:
            bad = bad | overflow
        info["failed"] = fail
        info["nan"] = bad
        info["timeout"] = end
        info["time_out"] = end & ~fail & ~bad  # truncated, not terminal: PPO bootstraps these
        return end | fail | bad, info
