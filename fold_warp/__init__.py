"""fold_warp: FoLD on MuJoCo-Warp.

Import costs are kept low: heavy modules (warp, mujoco_warp, torch) load on first use.
"""

__version__ = "0.1.0"

from fold_warp.errors import AssetError, FoldError, SimulationError  # noqa: F401
