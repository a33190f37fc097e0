"""Where the project's data files live: the source checkout's folders, else the installed copies."""

from __future__ import annotations

from pathlib import Path

_REPO = Path(__file__).resolve().parent.parent


def configs_dir() -> Path:
    """`configs/` of the source checkout, or the copy installed as package data."""
    src = _REPO / "configs"
    if src.is_dir():
        return src
    from importlib.resources import files

    return Path(str(files("fold_warp.configs")))
