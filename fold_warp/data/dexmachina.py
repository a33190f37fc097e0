"""DexMachina's processed ARCTIC clips (``sNN/<obj>_use_NN.npy``, a pickled dict).

Read: ``world_coord`` joints.left/right (T, 21, 3) m and, when present, contact_links_left/right
(T, 16, 4): world xyz + part id (1 = top, 2 = bottom, 0 = none); ``params`` obj_trans (m),
obj_quat (wxyz; obj_rot axis-angle is used when obj_quat is absent), obj_arti (rad). DexMachina's
clips carry no meshes: the part meshes come from `object_dir` (DexMachina's object folder
``<obj>/``: ``{top,bottom}_watertight_tiny.obj`` in metres, or the meshes its URDF names), from
`vtemplate_dir` (an ARCTIC template folder) or, with neither, from the built-in object of the same
name. `fold_warp.data.source.DemoSource` passes `object_dir` (the folder beside the clips) and calls
this without one only where the built-in object may stand in (``builtin_object``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fold_warp.assets.templates import load_vtemplate
from fold_warp.data.arctic import contacts_world_to_part
from fold_warp.data.demo import (SIDES, Demo, HandTrack, check_array, check_metres, get_key, load_npy, need_file,
                                 wrist_frames_from_joints)
from fold_warp.errors import DataError


def load_dexmachina(path: str | Path, vtemplate_dir: str | Path | None = None, fps: float | None = None,
                    object_dir: str | Path | None = None) -> Demo:
    from scipy.spatial.transform import Rotation

    path = need_file(Path(path), "DexMachina clip")
    d = load_npy(path, "DexMachina clip", True)
    wc, params = get_key(d, "world_coord", path), get_key(d, "params", path)
    trans = check_array(f"{path} params[obj_trans]", get_key(params, "obj_trans", path), (None, 3))
    T = len(trans)
    check_metres(f"{path} params[obj_trans] (DexMachina stores metres)", trans)
    if "obj_quat" in params:
        quat = check_array(f"{path} params[obj_quat]", params["obj_quat"], (T, 4))
    else:
        aa = check_array(f"{path} params[obj_rot]", get_key(params, "obj_rot", path), (T, 3))
        xyzw = Rotation.from_rotvec(aa).as_quat()
        quat = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], 1)
    arti = check_array(f"{path} params[obj_arti]", get_key(params, "obj_arti", path), (None,)).reshape(-1)
    if len(arti) != T:
        raise DataError(f"{path}: obj_arti has {len(arti)} frames, obj_trans has {T}")
    hands = {}
    for side in SIDES:
        j = check_array(f"{path} world_coord[joints.{side}]", get_key(wc, f"joints.{side}", path), (None, 21, 3))
        if len(j) != T:
            raise DataError(f"{path}: joints.{side} has {len(j)} frames, obj_trans has {T}")
        hands[side] = HandTrack(wrist_pos=j[:, 0].copy(), wrist_rot=wrist_frames_from_joints(j), joints=j)
    obj_name = str(params.get("obj_name") or path.stem.split("_")[0])
    if object_dir is not None:
        parts = _object_dir_parts(Path(object_dir))
    elif vtemplate_dir is not None:
        parts = load_vtemplate(vtemplate_dir)
    else:
        from fold_warp.assets.objects import OBJECTS, PART_BOTTOM, PART_TOP

        if obj_name not in OBJECTS:
            raise DataError(f"{path}: object {obj_name!r} is not built in; pass vtemplate_dir (an ARCTIC "
                            "meta/object_vtemplates/<obj> folder) for its part meshes")
        from fold_warp.assets.objects import get_object

        o = get_object(obj_name)
        parts = {n: (np.asarray(o.part_mesh(p).vertices), np.asarray(o.part_mesh(p).faces))
                 for n, p in (("top", PART_TOP), ("bottom", PART_BOTTOM))}
    sid = path.parent.name
    demo = Demo(name=f"{sid}/{path.stem}", object_name=obj_name, object_pos=trans, object_quat=quat,
                articulation=arti, fps=float(fps or params.get("fps", 30.0)), hands=hands, parts=parts,
                source=str(path), frame_range=(0, T))
    for side in SIDES:
        key = f"contact_links_{side}"
        if key in wc:
            c = np.array(check_array(f"{path} world_coord[{key}]", wc[key], (T, 16, 4)))
            pid = c[..., 3]
            if not np.isin(pid, (0, 1, 2)).all():
                raise DataError(f"{path} world_coord[{key}]: part ids must be 0 (none), 1 (top), 2 (bottom)")
            c[..., 3] = np.where(pid == 1, 0, np.where(pid == 2, 1, -1))
            demo.hands[side].contact_links = contacts_world_to_part(demo, c, f"{path} {key}")
    demo.validate()
    return demo


def _object_dir_parts(folder: Path) -> dict:
    """Part meshes (metres, object frame) of a DexMachina object folder."""
    from fold_warp.assets.demo_objects import dexmachina_part_meshes
    from fold_warp.assets.objects import PART_BOTTOM, PART_TOP
    from fold_warp.errors import AssetError

    try:
        _, meshes = dexmachina_part_meshes(folder)
    except AssetError as e:
        raise DataError(str(e)) from e
    return {name: meshes[part][1:] for name, part in (("top", PART_TOP), ("bottom", PART_BOTTOM))}
