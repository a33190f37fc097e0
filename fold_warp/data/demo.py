"""The `Demo` record every loader returns, and the checks every loader runs.

A demo is one bimanual human manipulation sequence of a two-part articulated object:

- object root pose per frame (world, m; quaternion w,x,y,z) and articulation alpha (rad); the top
  part rotates about the canonical origin by the axis-angle ``[0, 0, -1] * alpha`` (ARCTIC);
- per hand, 21 keypoints (world, m; ARCTIC/MANO joint order, see `fold_warp.assets.hands`) when
  known, the wrist position and the wrist frame (T, 3, 3) whose columns are the hand-frame axes
  (x towards the thumb, z from the wrist to the middle knuckle; the palm faces +y on the left hand,
  -y on the right), exactly the robot hands' frame convention;
- optional per-frame contacts per human hand link (16 links: 0 palm, then the three phalanges of
  index, middle, pinky, ring, thumb in keypoint order), each an (x, y, z) point in the canonical
  frame of the part it touches and the part id (0 top, 1 bottom, -1 no contact);
- the part meshes (vertices m, faces) in the canonical object frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from fold_warp.errors import DataError
from fold_warp.geometry import quat_to_mat

SIDES = ("left", "right")
N_KEYPOINTS = 21
N_LINKS = 16
PART_IDS = {"top": 0, "bottom": 1}
# human link l (1..15) spans keypoints (LINK_BONES[l][0] -> LINK_BONES[l][1]); link 0 is the palm
LINK_BONES = [(0, 0), (1, 2), (2, 3), (3, 17), (4, 5), (5, 6), (6, 18), (7, 8), (8, 9), (9, 20),
              (10, 11), (11, 12), (12, 19), (13, 14), (14, 15), (15, 16)]
PALM_KEYPOINTS = (0, 1, 4, 7, 10)


def hinge_rot(alpha: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation of the top part: axis-angle [0, 0, -1] * alpha, i.e. R_z(-alpha)."""
    a = np.asarray(alpha, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1), np.stack([z, z, o], -1)], -2)


def check_array(what: str, arr, shape: tuple, *, finite: bool = True) -> np.ndarray:
    """`arr` as float64 with `shape` (None = any size), all finite, else a DataError naming `what`."""
    try:
        a = np.asarray(arr, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise DataError(f"{what}: expected a numeric array of shape {_shape_str(shape)}, got {type(arr).__name__}") from e
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        raise DataError(f"{what}: expected shape {_shape_str(shape)}, got {tuple(a.shape)}")
    if finite and not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        raise DataError(f"{what}: {int((~np.isfinite(a)).sum())} non-finite values (first at index {tuple(bad.tolist())})")
    return a


def _shape_str(shape) -> str:
    return "(" + ", ".join("T" if s is None else str(s) for s in shape) + ")"


def wrist_frames_from_joints(joints: np.ndarray) -> np.ndarray:
    """(T, 3, 3) wrist frames from 21 keypoints: z = wrist -> middle knuckle, x = pinky -> index
    knuckle made orthogonal to z (towards the thumb), y = z x x. Same formula for both hands."""
    j = np.asarray(joints, dtype=np.float64)
    z = j[:, 4] - j[:, 0]
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = j[:, 1] - j[:, 7]
    x -= (x * z).sum(-1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


@dataclass
class HandTrack:
    """One human hand over a demo."""

    wrist_pos: np.ndarray  # (T, 3) m
    wrist_rot: np.ndarray  # (T, 3, 3)
    joints: np.ndarray | None = None  # (T, 21, 3) m
    contact_links: np.ndarray | None = None  # (T, 16, 4): part-frame xyz + part id (-1 none)


@dataclass
class Demo:
    name: str  # e.g. "s01/box_use_01"
    object_name: str
    object_pos: np.ndarray  # (T, 3) m
    object_quat: np.ndarray  # (T, 4) wxyz
    articulation: np.ndarray  # (T,) rad
    fps: float
    hands: dict  # side -> HandTrack
    parts: dict  # "top"/"bottom" -> (vertices (V, 3) m, faces (F, 3) int), canonical frame
    source: str = ""
    frame_range: tuple = (0, 0)
    notes: list = field(default_factory=list)

    def __post_init__(self):
        self.validate()

    # ----- checks -----
    def validate(self) -> None:
        where = f"demo {self.name} ({self.source or 'in memory'})"
        T = len(np.asarray(self.articulation).reshape(-1))
        if T < 2:
            raise DataError(f"{where}: needs at least 2 frames, got {T}")
        self.object_pos = check_array(f"{where}: object position", self.object_pos, (T, 3))
        self.object_quat = check_array(f"{where}: object quaternion", self.object_quat, (T, 4))
        self.articulation = check_array(f"{where}: articulation", self.articulation, (T,))
        norms = np.linalg.norm(self.object_quat, axis=1)
        if np.abs(norms - 1).max() > 1e-3:
            raise DataError(f"{where}: object quaternions must be unit (w,x,y,z); norms span "
                            f"[{norms.min():.4f}, {norms.max():.4f}]")
        self.object_quat = self.object_quat / norms[:, None]
        check_metres(f"{where}: object position", self.object_pos)
        if np.abs(self.articulation).max() > 2 * np.pi:
            raise DataError(f"{where}: articulation reaches {np.abs(self.articulation).max():.1f}; expected "
                            "radians (|alpha| <= 2 pi) - degrees?")
        if not self.fps or self.fps <= 0:
            raise DataError(f"{where}: fps must be positive, got {self.fps}")
        if set(self.hands) != set(SIDES):
            raise DataError(f"{where}: hands must be exactly {SIDES}, got {sorted(self.hands)}")
        for side, h in self.hands.items():
            h.wrist_pos = check_array(f"{where}: {side} wrist position", h.wrist_pos, (T, 3))
            h.wrist_rot = check_array(f"{where}: {side} wrist frame", h.wrist_rot, (T, 3, 3))
            check_metres(f"{where}: {side} wrist position", h.wrist_pos)
            ortho = np.abs(np.einsum("tji,tjk->tik", h.wrist_rot, h.wrist_rot) - np.eye(3)).max()
            if ortho > 1e-3 or (np.linalg.det(h.wrist_rot) < 0).any():
                raise DataError(f"{where}: {side} wrist frames are not rotations (|R^T R - I| = {ortho:.2e})")
            if h.joints is not None:
                h.joints = check_array(f"{where}: {side} keypoints", h.joints, (T, N_KEYPOINTS, 3))
                check_metres(f"{where}: {side} keypoints", h.joints)
                palm = np.linalg.norm(h.joints[:, 4] - h.joints[:, 0], axis=-1)
                if not (0.03 < np.median(palm) < 0.3):
                    raise DataError(f"{where}: {side} wrist-to-middle-knuckle distance is {np.median(palm):.4f} "
                                    "(median); a human hand has about 0.09 m - wrong units or joint order?")
            if h.contact_links is not None:
                c = check_array(f"{where}: {side} contact links", h.contact_links, (T, N_LINKS, 4), finite=False)
                part = c[..., 3]
                if not np.isin(part, (-1, 0, 1)).all():
                    raise DataError(f"{where}: {side} contact part ids must be -1 (none), 0 (top), 1 (bottom)")
                if not np.isfinite(c[part >= 0][:, :3]).all():
                    raise DataError(f"{where}: {side} contact points with a part id must be finite")
                h.contact_links = c
        for name in ("top", "bottom"):
            if name not in self.parts:
                raise DataError(f"{where}: missing the {name!r} part mesh")
            v, f = self.parts[name]
            v = check_array(f"{where}: {name} mesh vertices", v, (None, 3))
            f = np.asarray(f)
            if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= len(v))):
                raise DataError(f"{where}: {name} mesh faces must be (F, 3) vertex indices < {len(v)}")
            ext = float(np.linalg.norm(v.max(0) - v.min(0))) if len(v) else 0.0
            if not (0.005 < ext < 3.0):
                raise DataError(f"{where}: the {name} mesh is {ext:.4g} across; expected metres (a hand-held "
                                "object is 0.005-3 m) - millimetres?")
            self.parts[name] = (v, f.astype(np.int64))

    # ----- accessors -----
    @property
    def T(self) -> int:
        return len(self.articulation)

    @property
    def joints_left(self):
        return self.hands["left"].joints

    @property
    def joints_right(self):
        return self.hands["right"].joints

    @property
    def has_finger_keypoints(self) -> bool:
        return all(h.joints is not None for h in self.hands.values())

    @property
    def n_contact_frames(self) -> int:
        """Frames in which at least one hand link touches the object (0 when contacts are unknown)."""
        any_contact = np.zeros(self.T, dtype=bool)
        for h in self.hands.values():
            if h.contact_links is not None:
                any_contact |= (h.contact_links[..., 3] >= 0).any(axis=1)
        return int(any_contact.sum())

    @property
    def has_contacts(self) -> bool:
        return any(h.contact_links is not None for h in self.hands.values())

    def object_rot(self, frames=None) -> np.ndarray:
        q = self.object_quat if frames is None else self.object_quat[frames]
        return quat_to_mat(q)

    def part_transform(self, part, frames=None):
        """(R (F, 3, 3), t (F, 3)) mapping canonical points of `part` to the world."""
        pid = _part_id(part)
        sl = slice(None) if frames is None else frames
        R = self.object_rot(frames)
        if pid == PART_IDS["top"]:
            R = R @ hinge_rot(self.articulation[sl])
        return R, self.object_pos[sl]

    def object_points_world(self, points, part, frames=None) -> np.ndarray:
        """Canonical points (P, 3) of `part` ("top"/"bottom" or 0/1) -> world (F, P, 3); the
        articulation is applied to the top part only."""
        p = check_array("object_points_world: points", points, (None, 3))
        R, t = self.part_transform(part, frames)
        R, t = np.atleast_3d(R).reshape(-1, 3, 3), np.asarray(t).reshape(-1, 3)
        return np.einsum("fij,pj->fpi", R, p) + t[:, None, :]

    def world_to_part(self, points, part, frames=None) -> np.ndarray:
        """World points (F, P, 3) -> canonical frame of `part` (F, P, 3)."""
        R, t = self.part_transform(part, frames)
        R, t = np.asarray(R).reshape(-1, 3, 3), np.asarray(t).reshape(-1, 3)
        return np.einsum("fji,fpj->fpi", R, np.asarray(points) - t[:, None, :])

    def crop(self, start: int, end: int) -> "Demo":
        """Frames [start, end) as a new Demo (frame_range relative to the source sequence)."""
        if not (0 <= start < end <= self.T):
            raise DataError(f"demo {self.name}: frames [{start}, {end}) are outside [0, {self.T})")
        sl = slice(start, end)
        hands = {s: HandTrack(h.wrist_pos[sl], h.wrist_rot[sl], None if h.joints is None else h.joints[sl],
                              None if h.contact_links is None else h.contact_links[sl])
                 for s, h in self.hands.items()}
        base = self.frame_range[0]
        return replace(self, object_pos=self.object_pos[sl], object_quat=self.object_quat[sl],
                       articulation=self.articulation[sl], hands=hands,
                       frame_range=(base + start, base + end), notes=list(self.notes))

    def summary(self) -> dict:
        return {
            "name": self.name, "object": self.object_name, "T": self.T, "fps": float(self.fps),
            "object_pos_min_m": self.object_pos.min(axis=0).round(4).tolist(),
            "object_pos_max_m": self.object_pos.max(axis=0).round(4).tolist(),
            "articulation_max_rad": round(float(self.articulation.max()), 4),
            "has_finger_keypoints": self.has_finger_keypoints,
            "has_contacts": self.has_contacts,
            "n_contact_frames": self.n_contact_frames,
            "frame_range": list(self.frame_range), "source": self.source, "notes": list(self.notes),
        }


def _part_id(part) -> int:
    if isinstance(part, str):
        if part not in PART_IDS:
            raise DataError(f"part {part!r}: expected 'top' or 'bottom'")
        return PART_IDS[part]
    if int(part) not in (0, 1):
        raise DataError(f"part {part!r}: expected 0 (top) or 1 (bottom)")
    return int(part)


def check_metres(what: str, x: np.ndarray, limit: float = 20.0) -> None:
    """A position array claimed to be in metres: |x| beyond `limit` m means millimetres."""
    m = float(np.abs(x).max()) if x.size else 0.0
    if m > limit:
        raise DataError(f"{what}: values reach {m:.1f}; expected metres - this looks like millimetres "
                        "(divide by 1000)")


def need_file(path: Path, what: str) -> Path:
    """`path` when it exists, else a DataError naming `what` (the loaders' first check of a file)."""
    if not path.exists():
        raise DataError(f"{what}: file not found: {path}")
    return path


def load_npy(path: Path, what: str, pickled: bool):
    """The array (or, `pickled`, the dict saved with ``np.save``) in `path`; a DataError naming `what`
    when it cannot be read or holds something else."""
    try:
        obj = np.load(path, allow_pickle=pickled)
    except Exception as e:  # noqa: BLE001 - any unreadable file is reported the same way
        raise DataError(f"{what}: cannot read {path}: {e}") from e
    if pickled:
        if not (isinstance(obj, np.ndarray) and obj.dtype == object and obj.shape == ()):
            raise DataError(f"{what}: {path} should hold a pickled dict (np.save of a dict)")
        obj = obj.item()
        if not isinstance(obj, dict):
            raise DataError(f"{what}: {path} holds a {type(obj).__name__}, expected a dict")
    return obj


def get_key(d: dict, key: str, path: Path):
    """``d[key]``, else a DataError naming the file `path` it was read from and the keys it has."""
    if key not in d:
        raise DataError(f"{path}: missing key {key!r} (has {sorted(map(str, d))})")
    return d[key]
