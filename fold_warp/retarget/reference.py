"""The data of retargeting: its configuration and the per-step references it produces (`.npz`)."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from fold_warp.data.demo import SIDES
from fold_warp.errors import DataError

FORMAT_VERSION = 1
PER_SIDE = ("wrist_qpos", "finger_qpos", "keypoints", "fingertips", "contact_links")


@dataclass(frozen=True)
class RetargetConfig:
    damping: float = 1e-4  # LM damping (m^2 / rad^2), the smallest: tenfold per rejected step
    iters_first: int = 60
    iters: int = 12
    smooth_sigma: float = 1.0  # control steps; 0 = no smoothing
    penetration_tol: float = 0.002  # m
    repair_iters: int = 25
    mount_offset: tuple | None = None  # hand frame, m; None = align the knuckle rows, then refit
    mount_fit_rounds: int = 3  # refits of the mounting offset to the clip (`ik.fit_mount_offsets`); 0 = none
    wrist_weight: float | None = 1.0  # per-step wrist correction: cost of its deviation from the mounted
    # human wrist (per m of fingertip error; rotation x the hand's length per rad); None = no correction
    collision_weight: float | None = 30.0  # IK: cost of a hand geom inside the object or support beyond
    # 3/4 of penetration_tol (per m of fingertip error); None = left to the penetration repair
    wrist_reset_every: int = 10  # IK steps: every k-th also starts from the mounted wrist (0 = never)

    def key(self) -> str:
        return hashlib.sha1(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:10]


@dataclass
class Reference:
    """Per control step targets of both robot hands for one clip."""

    hand: str
    task: str
    rate_hz: float
    qpos: np.ndarray  # (N, nq) whole scene: hands at the reference, object at the demo state
    ctrl: np.ndarray  # (N, nu) position-actuator targets
    wrist_qpos: dict  # side -> (N, 6)
    finger_qpos: dict  # side -> (N, n_finger_joints), HandInfo.finger_joints order
    keypoints: dict  # side -> (N, 21, 3) robot keypoint sites (NaN where the hand lacks one)
    fingertips: dict  # side -> (N, n_tips, 3)
    contact_links: dict  # side -> (N, n_robot_links, 4): part-frame xyz + part id (-1 none)
    robot_links: dict  # side -> list of body names (the rows of contact_links)
    metrics: dict
    config: dict = field(default_factory=dict)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"qpos": self.qpos, "ctrl": self.ctrl}
        for side in SIDES:
            for name in PER_SIDE:
                arrays[f"{name}.{side}"] = getattr(self, name)[side]
        meta = {"format": FORMAT_VERSION, "hand": self.hand, "task": self.task, "rate_hz": self.rate_hz,
                "robot_links": self.robot_links, "metrics": self.metrics, "config": self.config}
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp.npz")  # one per process: two writers never share it
        np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Reference":
        path = Path(path)
        if not path.exists():
            raise DataError(f"reference file not found: {path}")
        try:
            z = np.load(path, allow_pickle=False)
            meta = json.loads(str(z["meta"]))
        except Exception as e:  # noqa: BLE001
            raise DataError(f"{path}: not a fold_warp reference (.npz with meta): {e}") from e
        if meta.get("format") != FORMAT_VERSION:
            raise DataError(f"{path}: reference format {meta.get('format')}, this version reads {FORMAT_VERSION}")
        per = {name: {s: z[f"{name}.{s}"] for s in SIDES} for name in PER_SIDE}
        return cls(hand=meta["hand"], task=meta["task"], rate_hz=meta["rate_hz"], qpos=z["qpos"], ctrl=z["ctrl"],
                   robot_links=meta["robot_links"], metrics=meta["metrics"], config=meta["config"], **per)
