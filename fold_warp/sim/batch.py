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


def _cuda_driver_loadable() -> bool:
    """Whether the NVIDIA driver library loads (what Warp tries first; without it Warp has no CUDA)."""
    import ctypes
    import sys

    for lib in (("nvcuda.dll",) if sys.platform == "win32" else ("libcuda.so", "libcuda.so.1")):
        try:
            ctypes.CDLL(lib)
            return True
        except OSError:
            continue
    return False


def check_device(device: str | None) -> str | None:
    """Validate a device name before any work (the CLI calls this first, for every command that takes
    ``--device``). None (automatic) and 'cpu' pass without starting Warp; 'cuda' and 'cuda:N' need a
    CUDA device that Warp sees. Returns the canonical name ('cuda' -> 'cuda:0'); a one-line
    SimulationError otherwise."""
    import re

    if device is None:
        return None
    name = str(device).strip()
    if name == "cpu":
        return name
    if name == "cuda":
        name = "cuda:0"
    if not re.fullmatch(r"cuda:\d+", name):
        raise SimulationError(f"device {device!r}: expected 'cpu', 'cuda' or 'cuda:N'")
    if not _WARP_READY and not _cuda_driver_loadable():  # no driver: say so without starting Warp
        raise SimulationError(f"device {device!r} requested but Warp sees no CUDA device on this machine "
                              "(no NVIDIA driver); use --device cpu")
    wp = init_warp()
    if not wp.is_cuda_available():
        raise SimulationError(f"device {device!r} requested but Warp sees no CUDA device on this machine; "
                              "use --device cpu")
    n = wp.get_cuda_device_count()
    if int(name.split(":")[1]) >= n:
        raise SimulationError(f"device {device!r}: Warp sees {n} CUDA device(s), cuda:0 to cuda:{n - 1}")
    try:
        wp.get_device(name)
    except Exception as e:  # noqa: BLE001 - reported as one line
        raise SimulationError(f"device {device!r}: {e}") from e
    return name


def resolve_device(device: str | None = None) -> str:
    """'cpu', 'cuda' or 'cuda:N' (validated by `check_device`); None -> 'cuda:0' when a CUDA device
    exists, else 'cpu'."""
    if device is None:
        return "cuda:0" if init_warp().is_cuda_available() else "cpu"
    return check_device(device)


_WARP_STREAMS: dict = {}


def warp_stream(torch_stream):
    """The one `warp.Stream` wrapping `torch_stream` (a torch.cuda.Stream), created on first use and
    kept alive for the process. Warp registers an external stream by its handle and unregisters the
    handle when any wrapper of it is collected: a second, temporary `wp.stream_from_torch` of the same
    stream (a new env, a capture, a launch on torch's current stream) left it unknown to Warp once
    collected ("Warp error: unknown stream" at the next capture, and the device's stream reset to the
    default one: the H100 run of 2026-12-23). Every wrapper in the library comes from here."""
    import warp as wp

    key = (torch_stream.device.index, int(torch_stream.cuda_stream))
    ws = _WARP_STREAMS.get(key)
    if ws is None:
        ws = _WARP_STREAMS[key] = wp.stream_from_torch(torch_stream)
    return ws


def _jacobian_row_bytes(model) -> int:
    """Bytes per constraint row of the Jacobian MuJoCo-Warp allocates: dense, nv (padded to 4) floats;
    sparse (nv > 32), a value and a column index per non-zero, at most the DoFs of the two deepest
    kinematic chains (a contact couples two bodies)."""
    import mujoco

    sparse = model.nv > 32 if model.opt.jacobian == mujoco.mjtJacobian.mjJAC_AUTO else bool(mujoco.mj_isSparse(model))
    if not sparse:
        return 4 * (-(-model.nv // 4) * 4)
    depth = np.zeros(model.nbody, dtype=np.int64)
    for b in range(1, model.nbody):  # parents come before their children
        depth[b] = depth[model.body_parentid[b]] + model.body_dofnum[b]
    return 8 * int(min(model.nv, 2 * depth.max()))


def estimate_batch_bytes(model, nworld: int, nconmax: int, njmax: int) -> int:
    """Bytes of the arrays MuJoCo-Warp allocates for `nworld` worlds of `model` (put_data) plus this
    class's reset buffers, from the model sizes: per world the constraint rows (njmax x (Jacobian
    non-zeros + ~20 values)), the contacts (nconmax x 42 values), the mass-matrix factors (nC, nD)
    and per body / DoF / geom / site / joint / actuator state; plus the model itself (once, ~1.5x
    MuJoCo's binary size). 6-15% above what mujoco_warp 4.0 allocates for the built-in scenes and for
    dense models (tests/test_cli_errors.py checks it)."""
    import mujoco

    m = model
    per_world = (njmax * (_jacobian_row_bytes(m) + 80) + 168 * nconmax + 360 * m.nbody + 170 * m.nv
                 + 48 * (m.nsite + m.ngeom) + 24 * (m.njnt + m.nu) + 40 * m.nC + 4 * m.nD
                 + 4 * (m.nq + m.nv + m.nu) * 3 + 8 * (m.nq + m.na + m.nmocap * 7 + m.nsensordata) + 1024)
    return int(nworld) * int(per_world) + int(1.5 * mujoco.mj_sizeModel(m))


def available_memory(device: str) -> tuple[int, str]:
    """(bytes, what): free memory of a CUDA device, else the host RAM available to this process
    (MemAvailable, capped by a cgroup memory limit)."""
    if device.startswith("cuda"):
        return int(init_warp().get_device(device).free_memory), f"is free on {device}"
    avail = None
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = 1 << 62  # unknown: do not refuse
    cg = "/sys/fs/cgroup/"
    for limit, used, stat, cache in (("memory.max", "memory.current", "memory.stat", "inactive_file"),
                                     ("memory/memory.limit_in_bytes", "memory/memory.usage_in_bytes",
                                      "memory/memory.stat", "total_inactive_file")):
        try:
            lim, cur = open(cg + limit).read().strip(), int(open(cg + used).read().strip())
        except (OSError, ValueError):
            continue
        try:  # reclaimable page cache counts as available
            cur -= int(dict(line.split()[:2] for line in open(cg + stat)).get(cache, 0))
        except (OSError, ValueError):
            pass
        if lim.isdigit() and int(lim) < 1 << 60:
            avail = min(avail, int(lim) - cur)
        break
    return int(avail), "of host RAM is available"


# on the CPU, put_data's numpy staging copies add to the arrays themselves (measured peak RSS 1.27-1.35x)
HOST_STAGING_FACTOR = 1.4


def _fmt_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0


def check_batch_fits(model, nworld: int, nconmax: int, njmax: int, device: str) -> int:
    """Refuse, before allocating anything, a batch whose estimated memory (`estimate_batch_bytes`, x
    HOST_STAGING_FACTOR on the CPU) exceeds what the device has free. Returns the estimate (bytes).
    FOLD_WARP_NO_MEMORY_CHECK=1 skips the check."""
    need = estimate_batch_bytes(model, nworld, nconmax, njmax)
    if not device.startswith("cuda"):
        need = int(need * HOST_STAGING_FACTOR)
    if os.environ.get("FOLD_WARP_NO_MEMORY_CHECK"):
        return need
    have, what = available_memory(device)
    if need > have:
        per = need / nworld
        fit = max(int(have // per), 0)
        raise SimulationError(
            f"nworld {nworld}: the batch needs about {_fmt_bytes(need)} ({_fmt_bytes(per)} per world at nconmax "
            f"{nconmax}, njmax {njmax}) but only {_fmt_bytes(max(have, 0))} {what}; use at most about {fit} "
            "worlds (FOLD_WARP_NO_MEMORY_CHECK=1 skips this check)")
    return need


# fields that the captured step reads or writes through fixed pointers
_GRAPH_FIELDS = ("qpos", "qvel", "qacc", "ctrl", "act", "xfrc_applied", "qfrc_applied", "mocap_pos",
                 "mocap_quat", "overflow", "time")


class BatchSim:
    """`nworld` worlds of one MjModel on `device`, stepped together.

    `substeps` physics steps make one control step (``step``). `home_qpos` (else the model's qpos0)
    is the initial and reset state.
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
        self.memory_estimate = check_batch_fits(model, self.nworld, self.nconmax, self.njmax, self.device)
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
            try:
                self.d = mjw.put_data(model, mjd, nworld=self.nworld, nconmax=self.nconmax, njmax=self.njmax)
            except ValueError as e:
                if "overflow" not in str(e):
                    raise
                raise SimulationError(f"the home pose already has more contacts than the buffers hold ({e}); "
                                      "raise --nconmax (train: override env.nconmax=N), or check that only the "
                                      "hand's collision geoms collide") from None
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

    def restore(self, mask) -> None:
        """Load the reset state of the worlds in `mask` (device bool array), on the simulator's device."""
        with self._wp.ScopedDevice(self.device):
            self._restore(mask)

    @classmethod
    def posed(cls, scene, qpos, device: str | None = None) -> "BatchSim":
        """A kinematics-only batch, one world per row of `qpos` ((nworld, nq)), positions computed, no
        CUDA graph. Built at the scene's home pose, then moved: the model's qpos0 puts the hands inside
        the object and the table, past the contact buffers (the inspire's 67 contacts)."""
        q = np.asarray(qpos)
        sim = cls(scene.model, len(q), device, home_qpos=scene.home_qpos, use_graph=False)
        sim.reset(qpos=q)
        sim.kinematics()
        return sim

    def kinematics(self) -> None:
        """Recompute positions/orientations (bodies, sites, geoms) from qpos, on the simulator's device."""
        with self._wp.ScopedDevice(self.device):
            self._mjw.kinematics(self.m, self.d)

    @property
    def bad(self):
        """(nworld,) device bool array: worlds found non-finite in the last step (already reset)."""
        return self._bad

    @property
    def overflow_count(self):
        """(nworld,) device int array: contact/constraint buffer overflows per world since construction."""
        return self._overflow_count

    @property
    def reset_state(self) -> dict:
        """The state `restore` loads, per world: device arrays qpos (nworld, nq), qvel (nworld, nv),
        ctrl (nworld, nu), writable in place (FoldEnv puts its episodes' start states there)."""
        return {"qpos": self._reset_qpos, "qvel": self._reset_qvel, "ctrl": self._reset_ctrl}

    def _current_key(self):
        return tuple(getattr(self.d, f).ptr for f in _GRAPH_FIELDS)

    def step(self, n: int = 1) -> None:
        """Advance `n` control steps (each `substeps` physics steps + health check)."""
        wp = self._wp
        with wp.ScopedDevice(self.device):
            for _ in range(n):
                if self.use_graph and not wp.get_device(self.device).is_capturing:
                    # (inside a caller's capture, FoldEnv's step graph, the body is recorded inline:
                    # a graph cannot be launched into a capturing stream)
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
