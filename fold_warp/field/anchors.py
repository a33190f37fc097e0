"""Host-side tables the field kernels need: the hands' collision geometry and anchor neighbours."""

from __future__ import annotations

import mujoco
import numpy as np

from fold_warp.errors import AssetError
from fold_warp.kernels.types import GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_MESH, GEOM_SPHERE

SUPPORTED = {GEOM_SPHERE: "sphere", GEOM_CAPSULE: "capsule", GEOM_ELLIPSOID: "ellipsoid",
             GEOM_CYLINDER: "cylinder", GEOM_BOX: "box", GEOM_MESH: "mesh"}  # what the contact map's SDF handles


def hand_geometry(scene, max_planes: int = 64) -> dict:
    """Collision geoms of both hands: ids, MuJoCo types, sizes, and for convex meshes the face planes
    of their hull in the geom frame (n . p <= d), as NumPy arrays."""
    from scipy.spatial import ConvexHull

    m = scene.model
    geoms = [int(g) for side in ("left", "right") for g in scene.hands[side].geoms
             if m.geom_contype[g] or m.geom_conaffinity[g]]
    bad = [g for g in geoms if int(m.geom_type[g]) not in SUPPORTED]
    if bad:
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in bad]
        raise AssetError(f"contact map: hand geoms {names} have unsupported types; use primitives or convex meshes")
    planes = np.zeros((len(geoms), max_planes, 4), np.float32)
    nplane = np.zeros(len(geoms), np.int32)
    for i, g in enumerate(geoms):
        if int(m.geom_type[g]) != GEOM_MESH:
            continue
        mid = int(m.geom_dataid[g])
        v = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
        hull = ConvexHull(v)
        eq = np.unique(np.round(hull.equations, 9), axis=0)  # (F, 4): n . p + offset <= 0
        if len(eq) > max_planes:  # keep the planes that bound the hull most tightly in all directions
            eq = eq[np.linspace(0, len(eq) - 1, max_planes).astype(int)]
        planes[i, :len(eq), :3] = eq[:, :3]
        planes[i, :len(eq), 3] = -eq[:, 3]
        nplane[i] = len(eq)
    return {"geom": np.asarray(geoms, np.int32), "type": m.geom_type[geoms].astype(np.int32),
            "size": m.geom_size[geoms].astype(np.float32), "nplane": nplane, "planes": planes}


def neighbours(anchors, radius: float, k_max: int = 8) -> np.ndarray:
    """(N, k_max) indices of the anchors of the same part within `radius` (canonical frame), -1 padded."""
    from scipy.spatial import cKDTree

    out = -np.ones((len(anchors), k_max), np.int32)
    for part in np.unique(anchors.part):
        idx = np.flatnonzero(anchors.part == part)
        tree = cKDTree(anchors.pos[idx])
        for row, i in enumerate(idx):
            d, j = tree.query(anchors.pos[i], k=min(k_max + 1, len(idx)), distance_upper_bound=radius)
            j = [idx[jj] for dd, jj in zip(np.atleast_1d(d), np.atleast_1d(j)) if np.isfinite(dd) and idx[jj] != i]
            out[i, :len(j[:k_max])] = j[:k_max]
    return out
