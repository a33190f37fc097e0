"""A training run's inputs, shared by training (``train.runner``), evaluation (``eval.evaluate``) and the
exports (``export``): its settings (``TrainConfig``, recorded in config.yaml's ``train``), the run's
config.yaml read back (``read_run_config``), and the scene, clip and reference it trains and is
evaluated on (``setup_run``: the task's clip at the preset's control rate and motion speed, retargeted
once into ``<run_dir>/../cache``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from fold_warp.errors import TrainError
from fold_warp.rl.preset import Preset


@dataclass
class TrainConfig:
    hand: str = "allegro"
    task: str = "box-30-230-s01-use_01"
    root: str = ""
    run_dir: str = "runs/fold"
    preset: str = "quickstart"
    device: str | None = None
    seed: int = 0
    epochs: int | None = None  # None: the preset's budget for the stage
    imitator_run: str | None = None  # residual: the stage-1 run folder (default: <run_dir>/../imitator)
    encoder_run: str | None = None  # residual: the encoder run folder (default: <run_dir>/../encoder)
    overrides: dict = field(default_factory=dict)
    distributed: bool = False  # torchrun: one process per GPU (gloo on CPU), see fold_warp.rl.distributed
    format: str = ""  # demo format ('arctic', 'dexmachina'); empty: the task YAML's, else detected from root
    hand_mjcf: str = ""  # a user's right hand (MJCF or URDF) instead of the built-in `hand`
    hand_spec: str = ""  # its YAML (root_body, fingertips, keypoints, wrist_joints; see assets.hands)
    builtin_object: bool = False  # the built-in object where the demo root has no model of it (else an error)


def setup_run(config: TrainConfig, stage: str, preset=None):
    """(scene, clip, reference) of the run: the clip at `preset`'s control rate and motion speed (a
    Preset or a config.yaml preset mapping; None: the defaults, 60 Hz at the task's speed)."""
    from fold_warp.data.tasks import load_task
    from fold_warp.retarget import cached_retarget
    from fold_warp.sim.scene import load_task_scene

    preset = Preset.coerce(preset)
    task = preset.timed_task(load_task(config.task))
    if not (config.root or task.root):
        raise TrainError("training needs --root: a demo root (ARCTIC layout or DexMachina folder; `fold-warp demo "
                         "synth` makes one), or a task YAML naming one (root:)")
    if bool(config.hand_mjcf) != bool(config.hand_spec):
        raise TrainError("a user hand needs both --hand-mjcf (the model) and --hand-spec (its YAML)")
    clip, scene = load_task_scene(task, config.root or None, config.format or None, config.hand,
                                  rate_hz=preset.control_hz, hand_mjcf=config.hand_mjcf or None,
                                  hand_spec=config.hand_spec or None, builtin_object=config.builtin_object)
    cache = Path(config.run_dir).parent / "cache"
    ref = cached_retarget(scene, clip, cache)
    return scene, clip, ref


def read_run_config(run) -> dict:
    """A training run's config.yaml (stage, ``train``: the TrainConfig fields, ``preset``); a folder
    without one is a TrainError."""
    import yaml

    p = Path(run) / "config.yaml"
    if not p.exists():
        raise TrainError(f"{run}: not a training run (no config.yaml)")
    return yaml.safe_load(p.read_text())
