"""fold_warp: FoLD on MuJoCo-Warp.

Import costs are kept low: heavy modules (warp, mujoco_warp, torch) load on first use.
"""

__version__ = "0.1.0"

from fold_warp.errors import AssetError, FoldError, SimulationError  # noqa: F401


def _map_source_kernels() -> None:
    """In a source checkout used without installing (PYTHONPATH=.), map the top-level `kernels/`
    folder to `fold_warp.kernels`, as pyproject's package-dir mapping does for an install."""
    import importlib.util
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    src = here.parent / "kernels" / "__init__.py"
    if "fold_warp.kernels" in sys.modules or (here / "kernels").is_dir() or not src.is_file():
        return
    if importlib.util.find_spec("fold_warp.kernels") is not None:  # an installed mapping exists
        return
    spec = importlib.util.spec_from_file_location("fold_warp.kernels", src, submodule_search_locations=[str(src.parent)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fold_warp.kernels"] = mod
    spec.loader.exec_module(mod)


_map_source_kernels()
