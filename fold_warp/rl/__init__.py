"""Learning: PPO, the imitator and residual policies, the table of training stages (``stages``), the
typed preset (``preset``), run folders (``checkpoint``) and the training runner (``runner``)."""

from fold_warp.rl.stages import STAGES

__all__ = ["train", "TrainConfig", "TrainError", "STAGES"]


def __getattr__(name):
    # the runner (torch, the environment) loads on first use, so `fold_warp.rl.stages` stays light to import
    if name in ("train", "TrainConfig"):
        from fold_warp.rl import runner

        return getattr(runner, name)
    if name == "TrainError":
        from fold_warp.errors import TrainError

        return TrainError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
