"""The training stages: one row each, read by the trainer (``train.runner``), the evaluation
(``eval.evaluate``), the trajectory export, the sweep and the CLI.

A row says what a stage trains and in which environment: the trainer (PPO in ``FoldEnv``, or the
offline field encoder), FoldEnv's mode and reward set, whether the online force field runs, whether
the VOC curriculum assists, where the observation's field-latent columns come from, the policy kind,
and which ``epochs.<key>`` of the preset is its budget. What a stage needs from other runs follows
from the row (``Stage.inputs``): a ``residual`` policy wraps the stage-1 imitator's run, an
``encoder`` latent reads the encoder run's ``encoder.pt``.

Adding a stage is one row in ``_ROWS`` (its mode, reward set and policy kind must exist: FoldEnv's
modes and ``sim.rewards.REWARD_WEIGHTS``, ``POLICIES``); its budget is then ``epochs.<name>`` (a row's
budget key is a preset key). The CHORD rows are such rows: CHORD's rewards and its residual control
on the reference wrist and finger targets, no imitator (``chord``), then the same with the field
latent (``chord-fold``, which reads the encoder run).
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field

TRAINERS = ("ppo", "encoder")
LATENTS = ("none", "zeros", "encoder")
POLICIES = ("actor_critic", "residual")
REPLAYS = ("imitator", "reference")


@dataclass(frozen=True)
class Stage:
    name: str
    trainer: str = "ppo"
    """"ppo": a policy trained in FoldEnv; "encoder": the offline field dataset and field encoder."""
    mode: str | None = None
    """FoldEnv mode: "imitator" (the object follows the reference), "residual" or "baseline" (the object is
    dynamic); None for the encoder (no environment). The zero-assistance evaluation uses the same mode."""
    rewards: str = "fold"
    """The reward set (``sim.rewards.REWARD_WEIGHTS``; imitator mode always uses "imitator")."""
    field: bool = False
    """The online force field runs in the environment (and its contact maps are logged)."""
    voc: bool = False
    """The VOC curriculum assists, decaying to zero; off: zero assistance from the first epoch (and the
    whole budget, no stop after the VOC reached zero)."""
    latent: str = "none"
    """The observation's field-latent columns (``preset.latent_dim`` wide): "none"; "zeros" (present, so the
    residual layout holds, but never filled); "encoder" (the frozen field encoder on the online field)."""
    latent_switch: bool = False
    """``preset.append_field_latent`` turns latent "none" into "encoder" (the CHORD-style integration of the
    field latent into another method's input)."""
    env: dict = dc_field(default_factory=dict)
    """Further EnvConfig settings of the stage's environments, training and evaluation alike (e.g. the
    action mapping); they take precedence over the preset's ``env``."""
    policy: str = "actor_critic"
    """"actor_critic" (a full policy; the behaviour-cloning warm start applies to it) or "residual" (the
    frozen stage-1 imitator plus a residual actor on the native observation and the latent)."""
    budget: str = ""
    """The preset's ``epochs.<budget>`` for this stage; "" = its name."""
    default_epochs: int | None = None
    """The budget when ``epochs.<budget>`` is null: this, or None = by clip length (``sim.voc.max_epochs``)."""
    method: str | None = None
    """Its name as a sweep method (None: trained only as the input of other stages)."""
    replay: str = "imitator"
    """The evaluation's replay row: "imitator" (the frozen stage-1 imitator's deterministic actions on the
    dynamic object, residual mode) or "reference" (the actions that command the reference exactly,
    ``FoldEnv.reference_action``, in the stage's own environment: for residual fingers the zero action)."""

    def __post_init__(self):
        bad = [(k, v, ok) for k, v, ok in (("trainer", self.trainer, TRAINERS), ("latent", self.latent, LATENTS),
                                           ("policy", self.policy, POLICIES), ("replay", self.replay, REPLAYS))
               if v not in ok]
        if bad:
            k, v, ok = bad[0]
            raise ValueError(f"stage {self.name}: {k} {v!r}, expected one of {ok}")
        if self.trainer == "ppo" and self.mode is None:
            raise ValueError(f"stage {self.name}: a PPO stage needs a FoldEnv mode")
        if (self.latent == "encoder" or self.latent_switch) and not self.field:
            raise ValueError(f"stage {self.name}: the encoder latent reads the online field (field=True)")
        if self.policy == "residual" and self.latent == "none":
            raise ValueError(f"stage {self.name}: a residual policy splits the observation at the latent columns "
                             f"(latent 'zeros' or 'encoder')")

    @property
    def budget_key(self) -> str:
        return self.budget or self.name

    @property
    def probe_mode(self) -> str | None:
        """The mode of the learning curve's zero-assistance probe: the imitator is probed on the dynamic
        object (what stage 2 starts from), every other stage in its own mode."""
        return "baseline" if self.mode == "imitator" else self.mode

    def latent_source(self, preset) -> str:
        """"none", "zeros" or "encoder" for this stage under `preset` (see ``latent_switch``)."""
        if self.latent_switch and self.latent == "none" and preset.append_field_latent:
            return "encoder"
        return self.latent

    def inputs(self, preset) -> tuple:
        """The stages whose runs this one reads, in training order ("imitator", "encoder")."""
        return (("imitator",) if self.policy == "residual" else ()) + \
            (("encoder",) if self.latent_source(preset) == "encoder" else ())

    def chain(self, preset) -> tuple:
        """Every stage a fresh run of this one needs, in order, itself last."""
        return self.inputs(preset) + (self.name,)


CHORD_ENV = {"finger_action": "residual", "wrist_scale": (0.05, 0.15), "finger_scale": 0.15}
"""CHORD's control (its residual actions on the reference wrist and finger targets at t+1): wrist
offsets of 0.05 m / 0.15 rad and finger offsets of 0.15 (actuator units) per unit action."""

RESIDUAL_ENV = {"imitator_view": True}
"""The residual stages' environment: the frozen imitator reads its own view of the native observation
(the object at its reference state, as in stage 1; ``env.observations``)."""

_ROWS = (
    Stage("imitator", mode="imitator"),
    Stage("encoder", trainer="encoder", default_epochs=300),
    Stage("residual", mode="residual", field=True, voc=True, latent="encoder", policy="residual", method="fold",
          env=dict(RESIDUAL_ENV)),
    Stage("baseline", mode="baseline", rewards="dexmachina", field=True, voc=True, latent_switch=True,
          method="dexmachina"),
    Stage("residual-novoc", mode="residual", field=True, voc=False, latent="encoder", policy="residual",
          budget="residual", method="residual-novoc", env=dict(RESIDUAL_ENV)),
    Stage("residual-nofield", mode="residual", field=False, voc=True, latent="zeros", policy="residual",
          budget="residual", method="residual-nofield", env=dict(RESIDUAL_ENV)),
    Stage("chord", mode="baseline", rewards="chord", voc=True, method="chord", replay="reference",
          env=dict(CHORD_ENV)),
    Stage("chord-fold", mode="baseline", rewards="chord", field=True, voc=True, latent="encoder", method="chord-fold",
          replay="reference", env=dict(CHORD_ENV)),
)

STAGES = {s.name: s for s in _ROWS}
"""Stage name -> row, in training order."""

METHODS = {s.method: s for s in _ROWS if s.method}
"""Sweep method name -> the stage whose run it evaluates."""


def get_stage(name: str) -> Stage:
    """The row of stage `name`; an unknown name is a TrainError listing the stages."""
    if name not in STAGES:
        from fold_warp.errors import TrainError

        raise TrainError(f"stage {name!r}: expected one of {', '.join(STAGES)}")
    return STAGES[name]


def budget_keys() -> tuple:
    """The preset's ``epochs`` keys: every stage's budget key, in table order."""
    return tuple(dict.fromkeys(s.budget_key for s in STAGES.values()))
