"""fold_warp: FoLD on MuJoCo-Warp.

Import costs are kept low: heavy modules (warp, mujoco_warp, torch) load on first use.
The top-level ``kernels/`` folder is installed as ``fold_warp.kernels`` (pyproject's package-dir; an
editable install, ``pip install -e .``, maps it for a source checkout).
"""

__version__ = "0.1.0"

from fold_warp.errors import AssetError, FoldError, SimulationError  # noqa: F401

