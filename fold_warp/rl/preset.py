"""The training preset (``configs/train/<name>.yaml``) as typed sections, validated when loaded.

``Preset.load(name, overrides)`` reads the YAML (a name under ``configs/train/`` or a path), applies
``a.b=value`` overrides (values parsed as YAML; ``1e-4`` too, which YAML 1.1 reads as a string), and
checks every key and type: an unknown key or a wrong type is a one-line ``TrainError`` naming it.

Sections: ``ppo`` (``rl.ppo.PPOConfig``), ``encoder`` (``EncoderConfig``), ``field``
(``field.force_field.FieldConfig``: the online field and the encoder's offline dataset), ``voc``
(``sim.voc.VOCConfig``: the curriculum's gains and schedule), ``env`` (FoldEnv settings: any
``EnvConfig`` field but those each stage sets, ``ENV_STAGE_KEYS``), ``epochs`` (the budget per stage
budget key, ``rl.stages``), and the top-level settings below. ``latent_dim`` is the one width of the
field latent: the encoder's output, FoldEnv's latent columns and the residual policy's latent input.

A run's ``config.yaml`` records the whole preset (``Preset.to_dict``: every setting, defaults
included); ``Preset.from_record`` reads it back, and also reads the shorter record of runs started
before the preset was typed (the YAML and its overrides only, the latent width under ``encoder``).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import types
import typing
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path

from fold_warp.env import LATENT_DIM, EnvConfig
from fold_warp.errors import TrainError
from fold_warp.field.force_field import FieldConfig
from fold_warp.paths import configs_dir
from fold_warp.rl.checkpoint import read_yaml
from fold_warp.rl.ppo import PPOConfig
from fold_warp.rl.stages import STAGES, budget_keys
from fold_warp.sim.voc import VOCConfig

# EnvConfig fields a stage or the evaluation sets itself (rl.stages, eval.evaluate.eval_env): not preset keys
ENV_STAGE_KEYS = ("mode", "rewards", "random_start", "early_termination", "field", "terminate_on_overflow",
                  "auto_reset", "latent_in_obs", "latent_dim", "seed", "world_offset",
                  "field_config", "imitator_view")


@dataclass
class EncoderConfig:
    """The encoder stage: the offline field dataset and the field encoder's training. Its output width
    is ``Preset.latent_dim``."""

    samples_per_step: int = 4
    """Field samples per clip step in the offline dataset (perturbed states around the reference)."""
    batch: int = 256
    """Minibatch size (field samples)."""
    lr: float = 1e-3
    """Adam learning rate."""
    beta_w: float = 0.1
    """Weight of the generalized-force loss (the auxiliary head)."""
    beta_d: float = 0.1
    """Weight of the force-direction loss (1 - cos on active anchors)."""


@dataclass
class Preset:
    """Every setting of a training run but the run's inputs (``runner.TrainConfig``)."""

    ppo: PPOConfig = dc_field(default_factory=PPOConfig)
    """PPO and the policy network (``rl.ppo.PPOConfig``)."""
    epochs: dict = dc_field(default_factory=dict)
    """Epochs per stage budget key (``rl.stages.budget_keys``); null: the stage's default (by clip length:
    5000 / 10000 for clips of <= 200 / longer; the encoder 300). ``--epochs`` overrides it."""
    after_zero_epochs: int = 1500
    """Stages with a VOC stop this many epochs after it reached zero (the paper's e0 + 1500)."""
    forced_zero_epoch: int | None = None
    """The epoch the VOC is forced to zero; null: the paper's (4000, or 9000 for clips of > 200 frames)."""
    bc_warmstart_steps: int = 0
    """Behaviour-cloning steps of the actor on the reference actions before PPO (full policies only)."""
    bc_warmstart_stages: list = dc_field(default_factory=lambda: ["imitator"])
    """The stages that get the warm start."""
    selection_window: int = 30
    """Episodes (run entirely at zero assistance) whose mean return selects best.pt."""
    eval_every: int = 0
    """Epochs between zero-assistance probes of the current policy (eval/* scalars); 0: off."""
    checkpoint_every: int = 100
    """Epochs between checkpoints (latest.pt, epoch_NNNNNN.pt); the last epoch always has one."""
    residual_scale: float = 0.1
    """s in mu = clip(pi_imit, -1, 1) + s * pi_res (``rl.policies``)."""
    residual_init_log_std: float = 0.0
    """The residual Gaussian's initial log-std, before the scale s (0: sigma 1 on the residual, s = 0.1 on the
    action; rl_games' sigma initialisation)."""
    append_field_latent: bool = False
    """Stages with a latent switch (the baseline) also see the field latent: the CHORD-style integration."""
    tf32: bool = True
    """TF32 matmuls for the policy, critic and encoder on CUDA."""
    encoder_bf16: bool = False
    """The frozen field encoder's inference (the residual's latent, every control step) under bfloat16
    autocast on CUDA (``field.encoder.field_latent_fn``; ``benchmarks/bench_encoder.py`` measures it)."""
    latent_dim: int = LATENT_DIM
    """The field latent's width: the encoder's output, FoldEnv's latent columns, the residual policy's input."""
    control_hz: float = 60.0
    """The control rate of training and evaluation (Hz): the clip is resampled to it and one control step is
    that many physics steps of 1/120 s (60: 2, 20: 6; a whole number)."""
    motion_speed: float | None = None
    """The demonstration's playback speed (0.5: half speed, twice the control steps, reference velocities
    halved); null: the task's own (``motion_speed`` of ``configs/tasks/<task>.yaml``, else 1)."""
    encoder: EncoderConfig = dc_field(default_factory=EncoderConfig)
    """The encoder stage."""
    field: FieldConfig = dc_field(default_factory=FieldConfig)
    """The force field: the online field and the encoder's offline dataset (one contact threshold for both)."""
    voc: VOCConfig = dc_field(default_factory=VOCConfig)
    """The VOC curriculum's gains and schedule (stages with the VOC on)."""
    env: dict = dc_field(default_factory=dict)
    """FoldEnv settings (``EnvConfig`` fields but ``ENV_STAGE_KEYS``), e.g. imitation_points, nconmax."""

    @classmethod
    def load(cls, name: str, overrides: dict | None = None) -> "Preset":
        """The preset `name` (``configs/train/<name>.yaml`` or a YAML path) with `overrides`."""
        return cls.from_dict(apply_overrides(load_preset(name), overrides or {}), f"preset {name}")

    @classmethod
    def from_dict(cls, d: dict, where: str = "preset") -> "Preset":
        """Validate a preset mapping (missing keys: their defaults)."""
        return _parse(cls, d, "", where)

    @classmethod
    def from_record(cls, d: dict) -> "Preset":
        """The preset of a run's config.yaml, written by this version or before the preset was typed."""
        d = copy.deepcopy(d or {})
        enc = d.get("encoder")
        if isinstance(enc, dict) and "latent_dim" in enc and "latent_dim" not in d:  # the untyped record
            d["latent_dim"] = enc.pop("latent_dim")
        return cls.from_dict(d, "config.yaml preset")

    @classmethod
    def coerce(cls, p) -> "Preset":
        """A Preset as is; a mapping as a run's config.yaml preset (``from_record``)."""
        return p if isinstance(p, cls) else cls.from_record(p or {})

    def to_dict(self) -> dict:
        """Every setting as plain values (what config.yaml records)."""
        out = dataclasses.asdict(self)
        out["epochs"] = {k: self.epochs.get(k) for k in budget_keys()}
        return out

    def timed_task(self, task):
        """`task` (a ``data.tasks.Task``) at this preset's motion speed (null: as it is)."""
        return task if self.motion_speed is None else dataclasses.replace(task, motion_speed=self.motion_speed)

    def env_config(self, stage_env: dict | None = None, **settings) -> EnvConfig:
        """The ``EnvConfig`` of an environment under this preset: the defaults, then the preset's ``env``
        settings, then the stage's (`stage_env`, ``Stage.env``), then `settings` (what the trainer or the
        evaluation sets itself, ``ENV_STAGE_KEYS``), with the preset's latent width and field."""
        cfg = dataclasses.replace(EnvConfig(), **self.env)
        cfg = dataclasses.replace(cfg, **(stage_env or {}))
        return dataclasses.replace(cfg, latent_dim=self.latent_dim, field_config=dataclasses.asdict(self.field),
                                   **settings)

    def epochs_for(self, stage) -> int | None:
        """The preset's budget of `stage` (a ``stages.Stage``), None = by clip length."""
        e = self.epochs.get(stage.budget_key)
        return e if e is not None else stage.default_epochs


def load_preset(name: str) -> dict:
    """The preset file as written: ``configs/train/<name>.yaml``, or a YAML path."""
    p = Path(name) if str(name).endswith((".yaml", ".yml")) else configs_dir() / "train" / f"{name}.yaml"
    if not p.exists():
        raise TrainError(f"training preset not found: {p} (presets: "
                         f"{', '.join(x.stem for x in (configs_dir() / 'train').glob('*.yaml'))})")
    d = read_yaml(p)
    if d is not None and not isinstance(d, dict):
        raise TrainError(f"{p}: a training preset is a mapping of settings")
    return d or {}


def apply_overrides(cfg: dict, overrides: dict) -> dict:
    """`a.b=value` strings or a dict -> nested keys (YAML-parsed values) on a copy of `cfg`."""
    import yaml

    cfg = copy.deepcopy(cfg)
    for k, v in overrides.items():
        node = cfg
        keys = k.split(".")
        for i, kk in enumerate(keys[:-1]):
            node = node.setdefault(kk, {})
            if not isinstance(node, dict):
                raise TrainError(f"override {k}={v}: {'.'.join(keys[:i + 1])} is a setting, not a section")
        node[keys[-1]] = yaml.safe_load(v) if isinstance(v, str) else v
    return cfg


# ------------------------------------------------------------------ validation
def _env_keys() -> dict:
    hints = typing.get_type_hints(EnvConfig)
    return {f.name: hints.get(f.name) for f in dataclasses.fields(EnvConfig) if f.name not in ENV_STAGE_KEYS}


# keys the untyped preset had, now elsewhere (named in the error)
_MOVED = {"encoder.latent_dim": "latent_dim"}


def _unknown(where, key, known) -> TrainError:
    prefix, _, name = key.rpartition(".")
    if key in _MOVED:
        return TrainError(f"{where}: unknown key {key} (it is {_MOVED[key]} now)")
    if prefix == "env" and name in ENV_STAGE_KEYS:
        return TrainError(f"{where}: {key} is not a preset setting (each stage and the evaluation set it)")
    close = difflib.get_close_matches(name, list(known), n=1)
    hint = f"did you mean {prefix + '.' if prefix else ''}{close[0]}? " if close else ""
    return TrainError(f"{where}: unknown key {key} ({hint}known: {', '.join(known)})")


def _parse(cls, d, prefix: str, where: str):
    if not isinstance(d, dict):
        raise TrainError(f"{where}: {prefix.rstrip('.') or 'the preset'}: expected a mapping, got {d!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for k in d:
        if k not in names:
            raise _unknown(where, f"{prefix}{k}", names)
    kw = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if cls is Preset and k == "env":
            kw[k] = _parse_map(v, key, where, _env_keys())
        elif cls is Preset and k == "epochs":
            kw[k] = _parse_map(v, key, where, dict.fromkeys(budget_keys(), int | None))
        else:
            kw[k] = _coerce(v, hints[k], key, where)
    out = cls(**kw)
    if cls is Preset:
        bad = [s for s in out.bc_warmstart_stages if s not in STAGES]
        if bad:
            raise TrainError(f"{where}: bc_warmstart_stages: unknown stage {bad[0]!r} (stages: {', '.join(STAGES)})")
        if out.latent_dim < 1:
            raise TrainError(f"{where}: latent_dim: expected a positive width, got {out.latent_dim}")
        if out.motion_speed is not None and not out.motion_speed > 0:
            raise TrainError(f"{where}: motion_speed: expected a positive speed or null, got {out.motion_speed}")
        from fold_warp.errors import SimulationError
        from fold_warp.sim.scene import control_substeps

        try:
            control_substeps(out.control_hz)
        except SimulationError as e:
            raise TrainError(f"{where}: control_hz: {e}") from None
    return out


def _parse_map(d, prefix: str, where: str, known: dict) -> dict:
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise TrainError(f"{where}: {prefix}: expected a mapping, got {d!r}")
    out = {}
    for k, v in d.items():
        if k not in known:
            raise _unknown(where, f"{prefix}.{k}", known)
        out[k] = _coerce(v, known[k], f"{prefix}.{k}", where)
    return out


def _type_name(tp) -> str:
    if typing.get_origin(tp) in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    return {bool: "true/false", int: "an integer", float: "a number", str: "a string", tuple: "a list",
            list: "a list", dict: "a mapping", type(None): "null"}.get(tp, getattr(tp, "__name__", str(tp)))


def _coerce(v, tp, key: str, where: str):
    """`v` as type `tp` (a field annotation), or a TrainError naming `key`."""
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(tp)
        if v is None and type(None) in args:
            return None
        for a in args:
            if a is not type(None):
                try:
                    return _coerce(v, a, key, where)
                except TrainError:
                    pass
        raise TrainError(f"{where}: {key}: expected {_type_name(tp)}, got {v!r}")
    if dataclasses.is_dataclass(tp):
        return _parse(tp, v, key + ".", where)
    if tp is float and isinstance(v, str):  # YAML 1.1 reads 1e-4 (no dot) as a string
        try:
            v = float(v)
        except ValueError:
            pass
    base = origin or tp
    ok = {bool: lambda: isinstance(v, bool),
          int: lambda: isinstance(v, int) and not isinstance(v, bool),
          float: lambda: isinstance(v, (int, float)) and not isinstance(v, bool),
          str: lambda: isinstance(v, str),
          tuple: lambda: isinstance(v, (list, tuple)),
          list: lambda: isinstance(v, (list, tuple)),
          dict: lambda: isinstance(v, dict)}.get(base)
    if ok is None:  # an annotation without a check here: taken as given
        return v
    if not ok():
        raise TrainError(f"{where}: {key}: expected {_type_name(tp)}, got {v!r}")
    return float(v) if base is float else base(v) if base in (tuple, list) else v
