"""EnvConfig: the settings of a FoldEnv (one docstring line per field), its modes and latent size."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from dataclasses import field as dc_field

from fold_warp.errors import SimulationError

MODES = ("imitator", "residual", "baseline")
"""imitator: the object follows the reference, the hands learn to track theirs (stage 1);
residual: the dynamic object under the VOC, the field latent in the observations (stage 2);
baseline: the dynamic object under the VOC, residual actions on the reference with no imitator
(DexMachina's and CHORD's control)."""
LATENT_DIM = 128
"""Default width of the field latent appended to the observations (EnvConfig.latent_dim)."""


@dataclass
class EnvConfig:
    mode: str = "residual"
    """One of MODES."""
    rewards: str = "fold"
    """The reward preset (a key of sim.rewards.REWARD_WEIGHTS); imitator mode always uses "imitator"."""
    wrist_scale: tuple = (0.1, 1.0)
    """Wrist offset per unit action: m (translation), rad (rotation)."""
    finger_action: str = "absolute"
    """Fingers: "absolute" over their actuator range (DexMachina) or "residual" on the reference finger
    targets at t+1 (CHORD)."""
    finger_scale: float = 0.15
    """Residual fingers: target offset per unit action (actuator units, rad for hinges)."""
    random_start: bool = False
    """Episodes start at a random reference frame instead of the first."""
    min_episode: int = 30
    """Shortest random-start episode (control steps before the clip end)."""
    early_termination: bool = True
    """End an episode when the object leaves the failure thresholds (never in imitator mode)."""
    term_pos: float = 0.15
    """Failure threshold on the root position error, m (the evaluation's)."""
    term_rot: float = 0.6981
    """Failure threshold on the root rotation error, rad (40 deg)."""
    task_termination: float = 0.0
    """DexMachina's rule: end an episode whose summed task reward falls below this x its steps (0.6 in
    DexMachina and the paper preset), checked every `task_check_every` steps; 0: off. With the early
    termination only (never in imitator mode or the evaluation)."""
    task_check_every: int = 5
    """Steps between the task-reward checks."""
    field: bool = True
    """Compute the force field every step (not in imitator mode)."""
    terminate_on_overflow: bool = True
    """End an episode whose contact/constraint buffers overflowed (evaluation keeps going; the
    overflow is still counted)."""
    auto_reset: bool = True
    """Reset finished worlds inside step (evaluation records the last frame as it is)."""
    nconmax: int = 128
    """Contacts per world (two hands grasping: 30-90)."""
    hands_away: bool = False
    """Diagnostics: hold the hands at their home pose (VOC-only tracking)."""
    latent_in_obs: bool | None = None
    """Append the field latent to the observations (None: residual mode only; True in another mode is
    the CHORD-style integration: the latent appended to that method's input)."""
    imitator_view: bool = False
    """Append the frozen imitator's view of the native observation after the latent: the object at its
    reference state, as stage 1 showed it (``observations``; the residual stages set it)."""
    latent_dim: int = LATENT_DIM
    """Width of the field latent (the trainer's preset latent_dim)."""
    imitation_points: str = "fingertips"
    """Hand-imitation term over "fingertips" (the paper) or all "keypoints"."""
    joint_ref_on: str = "achieved"
    """Joint-reference term on "achieved" joint positions (the paper) or commanded "targets"."""
    seed: int = 0
    """Seed of the env's random generator (start frames, VOC gains)."""
    world_offset: int = 0
    """Distributed: this process simulates worlds [offset, offset + nworld) of a global batch (its
    random draws are those of its worlds' global indices, ``env/draws.py``)."""
    cuda_graph: bool = True
    """On CUDA, capture the whole control step (torch and Warp work) as one CUDA graph after its first
    (eager) step and replay it (``env/step_graph.py``); off, or on the CPU, the step runs eagerly."""
    fused_rewards: bool = False
    """The reward stage as one Warp launch (``kernels/rewards.reward_terms``: the same terms as the torch
    stage, ``env/reward_terms.py``, within float32 rounding) instead of its 359 small torch ops; CHORD's
    terms (``rewards: chord``) stay in torch. Off until a GPU measures it (issue 26)."""
    field_config: dict = dc_field(default_factory=dict)
    """FieldConfig keyword arguments."""

    def to_dict(self):
        return asdict(self)

    def validate(self) -> None:
        """Raise SimulationError (one line) for a setting outside its choices."""
        from fold_warp.sim.rewards import REWARD_WEIGHTS

        if self.mode not in MODES:
            raise SimulationError(f"env mode {self.mode!r}: expected one of {MODES}")
        if self.rewards not in REWARD_WEIGHTS:
            raise SimulationError(f"env rewards {self.rewards!r}: expected one of {tuple(REWARD_WEIGHTS)}")
        if self.imitation_points not in ("fingertips", "keypoints"):
            raise SimulationError(f"imitation_points {self.imitation_points!r}: 'fingertips' or 'keypoints'")
        if self.finger_action not in ("absolute", "residual"):
            raise SimulationError(f"finger_action {self.finger_action!r}: 'absolute' or 'residual'")
        if not 0.0 <= self.task_termination <= 1.0 or self.task_check_every < 1:
            raise SimulationError(f"task_termination {self.task_termination} (a per-step task reward in [0, 1]) / "
                                  f"task_check_every {self.task_check_every} (>= 1 step)")
        if self.joint_ref_on not in ("achieved", "targets"):
            raise SimulationError(f"joint_ref_on {self.joint_ref_on!r}: 'achieved' or 'targets'")
