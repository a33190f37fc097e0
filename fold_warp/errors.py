"""Project exception types.

Every error raised on bad input names the file or argument, the field and what was expected, so a
researcher can fix the input without reading the source.
"""


class FoldError(Exception):
    """Base class of every error fold_warp raises on purpose."""


class AssetError(FoldError):
    """A hand, object or scene description is unknown, incomplete or inconsistent."""


class SimulationError(FoldError):
    """A simulator call got arrays of the wrong shape/dtype/device, or the state is unusable."""


class DataError(FoldError):
    """A demonstration, clip or reference file is missing, mis-shaped, non-finite or in the wrong units."""


class TrainError(FoldError):
    """A training run cannot start or continue (missing inputs, incompatible checkpoint)."""


class CheckpointError(TrainError):
    """A checkpoint is missing, truncated or not a training checkpoint."""


class RunLockedError(TrainError):
    """Another process is writing the run folder."""


class ConfigMismatchError(TrainError):
    """A resume asked for settings that differ from the run's saved config.yaml."""
