"""The allocation QP: the Warp interior-point solver against ProxSuite, degenerate cases, inputs."""

import numpy as np
import pytest

from fold_warp.assets.objects import get_object
from fold_warp.field import AllocationError, allocate
from fold_warp.field.allocation import ProxSuiteAllocator, WarpAllocator, objective, violation

LIMITS = np.array([125.0, 125.0, 125.0, 15.0, 15.0, 15.0])  # 5 x (25 N, 3 N m)


def _instances(obj_name, B, seed):
    rng = np.random.default_rng(seed)
    A = get_object(obj_name).sample_anchors(256, seed)
    P, Nn = np.tile(A.pos, (B, 1, 1)), np.tile(A.normal, (B, 1, 1))
    mask = np.zeros((B, 256), bool)
    for b in range(B):
        k = int(rng.integers(5, 151))
        if b % 2:  # a contact patch: the anchors nearest to a point
            c = A.pos[rng.integers(256)]
            idx = np.argsort(np.linalg.norm(A.pos - c, axis=1))[:k]
        else:
            idx = rng.choice(256, k, replace=False)
        mask[b, idx] = True
    w = rng.uniform(-1, 1, (B, 6)) * LIMITS * rng.choice([0.02, 0.2, 1.0], (B, 1))
    return P, Nn, mask, w


@pytest.mark.parametrize("obj_name", ["box", "ketchup", "notebook"])
def test_warp_solver_matches_proxsuite_at_tight_tolerance(obj_name):
    P, Nn, mask, w = _instances(obj_name, 12, {"box": 0, "ketchup": 1, "notebook": 2}[obj_name])
    fw, iw = allocate(P, Nn, mask, w, solver="warp", device="cpu", return_info=True)
    fp, ip = ProxSuiteAllocator(eps_abs=1e-10)(P, Nn, mask, w)
    assert (ip.status == 0).all()
    ow, op = objective(fw, P, w), objective(fp, P, w)
    close = (np.abs(ow - op) <= 1e-3 * np.abs(op)) | (np.abs(ow - op) <= 1e-6)
    assert close.all(), (ow, op)
    assert violation(fw, Nn, mask).max() < 1e-4 * 100.0
    assert (fw[~mask] == 0.0).all()
    assert (iw.iterations <= 30).all() and (iw.status <= 1).all()
    assert (iw.gap >= 0).all() and np.median(iw.gap) < 1e-6  # duality-gap certificates


def test_proxsuite_answer_satisfies_an_independent_kkt_check():
    P, Nn, mask, w = _instances("mixer", 4, 3)
    solver = ProxSuiteAllocator(eps_abs=1e-10)
    probs = solver.build(P, Nn, mask, w)
    _, info = solver(P, Nn, mask, w)
    for b, pr in enumerate(probs):
        H, g, C, lo, hi, act = pr
        _, x, _, z = solver._prev[b]
        scale = max(1.0, np.abs(g).max())
        assert ProxSuiteAllocator.kkt_residual(H, g, C, lo, hi, x, z) < 1e-6 * scale
    assert (info.status == 0).all()


def test_degenerate_worlds():
    P, Nn, mask, w = _instances("box", 4, 5)
    mask[0] = False  # no active anchor
    w[1, 2] = np.nan  # non-finite wrench
    P[2, ~mask[2]] = np.nan  # NaN only where masked: ignored
    f, info = allocate(P, Nn, mask, w, solver="warp", device="cpu", return_info=True)
    assert (f[0] == 0).all() and info.status[0] == 3
    assert (f[1] == 0).all() and info.status[1] == 2 and info.n_nonfinite == 1
    assert np.isfinite(f[2]).all() and info.status[2] <= 1
    fp, ip = allocate(P, Nn, mask, w, solver="proxsuite", return_info=True)
    assert ip.status[0] == 3 and ip.status[1] == 2 and (fp[:2] == 0).all()


def test_unreachable_wrench_gets_the_best_constrained_fit():
    A = get_object("box").sample_anchors(256, 0)
    face = np.isclose(A.normal[:, 1], -1.0)  # anchors whose inward normal is -y: the bottom face
    P, Nn = A.pos[None], A.normal[None]
    mask = face[None]
    w = np.array([[0.0, 30.0, 0.0, 0.0, 0.0, 0.0]])  # pulling along +y: no push can do it
    f, info = allocate(P, Nn, mask, w, solver="warp", device="cpu", return_info=True)
    np.testing.assert_allclose(f, 0.0, atol=1e-6)
    np.testing.assert_allclose(objective(f, P, w), 0.5 * 30.0 ** 2, rtol=1e-9)
    w2 = np.array([[0.0, -30.0, 0.0, 0.0, 0.0, 0.0]])  # pushing: reachable, fit almost exactly
    f2 = allocate(P, Nn, mask, w2, solver="warp", device="cpu")
    np.testing.assert_allclose(f2.sum(1)[0], w2[0, :3], atol=0.05)


def test_warm_start_reproduces_the_solution_in_fewer_iterations():
    P, Nn, mask, w = _instances("laptop", 6, 4)
    solver = WarpAllocator(6, 256, "cpu")
    f1, i1 = solver(P, Nn, mask, w)
    f2, i2 = solver(P, Nn, mask, w * 1.01, warm=True)
    f3, _ = WarpAllocator(6, 256, "cpu")(P, Nn, mask, w * 1.01)
    o2, o3 = objective(f2, P, w * 1.01), objective(f3, P, w * 1.01)
    assert (np.abs(o2 - o3) <= 1e-3 * o3 + 1e-6).all()
    assert i2.iterations.sum() <= i1.iterations.sum()


def test_warm_steps_bound_the_warm_attempt():
    """`warm_steps` is the warm attempt's Newton budget: 0 solves every world cold (the cold solve's
    iterations and forces exactly); a world the warm point does not certify within the budget runs
    the cold path after it (the cold solve's interior-point iterations, its Newton steps plus at
    most the budget); every variant certifies the same optimum."""
    P, Nn, mask, w = _instances("box", 12, 4)
    w2 = w * 1.05 * (1 + 0.5 * np.random.default_rng(0).uniform(-1, 1, w.shape))
    f_cold, i_cold = WarpAllocator(12, 256, "cpu")(P, Nn, mask, w2)
    out = {}
    for ws in (0, 3, 8):
        s = WarpAllocator(12, 256, "cpu", warm_steps=ws)
        s(P, Nn, mask, w)
        out[ws] = s(P, Nn, mask, w2, warm=True)
    f0, i0 = out[0]
    np.testing.assert_array_equal(f0, f_cold)
    np.testing.assert_array_equal(i0.iterations, i_cold.iterations)
    np.testing.assert_array_equal(i0.newton_steps, i_cold.newton_steps)
    i3, i8 = out[3][1], out[8][1]
    fell = i3.iterations > 0
    assert 0 < fell.sum() < 12 and (i8.iterations == 0).all()  # 3 steps certify some worlds warm, 8 all
    np.testing.assert_array_equal(i3.iterations[fell], i_cold.iterations[fell])
    assert (i3.newton_steps[fell] <= i_cold.newton_steps[fell] + 3).all()
    assert (i3.newton_steps[~fell] <= 3).all()
    for ws, (f, i) in out.items():
        assert (i.status == 0).all()
        # each Newton run evaluates its start, then at least once a step (line-search trials): a warm
        # world that fell back ran two
        runs = 1 + ((i.iterations > 0) & (ws > 0))
        assert (i.dual_evals >= i.newton_steps + runs).all()
        np.testing.assert_allclose(objective(f, P, w2), objective(f_cold, P, w2), rtol=1e-6, atol=1e-9)
    with pytest.raises(AllocationError, match="warm_steps"):
        WarpAllocator(2, 256, "cpu", warm_steps=-1)


def test_inputs_are_checked():
    P, Nn, mask, w = _instances("box", 2, 0)
    with pytest.raises(AllocationError, match=r"wrench must be \(B, 6\)"):
        allocate(P, Nn, mask, w[:, :3])
    with pytest.raises(AllocationError, match="mask must be"):
        allocate(P, Nn, mask[:, :10], w)
    with pytest.raises(AllocationError, match="unit vectors"):
        allocate(P, Nn * 2.0, mask, w)
    with pytest.raises(AllocationError, match="millimetres"):
        allocate(P * 1000.0, Nn, mask, w)
    with pytest.raises(AllocationError, match="solver"):
        allocate(P, Nn, mask, w, solver="osqp")


def test_torch_in_torch_out():
    torch = pytest.importorskip("torch")
    P, Nn, mask, w = _instances("box", 2, 0)
    f = allocate(torch.tensor(P, dtype=torch.float32), torch.tensor(Nn), torch.tensor(mask), torch.tensor(w),
                 device="cpu")
    assert isinstance(f, torch.Tensor) and f.dtype == torch.float32 and f.shape == (2, 256, 3)
    ref = allocate(P, Nn, mask, w, device="cpu")
    assert isinstance(ref, np.ndarray)
    np.testing.assert_allclose(f.numpy(), ref, atol=1e-3)


# ------------------------------------------------------------------ the tiled solver (one block per world)
def _check_certified(f, info, P, Nn, mask, w, fp=None):
    """Certified (status 0), feasible, info consistent with the forces, and as good as ProxSuite."""
    assert (info.status == 0).all(), info.status
    obj = objective(f, P, w)
    np.testing.assert_allclose(info.objective, obj, rtol=1e-9, atol=1e-12)
    assert (info.gap >= 0).all() and (info.gap <= 1e-9 * obj + 1e-14 * (1 + (w ** 2).sum(1))).all()
    assert violation(f, Nn, mask).max() < 1e-9
    assert (f[~mask] == 0.0).all()
    if fp is not None:
        op = objective(fp, P, w)
        assert (obj <= op * (1 + 1e-6) + 1e-9).all(), (obj - op) / np.maximum(op, 1e-12)


def test_tiled_solver_hard_instances_are_certified():
    """Unreachable wrenches, every anchor active, degenerate geometry: all certified, at least as
    good as ProxSuite at a tight tolerance."""
    A = get_object("box").sample_anchors(256, 0)
    rng = np.random.default_rng(11)
    B = 10
    P, Nn = np.tile(A.pos, (B, 1, 1)), np.tile(A.normal, (B, 1, 1))
    mask = np.zeros((B, 256), bool)
    w = np.zeros((B, 6))
    bottom = np.isclose(A.normal[:, 1], -1.0)
    mask[0], w[0] = bottom, [0.0, 30.0, 0.0, 0.0, 0.0, 0.0]  # pull: no push can do it
    mask[1], w[1] = bottom, [40.0, -30.0, 10.0, 8.0, -6.0, 4.0]  # partly reachable, large torque
    mask[2], w[2] = True, LIMITS * rng.uniform(-1, 1, 6)  # all 256 anchors active
    mask[3], w[3] = True, LIMITS * 40.0 * rng.uniform(-1, 1, 6)  # beyond every anchor's fmax
    mask[4, :6], w[4] = True, LIMITS * rng.uniform(-1, 1, 6)
    P[4, :6] = P[4, 0]  # six anchors at one point: no torque authority
    mask[5, :40], w[5] = True, LIMITS * rng.uniform(-1, 1, 6)
    Nn[5, :40] = Nn[5, 0]  # one normal for all: a single cone
    mask[6, :30], w[6] = True, LIMITS * rng.uniform(-1, 1, 6)
    P[6, :30] = np.linspace(-0.05, 0.05, 30)[:, None] * np.array([1.0, 0.0, 0.0])  # colinear anchors
    mask[7, :1], w[7] = True, [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]  # one anchor
    mask[8, rng.choice(256, 60, replace=False)], w[8] = True, 0.0  # zero wrench: zero field
    mask[9, rng.choice(256, 100, replace=False)], w[9] = True, LIMITS * 1e-4 * rng.uniform(-1, 1, 6)  # tiny
    Nn /= np.linalg.norm(Nn, axis=-1, keepdims=True)
    f, info = WarpAllocator(B, 256, "cpu")(P, Nn, mask, w)
    fp, ip = ProxSuiteAllocator(eps_abs=1e-10)(P, Nn, mask, w)
    _check_certified(f, info, P, Nn, mask, w, fp)
    np.testing.assert_allclose(f[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(f[8], 0.0, atol=1e-12)


def test_tiled_solver_budget_exhausted_is_flagged_and_feasible():
    P, Nn, mask, w = _instances("box", 8, 12)
    f, info = WarpAllocator(8, 256, "cpu", max_iter=1, ipm_first=1, ipm_more=1, newton_steps=1)(P, Nn, mask, w)
    assert (info.status == 1).any()
    assert np.isfinite(f).all() and violation(f, Nn, mask).max() < 1e-9 and (f[~mask] == 0).all()
    obj = objective(f, P, w)
    np.testing.assert_allclose(info.objective, obj, rtol=1e-9, atol=1e-12)
    fc, _ = WarpAllocator(8, 256, "cpu")(P, Nn, mask, w)
    # the certificate still bounds the distance to the optimum
    assert (obj - objective(fc, P, w) <= info.gap * (1 + 1e-9) + 1e-12).all()


def test_tiled_warm_start_from_previous_dual_and_reset():
    P, Nn, mask, w = _instances("laptop", 8, 4)
    s = WarpAllocator(8, 256, "cpu")
    _, i1 = s(P, Nn, mask, w)
    assert (i1.status == 0).all() and (i1.iterations > 0).all()
    rng = np.random.default_rng(0)
    w2 = w * (1 + 0.05 * rng.normal(size=w.shape))
    m2 = mask.copy()
    m2[:, :3] = ~m2[:, :3]  # the contact map changes a little
    f2, i2 = s(P, Nn, m2, w2, warm=True)
    fc, ic = WarpAllocator(8, 256, "cpu")(P, Nn, m2, w2)
    _check_certified(f2, i2, P, Nn, m2, w2)
    o2, oc = objective(f2, P, w2), objective(fc, P, w2)
    assert (np.abs(o2 - oc) <= 1e-8 * oc + 1e-12).all()
    assert i2.iterations.sum() < ic.iterations.sum() and (i2.newton_steps <= 8).all()
    # reset worlds start cold; a garbage warm start (NaN, huge) is harmless
    s.reset_worlds(np.arange(8) < 2)
    _, i3 = s(P, Nn, m2, w2, warm=True)
    assert (i3.iterations[:2] > 0).all() and (i3.iterations[2:] == 0).all()
    import warp as wp

    from fold_warp.kernels.types import vec6d

    nu = np.zeros((8, 6))
    nu[:4] = np.nan
    nu[4:] = 1e6
    s.work["NU"].assign(wp.array(nu, dtype=vec6d, device="cpu"))
    s.work["WOK"].fill_(1)
    f4, i4 = s(P, Nn, m2, w2, warm=True)
    _check_certified(f4, i4, P, Nn, m2, w2)
    np.testing.assert_allclose(objective(f4, P, w2), oc, rtol=1e-8, atol=1e-12)


def test_tiled_multi_lane_blocks_match_one_lane():
    """The cooperative path (lanes over slots, block reductions) on Warp's CPU fibers."""
    import warp as wp

    P, Nn, mask, w = _instances("ketchup", 6, 8)
    f1, i1 = WarpAllocator(6, 256, "cpu")(P, Nn, mask, w)
    old = wp.config.enable_cpu_blocks
    wp.config.enable_cpu_blocks = True
    try:
        s = WarpAllocator(6, 256, "cpu", block_dim=16)
        f16, i16 = s(P, Nn, mask, w)
        f16w, i16w = s(P, Nn, mask, w * 1.02, warm=True)
    finally:
        wp.config.enable_cpu_blocks = old
    np.testing.assert_allclose(f16, f1, atol=1e-6)
    _check_certified(f16, i16, P, Nn, mask, w)
    _check_certified(f16w, i16w, P, Nn, mask, w * 1.02)
    assert (i16w.iterations == 0).all()


def test_old_ipm_kernel_still_available():
    P, Nn, mask, w = _instances("box", 4, 9)
    f, info = WarpAllocator(4, 256, "cpu", method="ipm")(P, Nn, mask, w)
    fn, _ = WarpAllocator(4, 256, "cpu")(P, Nn, mask, w)
    o, on = objective(f, P, w), objective(fn, P, w)
    assert (on <= o * (1 + 1e-6) + 1e-9).all()
    with pytest.raises(AllocationError, match="method"):
        WarpAllocator(4, 256, "cpu", method="admm")


_OMP_PROBE = r"""
import json, os, sys
seen = {}


class Spy:  # records the environment at the moment ProxSuite is imported
    def find_spec(self, name, path=None, target=None):
        if name == "proxsuite":
            seen["omp"] = os.environ.get("OMP_NUM_THREADS")


sys.meta_path.insert(0, Spy())
import numpy as np
import torch  # noqa: F401  (as in training: torch's libgomp.so.1 loads before ProxSuite)

import fold_warp.field.allocation as A
from fold_warp.field.allocation import ProxSuiteAllocator, _gomp, _openmp_threads

calls = []


class Solving:  # the team size the solves run with
    def __init__(self, n):
        self.cm = _openmp_threads(n)

    def __enter__(self):
        self.cm.__enter__()
        calls.append(_gomp().omp_get_max_threads())

    def __exit__(self, *exc):
        return self.cm.__exit__(*exc)


A._openmp_threads = Solving
rng = np.random.default_rng(0)
P = rng.normal(0, 0.05, (3, 8, 3))
N = -P / np.linalg.norm(P, axis=-1, keepdims=True)
f, info = ProxSuiteAllocator(threads=2)(P, N, np.ones((3, 8), bool), rng.normal(size=(3, 6)))
lib = _gomp()
before = lib.omp_get_max_threads()
with _openmp_threads(1):
    inside = lib.omp_get_max_threads()
print(json.dumps({"at_import": seen.get("omp"), "after": os.environ.get("OMP_NUM_THREADS"), "status": info.status.tolist(),
                  "before": before, "inside": inside, "restored": lib.omp_get_max_threads(),
                  "solving": calls}))
"""


def test_proxsuite_openmp_threads_do_not_oversubscribe():
    """With OMP_NUM_THREADS unset, ProxSuite is imported with it set to 1 (for the import only: the
    environment is unchanged after), and its solves run with the calling thread's OpenMP team size 1,
    restored afterwards; solve_in_parallel gets its thread count explicitly."""
    import json
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", _OMP_PROBE], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["at_import"] == "1" and r["after"] is None
    assert r["status"] == [0, 0, 0]
    assert r["inside"] == 1 and r["restored"] == r["before"]
    assert r["solving"] == [1]
