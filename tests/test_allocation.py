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
        H, g, C, lo, hi, act, _ = pr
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


def test_edge_basis_gives_the_same_field():
    P, Nn, mask, w = _instances("waffleiron", 3, 6)
    fi, _ = ProxSuiteAllocator(eps_abs=1e-10)(P, Nn, mask, w)
    fe, ie = ProxSuiteAllocator(eps_abs=1e-10, basis="edges")(P, Nn, mask, w)
    oi, oe = objective(fi, P, w), objective(fe, P, w)
    assert (np.abs(oi - oe) <= 1e-4 * oi + 1e-7).all()
    assert violation(fe, Nn, mask).max() < 1e-6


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
