"""ARCTIC object templates (``meta/object_vtemplates/<obj>/``): the part meshes of an object model.

The template folder is an object model's files (millimetres), read by the ARCTIC and DexMachina
demonstration loaders (`fold_warp.data`) and by the objects built from it
(`fold_warp.assets.demo_objects`); `check_millimetres` is the unit check of such files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fold_warp.errors import DataError


def load_vtemplate(folder: str | Path) -> dict:
    """Part meshes (metres, canonical frame) from an ARCTIC object template folder (mm files):
    ``mesh.obj`` + ``parts.json`` (per vertex, 0 = top = articulated), else ``top.obj``/``bottom.obj``."""
    import trimesh

    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"object template folder not found: {folder}")

    def read(p):
        try:
            m = trimesh.load(p, process=False, force="mesh")
        except Exception as e:  # noqa: BLE001
            raise DataError(f"cannot read mesh {p}: {e}") from e
        return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)

    mesh, parts_json = folder / "mesh.obj", folder / "parts.json"
    if mesh.exists() and parts_json.exists():
        v, f = read(mesh)
        try:
            parts = np.asarray(json.loads(parts_json.read_text()), dtype=np.int64).reshape(-1)
        except (ValueError, TypeError) as e:
            raise DataError(f"{parts_json}: expected a JSON list of per-vertex part ids (0 top, 1 bottom): {e}") from e
        if len(parts) != len(v):
            raise DataError(f"{parts_json}: {len(parts)} part ids for {len(v)} vertices of {mesh}")
        out = {}
        for pid, name in ((0, "top"), (1, "bottom")):
            keep = (parts[f] == pid).all(axis=1)
            used = np.unique(f[keep])
            remap = -np.ones(len(v), np.int64)
            remap[used] = np.arange(len(used))
            out[name] = (v[used], remap[f[keep]])
            if not len(used):
                raise DataError(f"{parts_json}: no vertex labelled {pid} ({name})")
    elif (folder / "top.obj").exists() and (folder / "bottom.obj").exists():
        out = {name: read(folder / f"{name}.obj") for name in ("top", "bottom")}
    else:
        raise DataError(f"object template {folder}: needs mesh.obj + parts.json, or top.obj + bottom.obj")
    for name, (v, f) in out.items():
        check_millimetres(f"object template {folder} ({name} part)", v)
        out[name] = (v / 1000.0, f)
    return out


def check_millimetres(what: str, x: np.ndarray, floor: float = 5.0) -> None:
    """A position array claimed to be in millimetres that never leaves +-`floor` is in metres."""
    m = float(np.abs(x).max()) if x.size else 0.0
    if 0.0 < m < floor:
        raise DataError(f"{what}: every value is within +-{floor} but this file stores millimetres; "
                        f"these look like metres (max {m:.4f})")
