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


def writable_folder(path) -> tuple:
    """(nearest existing ancestor folder of `path`, None) when a file can be created there, probed
    with a temporary file that is removed again; (folder, reason) when it cannot."""
    import os
    import tempfile

    folder = Path(path)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        return folder, f"{folder} is not a folder"
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".fold_warp_write_test_")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        return folder, f"the folder {folder} is not writable ({e.strerror or e})"
    return folder, None
