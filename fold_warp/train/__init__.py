"""Training orchestration, above the evaluation: the runner (``train``: one stage into a run folder),
an epoch around the PPO update (``epoch``: rollout, record, scalars, the zero-assistance probe, which
calls ``eval``), the train command's stages and resume rules (``pipeline``) and the hand x task x
method grid (``sweep``). The pieces they run are ``rl``'s (setup, PPO, policies, stages, preset, run
folders) and ``eval``'s."""

__all__ = ["train", "TrainConfig"]


def __getattr__(name):
    # the runner (torch, the environment) loads on first use, so `fold_warp.train.pipeline` stays light to import
    if name == "train":
        from fold_warp.train.runner import train

        return train
    if name == "TrainConfig":
        from fold_warp.rl.setup import TrainConfig

        return TrainConfig
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
