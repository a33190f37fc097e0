"""`fold-warp train`: one training stage into a run folder, or the pipeline (imitator -> encoder ->
residual, each into ``<run_dir>/<stage>``) with the pipeline's resume rules."""

from __future__ import annotations

import logging
from pathlib import Path

PIPELINE = ("imitator", "encoder", "residual")

log = logging.getLogger(__name__)


def parse_overrides(items) -> dict:
    """``key=value`` strings (e.g. ``ppo.lr=1e-4``) -> {key: value}; the preset parses the values."""
    from fold_warp.errors import TrainError

    overrides = {}
    for kv in items:
        if "=" not in kv:
            raise TrainError(f"override {kv!r}: expected key=value (e.g. ppo.lr=1e-4)")
        k, v = kv.split("=", 1)
        overrides[k] = v
    return overrides


def train_stages(stage: str, run_dir, *, resume: bool = False, from_last_good: bool = False,
                 override_config: bool = False, progress: bool = True, distributed: bool = False,
                 **config) -> dict:
    """Train `stage` into `run_dir` and return its summary, or, for ``stage="pipeline"``, every stage
    of `PIPELINE` into ``run_dir/<stage>`` and return {stage: summary}. `config`: the other
    `TrainConfig` fields (hand, task, root, preset, format, device, seed, epochs, hand_mjcf, hand_spec,
    overrides). A single stage with `resume` and no checkpoint is an error (`train` says so); the
    pipeline with `resume` skips finished stages (`train` returns their summary after checking their
    settings), resumes interrupted ones and starts never-begun ones, and says which (``logging``, INFO).
    `distributed` applies to the PPO stages (the encoder trains in one process)."""
    from fold_warp.rl.run_folder import run_status
    from fold_warp.rl.setup import TrainConfig
    from fold_warp.train.runner import train

    pipeline = stage == "pipeline"
    results = {}
    for st in PIPELINE if pipeline else (stage,):
        st_dir = str(Path(run_dir) / st) if pipeline else str(run_dir)
        st_resume = resume
        if pipeline and resume and run_status(st_dir) == "empty":
            log.info(f"{st}: {st_dir} never started: starting it")
            st_resume = False
        cfg = TrainConfig(run_dir=st_dir, distributed=distributed and st != "encoder", **config)
        results[st] = train(st, cfg, resume=st_resume, progress=progress, from_last_good=from_last_good,
                            override_config=override_config)
    return results if pipeline else results[stage]
