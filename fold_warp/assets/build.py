"""Write the built-in hands and objects to ``assets/`` (``fold-warp assets build``).

The files are text and deterministic, so a test can regenerate them and compare byte for byte:
``hands/<hand>_<side>.xml`` (MJCF with a floating wrist), ``objects/<obj>/<obj>.xml`` (MJCF, free
root + hinge), ``objects/<obj>/top.obj`` and ``bottom.obj`` (visual meshes, metres, canonical
frame), ``objects/<obj>/anchors.csv`` (256 anchors: x y z nx ny nz part, inward normals).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fold_warp.assets.hands import HANDS, build_hand_spec, get_design
from fold_warp.assets.objects import OBJECTS, PART_BOTTOM, PART_TOP, get_object

DEFAULT_ANCHORS = 256


def asset_files() -> dict:
    """Relative path -> file text of every generated asset."""
    files = {}
    for hand in sorted(HANDS):
        for side in ("left", "right"):
            spec, _ = build_hand_spec(get_design(hand), side)
            files[f"hands/{hand}_{side}.xml"] = spec.to_xml()
    for name in sorted(OBJECTS):
        obj = get_object(name)
        files[f"objects/{name}/{name}.xml"] = obj.build_spec().to_xml()
        for part, label in ((PART_TOP, "top"), (PART_BOTTOM, "bottom")):
            files[f"objects/{name}/{label}.obj"] = obj.part_mesh(part).export(file_type="obj", digits=6)
        a = obj.sample_anchors(DEFAULT_ANCHORS, seed=0)
        rows = np.concatenate([a.pos, a.normal, a.part[:, None]], axis=1)
        lines = ["# x y z nx ny nz part (m, inward unit normal, 0 = top, 1 = bottom)"]
        lines += [" ".join(f"{v:.7f}" for v in r[:6]) + f" {int(r[6])}" for r in rows]
        files[f"objects/{name}/anchors.csv"] = "\n".join(lines) + "\n"
    return files


def build_assets(out_dir: str | Path) -> list:
    """Write every generated asset under `out_dir`; returns the paths written."""
    out_dir = Path(out_dir)
    written = []
    for rel, text in asset_files().items():
        p = out_dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
        written.append(p)
    return written


def stale_assets(out_dir: str | Path) -> list:
    """Relative paths whose committed file differs from (or lacks) the generated one."""
    out_dir = Path(out_dir)
    return [rel for rel, text in asset_files().items()
            if not (out_dir / rel).is_file() or (out_dir / rel).read_text() != text]
