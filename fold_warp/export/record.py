"""A run's evaluation record (``eval_frames.npz``, written by `fold-warp evaluate`) and the scene it
was recorded in, rebuilt from the run's ``config.yaml``: the input of the exporters (USD, video)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fold_warp.errors import FoldError


def load_eval_record(run_dir) -> dict:
    """Every array of ``run_dir/eval_frames.npz``: the rollout (W worlds x T frames): body poses
    `xpos`/`xquat`, object `pos`/`quat`/`alpha`, `ctrl`, the field's `anchors`/`forces` (world
    frame)/`mask` where the run has a field; per-frame errors (`pos_err_m`, `rot_err_deg`,
    `joint_err_deg`, `contact`, `hand_<key>`); the reference `ref_pos`/`ref_quat`/`ref_alpha` (T);
    `rate_hz`. A missing or unreadable record is a one-line FoldError naming the command to run."""
    run = Path(run_dir)
    rec = run / "eval_frames.npz"
    if not rec.exists():
        raise FoldError(f"{run}: no evaluation record (eval_frames.npz); run `fold-warp evaluate --run-dir {run}` "
                        "first")
    try:
        with np.load(rec) as z:
            arr = {k: z[k] for k in z.files}
        _ = arr["xpos"].shape[1]  # a record without the rollout is unreadable too
    except Exception as e:  # noqa: BLE001 - any unreadable record is reported the same way
        raise FoldError(f"{rec}: not a readable evaluation record ({' '.join(str(e).split())}); "
                        f"run `fold-warp evaluate --run-dir {run}` again") from None
    return arr


def run_scene(run_dir):
    """The scene of a training run, rebuilt from its config.yaml (hand, task, demo source)."""
    from fold_warp.rl.setup import TrainConfig, read_run_config, setup_run

    cfg = read_run_config(Path(run_dir))
    scene, _, _ = setup_run(TrainConfig(**cfg["train"]), cfg["stage"], cfg.get("preset"))
    return scene


def rollout_bodies(scene) -> list:
    """The bodies an evaluation rollout moves: both hands' and both object parts', sorted."""
    return sorted({int(b) for s in ("left", "right") for b in scene.hands[s].bodies}
                  | {scene.obj_bodies["bottom"], scene.obj_bodies["top"]})
