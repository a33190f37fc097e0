"""Demonstrations: the Demo record, ARCTIC/DexMachina loaders, the synthetic generator, clips."""

from fold_warp.data.arctic import load_arctic, load_vtemplate
from fold_warp.data.demo import Demo, HandTrack
from fold_warp.data.dexmachina import load_dexmachina
from fold_warp.errors import DataError


def load_demo(root, seq: str, format: str = "arctic", **kw) -> Demo:
    """`format` 'arctic': `root` holds raw_seqs/ and meta/; 'dexmachina': `root` holds sNN/<seq>.npy."""
    from pathlib import Path

    if format == "arctic":
        return load_arctic(root, seq, **kw)
    if format == "dexmachina":
        sid, name = seq.split("/") if "/" in seq else ("", seq)
        return load_dexmachina(Path(root) / sid / f"{name}.npy", **kw)
    raise DataError(f"demo format {format!r}: expected 'arctic' or 'dexmachina'")


__all__ = ["Demo", "HandTrack", "load_arctic", "load_dexmachina", "load_demo", "load_vtemplate"]
