"""Clips: a task's demonstration, cropped and resampled to the control rate.

Tasks (the paper's clip names, ``configs/tasks/*.yaml``) are `fold_warp.data.tasks`; a clip resolves
its task against a demo source (`fold_warp.data.source`) and resamples the demonstration.

Resampling: the 30 Hz demonstration is sampled at the control rate (60 Hz by default; a
``motion_speed`` below 1 plays it slower): positions, articulation and keypoints linearly, rotations
by slerp; reference velocities are finite differences over one control interval (forward, the last
one repeated); per-link contacts take the nearest source frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fold_warp.data.demo import SIDES, Demo
from fold_warp.data.source import resolve_source
from fold_warp.data.tasks import Task, load_task
from fold_warp.errors import DataError


@dataclass
class Clip:
    """A task's demonstration resampled to the control rate (all arrays world frame, SI)."""

    task: Task
    demo: Demo  # the cropped source demo (source rate)
    rate_hz: float
    time: np.ndarray  # (N,) s of control time
    object_pos: np.ndarray  # (N, 3)
    object_quat: np.ndarray  # (N, 4) wxyz
    articulation: np.ndarray  # (N,)
    object_lin_vel: np.ndarray  # (N, 3) m/s, world
    object_ang_vel: np.ndarray  # (N, 3) rad/s, world
    articulation_vel: np.ndarray  # (N,)
    wrist_pos: dict  # side -> (N, 3)
    wrist_rot: dict  # side -> (N, 3, 3)
    joints: dict  # side -> (N, 21, 3) or None
    contact_links: dict  # side -> (N, 16, 4) or None (part-frame xyz + part id)

    @property
    def n_steps(self) -> int:
        return len(self.time)

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


def _slerp_rot(rots: np.ndarray, src_t: np.ndarray, dst_t: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation, Slerp

    return Slerp(src_t, Rotation.from_matrix(rots))(dst_t).as_matrix()


def _interp(x: np.ndarray, src_t, dst_t) -> np.ndarray:
    flat = x.reshape(len(x), -1)
    out = np.stack([np.interp(dst_t, src_t, flat[:, i]) for i in range(flat.shape[1])], axis=1)
    return out.reshape((len(dst_t),) + x.shape[1:])


def _fd(x: np.ndarray, dt: float) -> np.ndarray:
    v = np.empty_like(x)
    v[:-1] = (x[1:] - x[:-1]) / dt
    v[-1] = v[-2]
    return v


def angular_velocity(rots: np.ndarray, dt: float) -> np.ndarray:
    """World angular velocity by finite differences: Log(R_{k+1} R_k^T) / dt (last one repeated)."""
    from scipy.spatial.transform import Rotation

    w = np.empty((len(rots), 3))
    w[:-1] = Rotation.from_matrix(rots[1:] @ np.swapaxes(rots[:-1], 1, 2)).as_rotvec() / dt
    w[-1] = w[-2]
    return w


def resample(demo: Demo, task: Task, rate_hz: float = 60.0) -> Clip:
    """`demo` (already cropped to the task) sampled at `rate_hz` control steps."""
    from fold_warp.geometry import mat_to_quat, quat_to_mat

    if rate_hz <= 0:
        raise DataError(f"control rate {rate_hz}: expected a positive number of Hz")
    src_t = np.arange(demo.T) / demo.fps  # demo time
    duration = src_t[-1] / task.motion_speed
    n = int(np.floor(duration * rate_hz + 1e-9)) + 1
    t = np.arange(n) / rate_hz
    dst_t = np.minimum(t * task.motion_speed, src_t[-1])
    dt = 1.0 / rate_hz
    R = _slerp_rot(quat_to_mat(demo.object_quat), src_t, dst_t)
    pos = _interp(demo.object_pos, src_t, dst_t)
    art = np.interp(dst_t, src_t, demo.articulation)
    nearest = np.clip(np.rint(dst_t * demo.fps).astype(int), 0, demo.T - 1)
    wp, wr, jj, cc = {}, {}, {}, {}
    for side in SIDES:
        h = demo.hands[side]
        wp[side] = _interp(h.wrist_pos, src_t, dst_t)
        wr[side] = _slerp_rot(h.wrist_rot, src_t, dst_t)
        jj[side] = None if h.joints is None else _interp(h.joints, src_t, dst_t)
        cc[side] = None if h.contact_links is None else h.contact_links[nearest]
    return Clip(task=task, demo=demo, rate_hz=float(rate_hz), time=t, object_pos=pos, object_quat=mat_to_quat(R),
                articulation=art, object_lin_vel=_fd(pos, dt), object_ang_vel=angular_velocity(R, dt),
                articulation_vel=_fd(art, dt), wrist_pos=wp, wrist_rot=wr, joints=jj, contact_links=cc)


def make_clip(demo: Demo, task: Task, rate_hz: float = 60.0) -> Clip:
    """Crop a full sequence to the task's frames and resample it."""
    if demo.object_name != task.object:
        raise DataError(f"task {task.name} is about {task.object!r}, the demo {demo.name} shows {demo.object_name!r}")
    end = demo.T if task.end is None else task.end
    if end > demo.T:
        raise DataError(f"task {task.name}: frames [{task.start}, {end}) but {demo.name} has only {demo.T} frames")
    return resample(demo.crop(task.start, end), task, rate_hz)


def load_clip(task: str | Task, root: str | Path | None = None, format: str | None = None, rate_hz: float = 60.0,
              **loader_kw) -> Clip:
    """Resolve a task against a demo source and resample it: `root`/`format` (None: the task YAML's,
    the format detected from the folder), `loader_kw` the loader's options and ``builtin_object``
    (see `fold_warp.data.source`)."""
    task = task if isinstance(task, Task) else load_task(task)
    source = resolve_source(root, format, task, **loader_kw)
    return make_clip(source.load_demo(task.sequence, task.name), task, rate_hz)
