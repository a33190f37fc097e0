"""Learning: a run's inputs (``setup``: ``TrainConfig``, the scene/clip/reference of a run), PPO
(``ppo``: the algorithm; ``modules``: the networks; ``storage``: the rollout), the imitator and
residual policies (``policies``), the table of training stages (``stages``), the typed preset
(``preset``), a run's files (``checkpoint``), its folder (``run_folder``: lock, status, resume
checks) and its scalars (``logger``). The training loop that runs them is ``fold_warp.train``."""

from fold_warp.errors import TrainError
from fold_warp.rl.stages import STAGES

__all__ = ["TrainConfig", "TrainError", "STAGES"]


def __getattr__(name):
    # the setup (the preset, the environment's config) loads on first use, so `fold_warp.rl.stages` stays light
    if name == "TrainConfig":
        from fold_warp.rl.setup import TrainConfig

        return TrainConfig
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
