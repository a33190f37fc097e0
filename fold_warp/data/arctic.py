"""ARCTIC loaders: raw sequences (object + MANO parameters), processed world joints (the object
templates are read by `fold_warp.assets.templates`).

No ARCTIC or MANO file ships with fold_warp; point these at your own copy of the dataset (or at
the output of ``fold-warp demo synth``, which writes the same layout).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from fold_warp.assets.templates import check_millimetres, load_vtemplate
from fold_warp.data.demo import (SIDES, Demo, HandTrack, check_array, get_key, load_npy, need_file,
                                 wrist_frames_from_joints)
from fold_warp.errors import DataError

# Our wrist frame = R(MANO global orientation) @ MANO_TO_HAND[side]: the hand-frame axes (x thumb,
# y, z fingers) expressed in the MANO template frame, assumed fingers along +x (right) / -x (left),
# thumb along +z. Processed joints give exact frames and take precedence.
MANO_TO_HAND = {
    "right": np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]),
    "left": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
}
# MANO vertex ids of the five fingertips (thumb, index, middle, ring, pinky), as ARCTIC uses them
MANO_TIP_VERTICES = (745, 317, 444, 556, 673)


def parse_sequence(seq: str):
    """'s01/box_use_01' -> ('s01', 'box', 'use', 1)."""
    try:
        sid, rest = seq.split("/")
        obj, kind, num = rest.rsplit("_", 2)
        if not (sid.startswith("s") and kind in ("use", "grab")):
            raise ValueError
        return sid, obj, kind, int(num)
    except ValueError:
        raise DataError(f"sequence {seq!r}: expected 'sNN/<object>_<use|grab>_NN', e.g. 's01/box_use_01'") from None


def load_arctic(root: str | Path, seq: str, mano_dir: str | Path | None = None,
                processed_dir: str | Path | None = None) -> Demo:
    """An ARCTIC sequence ('s01/box_use_01') under `root` (the folder holding raw_seqs/ and meta/).

    Finger keypoints come from `processed_dir` (ARCTIC's processed/seqs; ``root/processed/seqs`` is
    used when it exists and none is given), else from the MANO parameters through the user's MANO
    model files in `mano_dir` (needs the optional `smplx` package); with neither, only the wrist
    frames are loaded and the Demo says so.
    """
    from scipy.spatial.transform import Rotation

    root = Path(root)
    if not root.is_dir():
        raise DataError(f"ARCTIC root folder not found: {root}")
    sid, obj_name, _, _ = parse_sequence(seq)
    name = seq.split("/")[1]
    obj_path = need_file(root / "raw_seqs" / sid / f"{name}.object.npy", f"ARCTIC sequence {seq}")
    arr = check_array(f"{obj_path}", load_npy(obj_path, f"ARCTIC sequence {seq}", False), (None, 7))
    T = len(arr)
    check_millimetres(f"{obj_path} (translation, columns 4-6)", arr[:, 4:7])
    alpha = arr[:, 0]
    xyzw = Rotation.from_rotvec(arr[:, 1:4]).as_quat()
    quat = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], 1)
    pos = arr[:, 4:7] / 1000.0

    mano_path = need_file(root / "raw_seqs" / sid / f"{name}.mano.npy", f"ARCTIC sequence {seq}")
    mano = load_npy(mano_path, f"ARCTIC sequence {seq}", True)
    hands, notes = {}, []
    for side in SIDES:
        h = get_key(mano, side, mano_path)
        rot = check_array(f"{mano_path} [{side}][rot]", get_key(h, "rot", mano_path), (T, 3))
        trans = check_array(f"{mano_path} [{side}][trans]", get_key(h, "trans", mano_path), (T, 3))
        hands[side] = HandTrack(wrist_pos=trans, wrist_rot=Rotation.from_rotvec(rot).as_matrix() @ MANO_TO_HAND[side])

    if processed_dir is None and (root / "processed" / "seqs").is_dir():
        processed_dir = root / "processed" / "seqs"
    world_contacts = {}
    if processed_dir is not None:
        ppath = need_file(Path(processed_dir) / sid / f"{name}.npy", f"processed joints of {seq}")
        proc = load_npy(ppath, f"processed joints of {seq}", True)
        wc = get_key(proc, "world_coord", ppath)
        for side in SIDES:
            j = check_array(f"{ppath} world_coord[joints.{side}]", get_key(wc, f"joints.{side}", ppath), (None, 21, 3))
            if len(j) != T:
                raise DataError(f"{ppath}: joints.{side} has {len(j)} frames but {obj_path} has {T}")
            hands[side] = HandTrack(wrist_pos=j[:, 0].copy(), wrist_rot=wrist_frames_from_joints(j), joints=j)
            if f"contact_links.{side}" in wc:
                world_contacts[side] = np.asarray(wc[f"contact_links.{side}"], np.float64)
    elif mano_dir is not None:
        for side in SIDES:
            j = mano_keypoints(mano_dir, get_key(mano, side, mano_path), side)
            hands[side] = HandTrack(wrist_pos=j[:, 0].copy(), wrist_rot=wrist_frames_from_joints(j), joints=j)
    else:
        msg = (f"{seq}: no finger keypoints - pass processed_dir (ARCTIC processed/seqs) or mano_dir (MANO "
               "model files, needs `pip install smplx`); wrist frames come from the MANO global orientation "
               "and the wrist position from MANO `trans` (it omits MANO's shape-dependent root offset)")
        notes.append(msg)
        warnings.warn(msg, stacklevel=2)

    parts = load_vtemplate(root / "meta" / "object_vtemplates" / obj_name)
    demo = Demo(name=seq, object_name=obj_name, object_pos=pos, object_quat=quat, articulation=alpha, fps=30.0,
                hands=hands, parts=parts, source=str(obj_path), frame_range=(0, T), notes=notes)
    for side, c in world_contacts.items():
        demo.hands[side].contact_links = contacts_world_to_part(demo, c, f"{ppath} contact_links.{side}")
    demo.validate()
    return demo


def contacts_world_to_part(demo: Demo, world: np.ndarray, what: str) -> np.ndarray:
    """(T, 16, 4) world xyz + part id (0 top, 1 bottom, -1 none) -> part-frame xyz + part id."""
    c = check_array(what, world, (demo.T, 16, 4), finite=False)
    out = c.copy()
    for pid, part in ((0, "top"), (1, "bottom")):
        loc = demo.world_to_part(np.nan_to_num(c[..., :3]), part)
        m = c[..., 3] == pid
        out[..., :3][m] = loc[m]
    out[c[..., 3] < 0, :3] = np.nan
    return out


def mano_keypoints(mano_dir: str | Path, params: dict, side: str) -> np.ndarray:
    """(T, 21, 3) world keypoints from MANO parameters, through the user's MANO model and `smplx`."""
    try:
        import smplx
        import torch
    except ImportError as e:
        raise DataError("finger keypoints from MANO parameters need the `smplx` package "
                        "(pip install smplx) and your MANO model files; or pass processed_dir") from e
    mano_dir = Path(mano_dir)
    if not mano_dir.exists():
        raise DataError(f"MANO model folder not found: {mano_dir}")
    model = smplx.create(str(mano_dir), "mano", is_rhand=side == "right", use_pca=False, flat_hand_mean=False)
    t = {k: torch.as_tensor(np.asarray(params[k], np.float32)) for k in ("rot", "pose", "trans")}
    T = len(t["rot"])
    betas = torch.as_tensor(np.asarray(params["shape"], np.float32)).reshape(1, 10).expand(T, 10)
    out = model(global_orient=t["rot"], hand_pose=t["pose"], betas=betas, transl=t["trans"])
    joints = out.joints.detach().numpy()[:, :16]
    tips = out.vertices.detach().numpy()[:, list(MANO_TIP_VERTICES)]
    return np.concatenate([joints, tips], axis=1).astype(np.float64)
