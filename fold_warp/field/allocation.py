"""Force allocation: the paper's QP (eq. 6, Alg. 1) over batches of worlds, two back-ends.

``allocate(anchor_pos, anchor_normal, mask, wrench)`` returns per-anchor forces (object frame) whose
resultant fits the wrench: min 0.5 ||G f - w||^2 + 0.5 lam ||f||^2 with masked anchors fixed to zero
and every active anchor's force in its admissible set P_k (``admissible_set``: 0 <= n.f <= fmax and
the 4-facet friction pyramid |t_i.f| <= mu n.f).

- ``solver="warp"``: the batched solver in `fold_warp.kernels.qp_solver` (FP64, CPU or GPU): one
  block of lanes per world over its active anchors; interior-point iterations then semismooth
  Newton on the 6-D dual, or Newton alone from the previous call's certified dual (warm start);
  certified duality gap per world (``method="ipm"``: the older one-thread-per-world interior-point
  kernel, `fold_warp.kernels.qp_ipm`);
- ``solver="proxsuite"``: the reference, ProxSuite's dense BatchQP solved in parallel over the CPU
  threads, tight tolerances, status checked on every QP (ProxSuite's false PRIMAL_INFEASIBLE on
  these problems is avoided by tightening eps_primal_inf).

Anchor normals point into the object (a pushing force has n.f > 0). f = 0 is always feasible, so an
unreachable wrench gets the best constrained fit; a world with no active anchor gets a zero field;
a world with non-finite inputs gets a zero field and status 2 (counted, never silently used).
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from fold_warp.errors import FoldError

MU, FMAX, LAM = 0.5, 100.0, 1e-4
STATUS = {0: "solved", 1: "iteration budget reached", 2: "non-finite input", 3: "no active anchor",
          4: "solver failed"}


class AllocationError(FoldError):
    """Bad inputs to the force allocation (shapes, units, non-unit normals) or a failed solve."""


def tangent_basis(normal: np.ndarray) -> np.ndarray:
    """(..., 3, 3) columns (n, t1, t2): t1 = n x e / |n x e| with e the coordinate axis least aligned
    with n (ties go to the lower axis index), t2 = n x t1. The solvers use exactly this function."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    a = np.abs(n)
    idx = np.zeros(n.shape[:-1], dtype=int)
    idx = np.where((a[..., 1] < a[..., 0]) & (a[..., 1] <= a[..., 2]), 1, idx)
    idx = np.where((a[..., 2] < a[..., 0]) & (a[..., 2] < a[..., 1]), 2, idx)
    e = np.eye(3)[idx]
    t1 = np.cross(n, e)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = np.cross(n, t1)
    return np.stack([n, t1, t2], axis=-1)


def admissible_set(anchor_normal, mu: float = MU, fmax: float = FMAX):
    """Per-anchor linear rows of P_k: C (..., 5, 3), lower (..., 5), upper (..., 5), with
    lower <= C f <= upper: row 0 = n (0 .. fmax), rows 1-4 = +-t1 - mu n, +-t2 - mu n (-inf .. 0)."""
    R = tangent_basis(anchor_normal)
    n, t1, t2 = R[..., 0], R[..., 1], R[..., 2]
    C = np.stack([n, t1 - mu * n, -t1 - mu * n, t2 - mu * n, -t2 - mu * n], axis=-2)
    shape = C.shape[:-1]
    lower = np.full(shape, -np.inf)
    upper = np.zeros(shape)
    lower[..., 0], upper[..., 0] = 0.0, fmax
    return C, lower, upper


def wrench_matrix(anchor_pos) -> np.ndarray:
    """G (..., 6, 3N): anchor forces -> total force and torque about the object-frame origin."""
    p = np.asarray(anchor_pos, dtype=np.float64)
    N = p.shape[-2]
    G = np.zeros(p.shape[:-2] + (6, 3 * N))
    eye = np.eye(3)
    for j in range(3):
        G[..., j, j::3] = 1.0
        t = np.cross(p, eye[j])  # c x e_j, (..., N, 3)
        for i in range(3):
            G[..., 3 + i, j::3] = t[..., i]
    return G


def objective(forces, anchor_pos, wrench, lam: float = LAM) -> np.ndarray:
    """(B,) 0.5 ||G f - w||^2 + 0.5 lam ||f||^2 (NumPy reference)."""
    f = np.asarray(forces, np.float64)
    p = np.asarray(anchor_pos, np.float64)
    res = np.concatenate([f.sum(-2), np.cross(p, f).sum(-2)], -1) - np.asarray(wrench, np.float64)
    return 0.5 * (res ** 2).sum(-1) + 0.5 * lam * (f ** 2).sum((-1, -2))


def violation(forces, anchor_normal, mask, mu: float = MU, fmax: float = FMAX) -> np.ndarray:
    """(B,) worst violation of P_k over active anchors, and |f| over masked ones (N)."""
    C, lo, hi = admissible_set(anchor_normal, mu, fmax)
    cf = np.einsum("...ij,...j->...i", C, np.asarray(forces, np.float64))
    v = np.maximum(np.maximum(lo - cf, cf - hi), 0.0).max(-1)
    masked = np.linalg.norm(forces, axis=-1)
    m = np.asarray(mask, bool)
    return np.where(m, v, masked).max(-1)


@dataclass
class AllocationInfo:
    status: np.ndarray  # (B,) int, see STATUS
    iterations: np.ndarray  # (B,) interior-point iterations (ProxSuite: its iterations)
    objective: np.ndarray  # (B,)
    gap: np.ndarray  # (B,) duality-gap certificate (warp) / ProxSuite's duality gap
    newton_steps: np.ndarray | None = None  # (B,) dual Newton steps (warp, method "tiled")
    dual_evals: np.ndarray | None = None  # (B,) dual evaluations, Newton's and its line searches' ("tiled")

    @property
    def n_nonfinite(self) -> int:
        return int((self.status == 2).sum())


def _check_inputs(anchor_pos, anchor_normal, mask, wrench):
    try:
        p = np.asarray(anchor_pos, np.float64)
        n = np.asarray(anchor_normal, np.float64)
        m = np.asarray(mask).astype(bool)
        w = np.asarray(wrench, np.float64)
    except (TypeError, ValueError) as e:
        raise AllocationError(f"allocate: inputs must be numeric arrays: {e}") from e
    if p.ndim != 3 or p.shape[-1] != 3:
        raise AllocationError(f"allocate: anchor_pos must be (B, N, 3), got {p.shape}")
    B, N, _ = p.shape
    if n.shape != (B, N, 3):
        raise AllocationError(f"allocate: anchor_normal must be (B, N, 3) = {(B, N, 3)}, got {n.shape}")
    if m.shape != (B, N):
        raise AllocationError(f"allocate: mask must be (B, N) = {(B, N)}, got {m.shape}")
    if w.shape != (B, 6):
        raise AllocationError(f"allocate: wrench must be (B, 6) = {(B, 6)}, got {w.shape}")
    norms = np.linalg.norm(n, axis=-1)
    ok = np.isfinite(norms) & m
    if ok.any() and np.abs(norms[ok] - 1.0).max() > 1e-3:
        raise AllocationError(f"allocate: anchor_normal must be unit vectors (norms span "
                              f"[{norms[ok].min():.4f}, {norms[ok].max():.4f}])")
    fin = np.isfinite(p).all(-1)
    if (m & fin).any() and np.abs(p[m & fin]).max() > 5.0:
        raise AllocationError(f"allocate: anchor positions reach {np.abs(p[m & fin]).max():.1f} m from the object "
                              "origin; expected metres in the object frame (millimetres?)")
    return p, n, m, w


def _to_input_type(like, arr):
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return arr
    if isinstance(like, torch.Tensor):
        dtype = like.dtype if like.dtype.is_floating_point else torch.float32
        return torch.as_tensor(arr, dtype=dtype, device=like.device)
    return arr


class WarpAllocator:
    """The `warp` back-end for a fixed batch shape: device arrays reused across calls (warm start,
    graph capture). ``solve_arrays`` works on Warp arrays directly (the simulator's hot path).

    method "tiled" (default): one block of `block_dim` lanes per world (Warp's CPU backend runs one
    lane unless ``wp.config.enable_cpu_blocks``); `max_iter` bounds the interior-point iterations,
    `ipm_first` run before the first dual polish, `ipm_more` before each further one, `newton_steps`
    per polish; a world is solved (status 0) when its certified gap <= tol * objective (+1e-14 (1 +
    |w|^2)). With ``warm=True`` each world starts from its own last certified dual point (6 numbers,
    kept on the device); an uncertified or reset world (``reset_worlds``) starts cold. A bad warm
    start costs time, never accuracy: after `warm_steps` Newton steps (default `newton_steps`; 0 =
    always cold) it falls back to the cold path.
    method "ipm": the one-thread-per-world interior-point kernel (the previous solver)."""

    def __init__(self, nworld: int, nanchor: int, device: str | None = None, mu=MU, fmax=FMAX, lam=LAM,
                 max_iter: int = 30, tol: float | None = None, method: str = "tiled", block_dim: int = 32,
                 ipm_first: int = 6, ipm_more: int = 4, newton_steps: int = 8, warm_steps: int | None = None):
        from fold_warp.kernels import qp_ipm, qp_solver
        from fold_warp.kernels.types import vec4d, vec5d, vec6d
        from fold_warp.sim.batch import init_warp, resolve_device

        if method not in ("tiled", "ipm"):
            raise AllocationError(f"warp allocation method {method!r}: expected 'tiled' or 'ipm'")
        wp = init_warp()
        self.device = resolve_device(device)
        self.nworld, self.nanchor = nworld, nanchor
        self.method, self.block_dim = method, int(block_dim)
        self.ipm_first, self.ipm_more, self.newton_steps = int(ipm_first), int(ipm_more), int(newton_steps)
        self.warm_steps = self.newton_steps if warm_steps is None else int(warm_steps)
        if self.warm_steps < 0:
            raise AllocationError(f"warm_steps {warm_steps}: expected >= 0 (0: every solve cold)")
        if tol is None:
            tol = 1e-9 if method == "tiled" else 1e-10
        self.mu, self.fmax, self.lam, self.max_iter, self.tol = mu, fmax, lam, max_iter, tol
        with wp.ScopedDevice(self.device):
            if method == "tiled":
                self.work = qp_solver.alloc_work_tiled(nworld, nanchor, self.device)
            else:
                self.work = qp_ipm.alloc_work(nworld, nanchor, self.device)
            self.pos = wp.zeros((nworld, nanchor), dtype=wp.vec3d, device=self.device)
            self.nrm = wp.zeros((nworld, nanchor), dtype=wp.vec3d, device=self.device)
            self.mask = wp.zeros((nworld, nanchor), dtype=wp.int32, device=self.device)
            self.wrench = wp.zeros(nworld, dtype=vec6d, device=self.device)
            self.forces = wp.zeros((nworld, nanchor), dtype=wp.vec3d, device=self.device)
            self.info = wp.zeros(nworld, dtype=vec5d if method == "tiled" else vec4d, device=self.device)
            self.status = wp.zeros(nworld, dtype=wp.int32, device=self.device)
        self._warm_ok = False  # method "ipm": the warm start needs one earlier solve

    def solve_arrays(self, warm: bool = False) -> None:
        """Solve with the data already in self.pos/nrm/mask/wrench (device arrays). One launch, no
        host synchronisation (graph-capturable)."""
        import warp as wp

        from fold_warp.kernels import qp_ipm, qp_solver

        with wp.ScopedDevice(self.device):
            if self.method == "tiled":
                qp_solver.allocate_tiled(self.pos, self.nrm, self.mask, self.wrench, self.mu, self.fmax, self.lam,
                                         self.max_iter, self.ipm_first, self.ipm_more, self.newton_steps, self.tol,
                                         int(warm), self.work, self.forces, self.info, self.status,
                                         self.warm_steps, block_dim=self.block_dim)
            else:
                qp_ipm.allocate_ipm(self.pos, self.nrm, self.mask, self.wrench, self.mu, self.fmax, self.lam,
                                    self.max_iter, self.tol, int(warm and self._warm_ok), self.work, self.forces,
                                    self.info, self.status)
                self._warm_ok = True

    def reset_worlds(self, mask=None) -> None:
        """Forget the warm-start state of the worlds in `mask` ((nworld,) bool/int: NumPy, torch or a
        Warp int32 array; None = all). Graph-capturable for device masks."""
        import warp as wp

        from fold_warp.kernels import qp_solver

        with wp.ScopedDevice(self.device):
            if self.method != "tiled":
                self._warm_ok = False if mask is None else self._warm_ok
                return
            if mask is None:
                self.work["WOK"].zero_()
                return
            self._reset_mask = _as_warp_int_mask(mask, self.nworld, self.device)  # alive until the launch ran
            qp_solver.reset_warm(self._reset_mask, self.work["WOK"])

    def read_info(self) -> AllocationInfo:
        """Host copy of the last solve's per-world status, iterations, objective and certificate."""
        info = self.info.numpy().copy()
        st = self.status.numpy().copy()
        if self.method == "tiled":
            return AllocationInfo(st, info[:, 0].astype(int), info[:, 3], info[:, 2], info[:, 1].astype(int),
                                  info[:, 4].astype(int))
        return AllocationInfo(st, info[:, 0].astype(int), info[:, 3], info[:, 2])

    def __call__(self, p, n, m, w, warm: bool = False):
        import warp as wp

        from fold_warp.kernels.types import vec6d

        with wp.ScopedDevice(self.device):
            self.pos.assign(wp.array(p, dtype=wp.vec3d, device=self.device))
            self.nrm.assign(wp.array(n, dtype=wp.vec3d, device=self.device))
            self.mask.assign(wp.array(np.asarray(m).astype(np.int32), dtype=wp.int32, device=self.device))
            self.wrench.assign(wp.array(w, dtype=vec6d, device=self.device))
            self.solve_arrays(warm)
        return self.forces.numpy().copy(), self.read_info()


def _as_warp_int_mask(mask, nworld: int, device):
    """(nworld,) world mask -> Warp int32 array on `device` (device tensors stay on the device)."""
    import warp as wp

    if isinstance(mask, wp.array):
        if mask.dtype == wp.int32:
            return mask
        mask = wp.to_torch(mask)
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        torch = None
    if torch is not None and isinstance(mask, torch.Tensor):
        t = mask.reshape(-1).to(torch.int32).contiguous()
        if t.numel() != nworld:
            raise AllocationError(f"reset_worlds: mask has {t.numel()} entries, expected {nworld}")
        return wp.from_torch(t.to(wp.device_to_torch(device)), dtype=wp.int32)  # zero-copy on the CPU too
    m = np.asarray(mask).reshape(-1).astype(np.int32)
    if m.size != nworld:
        raise AllocationError(f"reset_worlds: mask has {m.size} entries, expected {nworld}")
    return wp.array(m, dtype=wp.int32, device=device)


# ProxSuite's parallelism is `solve_in_parallel(num_threads=threads)`; every other OpenMP region in it
# (the single-QP solves) should run one thread, else it takes a team of one thread per core on top of
# the caller's threads. OMP_NUM_THREADS cannot say so once ProxSuite is imported: OpenMP reads it when
# its runtime loads, which is usually earlier (torch's CPU wheel ships the same libgomp.so.1). So the
# default is set for ProxSuite's import (a process where ProxSuite loads OpenMP first) and the calling
# thread's OpenMP team size is set to 1 around each batch of solves (restored after), via libgomp.
_GOMP = None


def _import_proxqp():
    """ProxSuite's `proxqp`, imported with OMP_NUM_THREADS=1 unless it is set (for the import only, so
    torch's thread pool and subprocesses see the environment unchanged)."""
    import sys

    if "proxsuite" in sys.modules or "OMP_NUM_THREADS" in os.environ:
        from proxsuite import proxqp

        return proxqp
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        from proxsuite import proxqp
    finally:
        os.environ.pop("OMP_NUM_THREADS", None)
    return proxqp


def _gomp():
    """The process's GNU OpenMP runtime (the one ProxSuite links), or None where there is none."""
    global _GOMP
    if _GOMP is None:
        import ctypes

        try:
            lib = ctypes.CDLL("libgomp.so.1")
            lib.omp_get_max_threads.restype = ctypes.c_int
            _GOMP = lib
        except (OSError, AttributeError):
            _GOMP = False
    return _GOMP or None


@contextmanager
def _openmp_threads(n: int):
    """The calling thread's OpenMP team size is `n` inside the block, its previous value after."""
    lib = _gomp()
    if lib is None:
        yield
        return
    prev = int(lib.omp_get_max_threads())
    lib.omp_set_num_threads(int(n))
    try:
        yield
    finally:
        lib.omp_set_num_threads(prev)


class ProxSuiteAllocator:
    """The `proxsuite` back-end: dense QPs over the active anchors, solved in parallel on the CPU."""

    def __init__(self, mu=MU, fmax=FMAX, lam=LAM, eps_abs: float = 1e-9, max_iter: int = 10000,
                 threads: int | None = None):
        self.mu, self.fmax, self.lam, self.eps_abs, self.max_iter = mu, fmax, lam, eps_abs, max_iter
        self.threads = threads or os.cpu_count() or 1
        self._prev = {}  # world -> (active index bytes, x, y, z) for warm starts

    def build(self, p, n, m, w, part=None):
        """Per world (H, g, C, l, u, active) of the QP over the active anchors; a (B, 7) `w` is a
        generalized force (root wrench + hinge torque, needs `part`)."""
        out = []
        for b in range(len(p)):
            act = np.flatnonzero(m[b])
            if not len(act) or not (np.isfinite(p[b, act]).all() and np.isfinite(n[b, act]).all()
                                    and np.isfinite(w[b]).all()):
                out.append(None)
                continue
            G = wrench_matrix(p[b, act])
            if w.shape[1] == 7:  # generalized force: add the hinge row (top part's torque about the hinge axis)
                from fold_warp.kernels.types import HINGE_AXIS  # here: `import fold_warp.field` stays Warp-free

                if part is None:
                    raise AllocationError("a 7-d generalized force needs the anchors' part ids")
                top = (np.asarray(part)[act] == 0).astype(float)
                G = np.concatenate([G, (np.asarray(HINGE_AXIS) @ G[3:6] * np.repeat(top, 3))[None]], 0)
            C, lo, hi = admissible_set(n[b, act], self.mu, self.fmax)
            k = len(act)
            Cb = np.zeros((5 * k, 3 * k))
            for i in range(k):
                Cb[5 * i:5 * i + 5, 3 * i:3 * i + 3] = C[i]
            lo, hi = lo.reshape(-1), hi.reshape(-1)
            H = G.T @ G + self.lam * np.eye(3 * k)
            g = -G.T @ w[b]
            lo = np.where(np.isinf(lo), -1e30, lo)
            out.append((H, g, Cb, lo, hi, act))
        return out

    def __call__(self, p, n, m, w, warm: bool = False, part=None):
        proxqp = _import_proxqp()
        B, N, _ = p.shape
        probs = self.build(p, n, m, w, part)
        forces = np.zeros((B, N, 3))
        status = np.zeros(B, dtype=int)
        iters = np.zeros(B, dtype=int)
        gap = np.zeros(B)
        qps = proxqp.dense.BatchQP()
        idx = []
        for b, pr in enumerate(probs):
            if pr is None:
                status[b] = 3 if not m[b].any() else 2
                continue
            H, g, C, lo, hi, act = pr
            qp = qps.init_qp_in_place(H.shape[0], 0, C.shape[0])
            s = qp.settings
            s.eps_abs, s.eps_rel, s.eps_primal_inf, s.eps_dual_inf = self.eps_abs, 0.0, 1e-14, 1e-14
            s.max_iter = self.max_iter
            s.verbose = False
            qp.init(H, g, None, None, C, lo, hi)
            prev = self._prev.get(b)
            if warm and prev is not None and prev[0] == act.tobytes() and len(prev[1]) == H.shape[0]:
                s.initial_guess = proxqp.InitialGuess.WARM_START
                idx.append((b, pr, (prev[1], prev[2], prev[3])))
            else:
                s.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
                idx.append((b, pr, None))
        if not idx:
            return forces, AllocationInfo(status, iters, np.zeros(B), gap)
        with _openmp_threads(1):
            for i, (_, _, guess) in enumerate(idx):
                if guess is not None:
                    qps.get(i).solve(*guess)
            cold = [i for i, (_, _, guess) in enumerate(idx) if guess is None]
            if cold:
                if len(cold) == len(idx):
                    proxqp.dense.solve_in_parallel(qps, num_threads=self.threads)
                else:
                    for i in cold:
                        qps.get(i).solve()
        solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        for i, (b, pr, _) in enumerate(idx):
            qp = qps.get(i)
            res = qp.results
            act = pr[5]
            x = np.asarray(res.x)
            forces[b, act] = x.reshape(-1, 3)
            iters[b] = res.info.iter
            gap[b] = res.info.duality_gap
            status[b] = 0 if res.info.status == solved else 4
            self._prev[b] = (act.tobytes(), x.copy(), np.asarray(res.y).copy(), np.asarray(res.z).copy())
        obj = objective(forces, p, w[:, :6], self.lam) if w.shape[1] == 6 else np.zeros(B)
        return forces, AllocationInfo(status, iters, obj, gap)

    @staticmethod
    def kkt_residual(H, g, C, lo, hi, x, z) -> float:
        """Independent check of a ProxSuite answer: stationarity, feasibility, complementarity."""
        stat = np.abs(H @ x + g + C.T @ z).max()
        cx = C @ x
        feas = np.maximum(np.maximum(lo - cx, cx - hi), 0).max()
        fin_lo, fin_hi = np.abs(lo) < 1e20, np.abs(hi) < 1e20
        zp, zn = np.maximum(z, 0.0), np.minimum(z, 0.0)
        # a multiplier may only push against a finite bound, and only when that bound is active
        sign = max(np.abs(zp[~fin_hi]).max(initial=0.0), np.abs(zn[~fin_lo]).max(initial=0.0))
        comp = max(np.abs(zp[fin_hi] * (hi - cx)[fin_hi]).max(initial=0.0),
                   np.abs(zn[fin_lo] * (lo - cx)[fin_lo]).max(initial=0.0))
        return float(max(stat, feas, comp, sign))


_WARP_CACHE = {}


def allocate(anchor_pos, anchor_normal, mask, wrench, *, mu: float = MU, fmax: float = FMAX, lam: float = LAM,
             solver: str = "warp", device: str | None = None, max_iter: int | None = None, return_info: bool = False):
    """Forces (B, N, 3) in the object frame for anchors (B, N, 3), inward normals (B, N, 3), mask
    (B, N) and wrenches (B, 6) [force N; torque N m about the object origin]. NumPy or torch in, the
    same type out (torch keeps its device and float dtype)."""
    p, n, m, w = _check_inputs(anchor_pos, anchor_normal, mask, wrench)
    if not (mu > 0 and fmax > 0 and lam > 0):
        raise AllocationError(f"allocate: mu, fmax and lam must be positive (got {mu}, {fmax}, {lam})")
    if solver == "warp":
        key = (p.shape[0], p.shape[1], device, mu, fmax, lam, max_iter)
        alloc = _WARP_CACHE.get(key)
        if alloc is None:
            alloc = WarpAllocator(p.shape[0], p.shape[1], device, mu, fmax, lam, max_iter or 30)
            _WARP_CACHE.clear()
            _WARP_CACHE[key] = alloc
        f, info = alloc(p, n, m, w)
    elif solver == "proxsuite":
        f, info = ProxSuiteAllocator(mu, fmax, lam, max_iter=max_iter or 10000)(p, n, m, w)
    else:
        raise AllocationError(f"allocate: solver {solver!r}; expected 'warp' or 'proxsuite'")
    out = _to_input_type(anchor_pos, f)
    return (out, info) if return_info else out
