"""Batched MuJoCo-Warp simulator: `nworld` copies of one scene on one device.

- explicit ``nconmax``/``njmax`` per world; MuJoCo-Warp's per-step overflow prints are silenced and
  surfaced as per-world counters instead (``health()``);
- after every step a device kernel flags worlds whose state is not finite; those worlds are reset
  to their reset state (the last state given to ``reset`` for that world, the scene's home pose at
  first), so one exploding world never poisons the batch;
- ``reset(mask, qpos, qvel, ctrl)`` restores chosen worlds exactly;
- on CUDA the control step (substeps + health check) is captured once as a CUDA graph and replayed;
  it is re-captured when any captured array has been replaced;
- zero-copy torch views of the state (``torch_view``).
"""

from __future__ import annotations

import os

import numpy as np

from fold_warp.errors import SimulationError

_WARP_READY = False


def init_warp(quiet: bool = True):
    """Import and initialise Warp once (quiet: no per-module load lines)."""
    global _WARP_READY
    import warp as wp

    if not _WARP_READY:
        if quiet and not os.environ.get("FOLD_WARP_VERBOSE"):
            wp.config.log_level = wp.LOG_WARNING  # no per-module "load" lines
        wp.init()
        _WARP_READY = True
    return wp


def resolve_device(device: str | None = None) -> str:
    """'cpu', 'cuda' or 'cuda:N'; None -> 'cuda' when a CUDA device exists, else 'cpu'."""
    wp = init_warp()
    if device is None:
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    if device == "cuda":
        device = "cuda:0"
    if device.startswith("cuda") and not wp.is_cuda_available():
        raise SimulationError(f"device {device!r} requested but Warp sees no CUDA device; use --device cpu")
    if device != "cpu" and not device.startswith("cuda:"):
        raise SimulationError(f"device {device!r}: expected 'cpu', 'cuda' or 'cuda:N'")
    try:
        wp.get_device(device)
    except Exception as e:
        raise SimulationError(f"device {device!r}: {e}") from e
    return device


# fields that the captured step reads or writes through fixed pointers
_GRAPH_FIELDS = ("qpos", "qvel", "qacc", "ctrl", "act", "xfrc_applied", "qfrc_applied", "mocap_pos",
                 "mocap_quat", "overflow", "time")


class BatchSim:
    """`nworld` worlds of one MjModel on `device`, stepped together.

    `substeps` physics steps make one control step (``step``). The scene's home pose (or
    `home_qpos`) is the initial and reset state.
    """

    def __init__(self, model, nworld: int, device: str | None = None, *, nconmax: int = 64,
                 njmax: int | None = None, substeps: int = 2, home_qpos=None, home_ctrl=None,
                 use_graph: bool | None = None, reset_bad_worlds: bool = True):
        import mujoco

        wp = init_warp()
        import mujoco_warp as mjw

        if nworld < 1:
            raise SimulationError(f"nworld {nworld}: expected >= 1")
        self.device = resolve_device(device)
        self.mjm = model
        self.nworld = int(nworld)
        self.substeps = int(substeps)
        self.nconmax = int(nconmax)
        self.njmax = int(njmax if njmax is not None else 4 * nconmax + 2 * model.neq + model.nv)
        self.reset_bad_worlds = reset_bad_worlds
        mjd = mujoco.MjData(model)
        if home_qpos is not None:
            mjd.qpos[:] = self._check_rows(home_qpos, model.nq, "home_qpos", allow_batch=False)
        if home_ctrl is not None:
            mjd.ctrl[:] = self._check_rows(home_ctrl, model.nu, "home_ctrl", allow_batch=False)
        mujoco.mj_forward(model, mjd)
        self._wp, self._mjw = wp, mjw
        with wp.ScopedDevice(self.device):
            self.m = mjw.put_model(model)
            self.m.opt.warn_overflow = 0  # overflow goes to counters, not to a print per step
            self.d = mjw.put_data(model, mjd, nworld=self.nworld, nconmax=self.nconmax, njmax=self.njmax)
            tile = lambda a: wp.array(np.tile(np.asarray(a, np.float32), (self.nworld, 1)), dtype=float)  # noqa: E731
            self._home = {"qpos": mjd.qpos.astype(np.float32).copy(), "qvel": np.zeros(model.nv, np.float32),
                          "ctrl": mjd.ctrl.astype(np.float32).copy()}
            self._reset_qpos = tile(self._home["qpos"])
            self._reset_qvel = tile(self._home["qvel"])
            self._reset_ctrl = tile(self._home["ctrl"])
            self._bad = wp.zeros(self.nworld, dtype=wp.bool)
            self._mask = wp.zeros(self.nworld, dtype=wp.bool)
            self._nan_count = wp.zeros(self.nworld, dtype=int)
            self._overflow_count = wp.zeros(self.nworld, dtype=int)
        self.steps_taken = 0
        is_cuda = self.device.startswith("cuda")
        self.use_graph = is_cuda if use_graph is None else (use_graph and is_cuda)
        self._graph = None
        self._graph_key = None
        self._views = {}

    # ---------------------------------------------------------------- validation helpers
    def _check_rows(self, x, n: int, what: str, allow_batch: bool = True) -> np.ndarray:
        x = x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)
        if x.ndim == 1 and x.shape[0] == n:
            pass
        elif allow_batch and x.ndim == 2 and x.shape == (self.nworld, n):
            pass
        else:
            want = f"({n},)" + (f" or ({self.nworld}, {n})" if allow_batch else "")
            raise SimulationError(f"{what}: shape {tuple(x.shape)}, expected {want}")
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"{what}: contains NaN or Inf")
        return x.astype(np.float32 if allow_batch else np.float64)

    def _check_mask(self, mask) -> np.ndarray:
        if mask is None:
            return np.ones(self.nworld, dtype=bool)
        m = mask.detach().cpu().numpy() if hasattr(mask, "detach") else np.asarray(mask)
        if m.dtype != bool:
            if m.ndim == 1 and m.shape[0] != self.nworld and np.issubdtype(m.dtype, np.integer):
                out = np.zeros(self.nworld, dtype=bool)  # a list of world indices
                if m.size and (m.min() < 0 or m.max() >= self.nworld):
                    raise SimulationError(f"reset: world index out of range [0, {self.nworld})")
                out[m] = True
                return out
            m = m.astype(bool)
        if m.shape != (self.nworld,):
            raise SimulationError(f"reset mask: shape {m.shape}, expected ({self.nworld},) bool or world indices")
        return m

    # ---------------------------------------------------------------- stepping
    def _step_body(self):
        mjw = self._mjw
        for _ in range(self.substeps):
            mjw.step(self.m, self.d)
        from fold_warp.kernels.world_state import check_worlds

        d = self.d
        check_worlds(d.qpos, d.qvel, d.qacc, d.overflow, self._bad, self._nan_count, self._overflow_count)
        if self.reset_bad_worlds:
            self._restore(self._bad)

    def _restore(self, mask) -> None:
        """Clear the Data of the worlds in `mask` (device bool array) and load their reset state."""
        from fold_warp.kernels.world_state import write_masked

        d = self.d
        self._mjw.reset_data(self.m, d, reset=mask)
        write_masked(mask, self._reset_qpos, d.qpos)
        write_masked(mask, self._reset_qvel, d.qvel)
        write_masked(mask, self._reset_ctrl, d.ctrl)

    def _current_key(self):
        return tuple(getattr(self.d, f).ptr for f in _GRAPH_FIELDS)

    def step(self, n: int = 1) -> None:
        """Advance `n` control steps (each `substeps` physics steps + health check)."""
        wp = self._wp
        with wp.ScopedDevice(self.device):
            for _ in range(n):
                if self.use_graph:
                    key = self._current_key()
                    if self._graph is None or key != self._graph_key:
                        self._step_body()  # warm-up: compile kernels outside the capture
                        with wp.ScopedCapture() as cap:
                            self._step_body()
                        self._graph, self._graph_key = cap.graph, key
                        self._views.clear()
                    else:
                        wp.capture_launch(self._graph)
                else:
                    self._step_body()
                self.steps_taken += 1

    def invalidate_graph(self) -> None:
        """Force a re-capture at the next step (after changing model fields in place)."""
        self._graph = None

    # ---------------------------------------------------------------- resets
    def reset(self, mask=None, qpos=None, qvel=None, ctrl=None) -> None:
        """Reset the worlds selected by `mask` ((nworld,) bool or a list of indices; None = all).

        Each given array is (n,) for all selected worlds or (nworld, n) per world; omitted ones
        default to the home qpos, zero qvel and the home ctrl. The state given becomes the world's
        reset state (used again if the world goes non-finite).
        """
        wp = self._wp
        mask_np = self._check_mask(mask)
        with wp.ScopedDevice(self.device):
            for arr, val, n, what in ((self._reset_qpos, qpos, self.mjm.nq, "qpos"),
                                      (self._reset_qvel, qvel, self.mjm.nv, "qvel"),
                                      (self._reset_ctrl, ctrl, self.mjm.nu, "ctrl")):
                val = self._home[what] if val is None else self._check_rows(val, n, what)
                rows = np.broadcast_to(val, (self.nworld, n))
                cur = arr.numpy()
                cur[mask_np] = rows[mask_np]
                arr.assign(cur)
            self._mask.assign(mask_np)
            self._restore(self._mask)
            self._mjw.forward(self.m, self.d)

    # ---------------------------------------------------------------- state access
    def torch_view(self, name: str):
        """Zero-copy torch tensor over a Data field: qpos, qvel, ctrl, xfrc_applied, qfrc_applied,
        xpos, xquat, site_xpos, site_xmat, xmat, act, time, overflow ... (leading dim nworld)."""
        import torch  # noqa: F401  (wp.to_torch needs torch imported)

        v = self._views.get(name)
        arr = getattr(self.d, name, None)
        if arr is None:
            raise SimulationError(f"torch_view: mujoco_warp Data has no field {name!r}")
        if v is None or self._views.get(name + "#ptr") != arr.ptr:
            v = self._wp.to_torch(arr)
            self._views[name], self._views[name + "#ptr"] = v, arr.ptr
        return v

    def contacts(self) -> dict:
        """Torch views of the active contacts: pos, frame, dist, geom, worldid (first `nacon` rows)."""
        self._wp.synchronize_device(self.device)
        n = int(self.d.nacon.numpy()[0])
        n = min(n, self.d.contact.dist.shape[0])
        c = self.d.contact
        return {k: self._wp.to_torch(getattr(c, k))[:n] for k in ("pos", "frame", "dist", "geom", "worldid")}

    def numpy(self, name: str) -> np.ndarray:
        """A host copy of a Data field."""
        return getattr(self.d, name).numpy()

    def health(self) -> dict:
        """Counters since construction: worlds that ever went non-finite / overflowed, and totals."""
        nan = self._nan_count.numpy()
        ovf = self._overflow_count.numpy()
        return {"nan_worlds": int((nan > 0).sum()), "nan_events": int(nan.sum()),
                "overflow_worlds": int((ovf > 0).sum()), "overflow_events": int(ovf.sum()),
                "steps": self.steps_taken}

    def nan_mask(self) -> np.ndarray:
        """(nworld,) bool: worlds found non-finite after the last step (already reset)."""
        return self._bad.numpy().astype(bool)
