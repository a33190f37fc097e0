"""Learning: PPO, the imitator and residual policies, the training runner."""

from fold_warp.rl.runner import STAGES, TrainConfig, TrainError, train

__all__ = ["train", "TrainConfig", "TrainError", "STAGES"]
