"""Demonstrations: the Demo record, ARCTIC/DexMachina loaders, the synthetic generator, clips."""

from fold_warp.assets.templates import load_vtemplate
from fold_warp.data.arctic import load_arctic
from fold_warp.data.demo import Demo, HandTrack
from fold_warp.data.dexmachina import load_dexmachina
from fold_warp.errors import DataError


def load_demo(root, seq: str, format: str | None = None, **kw) -> Demo:
    """`format` 'arctic': `root` holds raw_seqs/ and meta/; 'dexmachina': `root` holds
    processed/sNN/<seq>.npy or sNN/<seq>.npy (object models beside); None: detected from the folder."""
    from fold_warp.data.source import resolve_source

    if format is not None and format not in ("arctic", "dexmachina"):
        raise DataError(f"demo format {format!r}: expected 'arctic' or 'dexmachina'")
    return resolve_source(root, format, **kw).load_demo(seq)


__all__ = ["Demo", "HandTrack", "load_arctic", "load_dexmachina", "load_demo", "load_vtemplate"]
