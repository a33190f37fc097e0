"""A hand x task x method grid of training runs, resumable, then evaluation and the report.

Cells run sequentially in this process, or with ``parallel=K`` as K subprocesses at a time, each on
its own GPU (CUDA_VISIBLE_DEVICES round-robin over `gpus`). Finished stages (summary.json) are
skipped; interrupted ones resume from their latest checkpoint. Layout:
``<run_root>/<hand>/<task>/<stage>`` (imitator, encoder, residual, baseline, chord, chord-fold, ...).
A grid's methods are ``rl.stages.METHODS`` (fold, dexmachina, the ablations, chord, chord-fold), all
under one preset: ``configs/sweeps/paper.yaml`` is the DexMachina comparison, ``chord.yaml`` the CHORD
comparison (its own sequences and the ``chord`` preset).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

from fold_warp.errors import TrainError
from fold_warp.rl.preset import Preset
from fold_warp.rl.setup import TrainConfig
from fold_warp.rl.stages import METHODS, STAGES
from fold_warp.train.runner import train

log = logging.getLogger(__name__)

# a cell's process: the library's messages on its stderr at the parent's level (the CLI's --quiet / --verbose)
_LOGGING = ("import logging; _h = logging.StreamHandler(); _h.setFormatter(logging.Formatter('%(message)s')); "
            "logging.getLogger('fold_warp').addHandler(_h); logging.getLogger('fold_warp').setLevel({level}); ")


def load_grid(path) -> dict:
    import yaml

    p = Path(path)
    if not p.exists():
        raise TrainError(f"sweep grid not found: {p}")
    g = yaml.safe_load(p.read_text()) or {}
    for k in ("hands", "tasks", "methods"):
        if not g.get(k):
            raise TrainError(f"{p}: needs a non-empty list `{k}`")
    bad = [m for m in g["methods"] if m not in METHODS]
    if bad:
        raise TrainError(f"{p}: unknown methods {bad}; expected {sorted(METHODS)}")
    return g


def cell_stages(grid) -> list:
    """Every stage the grid's methods train, in order: each method's stage after the stages it reads
    (``Stage.chain`` under the grid's preset)."""
    preset = Preset.load(grid.get("preset", "quickstart"), dict(grid.get("overrides") or {}))
    out = []
    for m in grid["methods"]:
        for st in METHODS[m].chain(preset):
            if st not in out:
                out.append(st)
    return out


def run_cell(hand, task, stages, grid, root, device, seed=0) -> dict:
    base = Path(grid.get("run_root", "runs/sweep")) / hand / task
    res = {}
    for st in stages:
        run = base / st
        if (run / "summary.json").exists():
            res[st] = "done"
            continue
        resume = (run / "checkpoints" / "latest.pt").exists()
        if run.exists() and (STAGES[st].trainer != "ppo" or (run / "config.yaml").exists() and not resume):
            import shutil

            shutil.rmtree(run)  # unfinished and never checkpointed (the encoder keeps no checkpoints): start again
        cfg = TrainConfig(hand=hand, task=task, root=str(root), run_dir=str(run), preset=grid.get("preset", "quickstart"),
                          device=device, seed=seed, epochs=grid.get("epochs"), overrides=dict(grid.get("overrides", {})),
                          format=grid.get("format") or "", builtin_object=bool(grid.get("builtin_object", False)))
        train(st, cfg, resume=resume, progress=False)
        res[st] = "trained"
    return res


def sweep(grid_path, root, device=None, parallel: int = 1, gpus=None, evaluate: bool = True, report_dir=None,
          builtin_object: bool = False) -> dict:
    """Train the grid's cells (finished stages skipped, interrupted ones resumed), then evaluate and report.
    A task whose clip or object model the demo root lacks is skipped, one warning each (``logging``), before
    anything trains (``data.source.unavailable``); `builtin_object` (or the grid's ``builtin_object``)
    takes the built-in object where the root has no model of it."""
    from fold_warp.data.source import unavailable

    grid = load_grid(grid_path)
    if builtin_object:
        grid["builtin_object"] = True
    stages = cell_stages(grid)
    gone = unavailable(grid["tasks"], root, grid.get("format") or None, bool(grid.get("builtin_object", False)))
    for t, why in gone.items():
        log.warning(f"sweep: skipping {t}: {why}")
    status = {f"{h}/{t}": f"missing: {gone[t]}" for h in grid["hands"] for t in grid["tasks"] if t in gone}
    cells = [(h, t) for h in grid["hands"] for t in grid["tasks"] if t not in gone]
    if parallel <= 1:
        for h, t in cells:
            status[f"{h}/{t}"] = run_cell(h, t, stages, grid, root, device)
    else:
        gpus = gpus or [str(i) for i in range(parallel)]
        procs = []
        for i, (h, t) in enumerate(cells):
            env = dict(os.environ, CUDA_VISIBLE_DEVICES=gpus[i % len(gpus)])
            code = (_LOGGING.format(level=logging.getLogger("fold_warp").getEffectiveLevel()) +
                    "import sys, json; from fold_warp.train.sweep import load_grid, run_cell, cell_stages; "
                    f"g = load_grid({str(grid_path)!r}); g['builtin_object'] = {bool(grid.get('builtin_object'))!r}; "
                    f"print(json.dumps(run_cell({h!r}, {t!r}, cell_stages(g), g, {str(root)!r}, "
                    f"{device!r})))")
            procs.append(((h, t), subprocess.Popen([sys.executable, "-c", code], env=env)))
            if len(procs) >= parallel:
                (hh, tt), p = procs.pop(0)
                status[f"{hh}/{tt}"] = "ok" if p.wait() == 0 else f"failed ({p.returncode})"
        for (hh, tt), p in procs:
            status[f"{hh}/{tt}"] = "ok" if p.wait() == 0 else f"failed ({p.returncode})"
    out = {"cells": status}
    if evaluate:
        from fold_warp.eval.evaluate import evaluate as run_eval
        from fold_warp.eval.report import report

        runs = []
        base = Path(grid.get("run_root", "runs/sweep"))
        for h, t in cells:
            for m in grid["methods"]:
                run = base / h / t / METHODS[m].name
                if (run / "summary.json").exists():
                    if not (run / "eval.json").exists():
                        run_eval(run, 1, device)
                    runs.append(run)
        if runs:
            out["report"] = report(runs, report_dir or base / "report")["report"]
    return out
