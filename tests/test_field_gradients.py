"""Gradients through the allocation QP (fold_warp.field.gradients): the implicit-function backward
against central finite differences of the solver, torch.autograd.gradcheck, and differentiation of
ProxSuite's KKT solution on its own active set."""

import numpy as np
import pytest
import torch

from fold_warp.field import allocate
from fold_warp.field.allocation import LAM, MU, FMAX, ProxSuiteAllocator, tangent_basis
from fold_warp.field.gradients import (_project_warp, allocate_differentiable, corrective_wrench_torch,
                                       dual_residual, field_from_object_state, project_pyramid_jac_torch,
                                       project_pyramid_torch)
from test_allocation import LIMITS, _instances


def _random_instances(B, N, k, seed, scale=0.3):
    """Anchors in a 10 cm cube with random unit normals, k active, wrenches up to `scale` x limits."""
    rng = np.random.default_rng(seed)
    P = rng.uniform(-0.05, 0.05, (B, N, 3))
    Nn = rng.normal(size=(B, N, 3))
    Nn /= np.linalg.norm(Nn, axis=-1, keepdims=True)
    mask = np.zeros((B, N), bool)
    for b in range(B):
        mask[b, rng.choice(N, k, replace=False)] = True
    w = rng.uniform(-1, 1, (B, 6)) * LIMITS * scale
    return P, Nn, mask, w


def _t(*a):
    return [torch.tensor(x) for x in a]


def _local_points(f_nu_arg_P, Nn, mask, nu):
    """Local-frame arguments v = R^T (-G^T nu / lam) of the active anchors' projections."""
    P = f_nu_arg_P
    u = -(nu[:, None, :3] + np.cross(np.broadcast_to(nu[:, None, 3:], P.shape), P)) / LAM
    R = tangent_basis(Nn)
    v = np.einsum("bnji,bnj->bni", R, u)
    return v[mask]


def _kink_margin(v, mu=MU, fmax=FMAX):
    """Smallest distance (relative to |v|) of the projections' arguments to an active-set boundary:
    the normal value before clamping to 0 / fmax, and each tangent against its limit mu x_n."""
    v = np.asarray(v)
    a1, a2 = np.abs(v[:, 1]), np.abs(v[:, 2])
    lo, hi = np.minimum(a1, a2), np.maximum(a1, a2)
    xn = (v[:, 0] + mu * (lo + hi)) / (1 + 2 * mu * mu)
    x1 = (v[:, 0] + mu * hi) / (1 + mu * mu)
    xn = np.where(mu * xn >= lo, np.where(mu * x1 >= hi, v[:, 0], x1), xn)  # before the clamp
    d = np.abs(xn)
    inside = (xn > 0) & (xn < fmax)
    d = np.minimum(d, np.abs(xn - fmax))
    d = np.minimum(d, np.where(inside, np.minimum(np.abs(a1 - mu * xn), np.abs(a2 - mu * xn)), np.inf))
    return d.min() / max(1.0, np.abs(v).max())


def _vjp_dot(P, Nn, mask, w, U, dP, dW, dN=None):
    """sum(U * J d) through the autograd backward: (grad of <U, f>) . (dP, dW, dN)."""
    p, n, m, wt = _t(P, Nn, mask, w)
    p.requires_grad_(True)
    wt.requires_grad_(True)
    n.requires_grad_(dN is not None)
    f = allocate_differentiable(p, n, m, wt)
    (f * torch.tensor(U)).sum().backward()
    out = (p.grad.numpy() * dP).sum(axis=(1, 2)) + (wt.grad.numpy() * dW).sum(1)
    if dN is not None:
        out = out + (n.grad.numpy() * dN).sum(axis=(1, 2))
    return out, f.detach().numpy()


def _fd(P, Nn, mask, w, U, dP, dW, dN=None, h=1e-6):
    """Central difference of <U, f> along (dP, dW, dN), the Warp solver at its tight default tolerance."""
    dN = np.zeros_like(Nn) if dN is None else dN
    fp = allocate(P + h * dP, Nn + h * dN, mask, w + h * dW, device="cpu")
    fm = allocate(P - h * dP, Nn - h * dN, mask, w - h * dW, device="cpu")
    return ((fp - fm) * U).sum(axis=(1, 2)) / (2 * h)


def _directions(P, w, seed):
    rng = np.random.default_rng(seed)
    U = rng.normal(size=P.shape)
    dP = rng.normal(size=P.shape) * 0.01  # cm-scale anchor motions
    dW = rng.normal(size=w.shape) * LIMITS * 0.01
    return U, dP, dW


def test_warp_projection_and_jacobian_match_the_torch_reference():
    rng = np.random.default_rng(0)
    v = torch.tensor(rng.normal(size=(4000, 3)) * rng.choice([0.1, 10.0, 300.0], (4000, 1)))
    x, J = _project_warp(v, MU, FMAX)
    torch.testing.assert_close(x, project_pyramid_torch(v, MU, FMAX), rtol=1e-13, atol=1e-12)
    torch.testing.assert_close(J, project_pyramid_jac_torch(v, MU, FMAX), rtol=1e-13, atol=1e-13)
    # and J is the derivative of the projection off the kinks (central differences)
    h = 1e-7
    for j in range(3):
        e = torch.zeros(3, dtype=v.dtype)
        e[j] = h
        fd = (project_pyramid_torch(v + e, MU, FMAX) - project_pyramid_torch(v - e, MU, FMAX)) / (2 * h)
        err = (fd - J[:, :, j]).abs().max(-1).values
        assert (err < 1e-5).float().mean() > 0.995  # a few points lie within h of a kink


@pytest.mark.parametrize("src", ["random", "box", "ketchup"])
def test_forward_is_the_solvers_optimum(src):
    P, Nn, mask, w = _random_instances(6, 40, 12, 1) if src == "random" else _instances(src, 6, 3)
    f, nu, res = allocate_differentiable(*_t(P, Nn, mask, w), return_dual=True)
    f = f.numpy()
    f0 = allocate(P, Nn, mask, w, device="cpu")
    assert np.abs(f - f0).max() < 1e-7
    assert (res.numpy() <= 1e-12 * (1 + np.linalg.norm(w, axis=1))).all()
    assert (f[~mask] == 0).all()
    torch.testing.assert_close(dual_residual(nu, *_t(P, Nn, mask, w)), torch.zeros(6, 6, dtype=torch.float64),
                               atol=1e-10, rtol=0)


@pytest.mark.parametrize("src", ["random", "box", "ketchup", "notebook"])
def test_backward_matches_central_differences_of_the_solver(src):
    B = 6
    if src == "random":
        P, Nn, mask, w = _random_instances(B, 48, 16, 2)
    else:
        P, Nn, mask, w = _instances(src, B, {"box": 4, "ketchup": 5, "notebook": 6}[src])
    errs = []
    for s in range(2):
        U, dP, dW = _directions(P, w, 10 + s)
        ad, _ = _vjp_dot(P, Nn, mask, w, U, dP, dW)
        fd = _fd(P, Nn, mask, w, U, dP, dW)
        errs.append(np.abs(ad - fd) / np.maximum(1.0, np.abs(fd)))
    err = np.max(errs, 0)
    # a finite-difference step can straddle an active-set change: allow one world in B, report
    assert np.sort(err)[-2] < 1e-5, err
    assert np.median(err) < 1e-6, err


def test_backward_to_the_normals_matches_central_differences():
    P, Nn, mask, w = _random_instances(4, 30, 10, 7)
    rng = np.random.default_rng(3)
    U, dP, dW = _directions(P, w, 4)
    dN = rng.normal(size=Nn.shape) * 0.05
    ad, _ = _vjp_dot(P, Nn, mask, w, U, 0 * dP, 0 * dW, dN)
    fd = _fd(P, Nn, mask, w, U, 0 * dP, 0 * dW, dN)
    np.testing.assert_allclose(ad, fd, rtol=1e-5, atol=1e-5)


def _smooth_small_instance(B=2, N=6, k=5):
    """A small random instance whose anchors are all away from their projections' kinks."""
    for seed in range(200):
        P, Nn, mask, w = _random_instances(B, N, k, 100 + seed, scale=0.05)
        _, nu, _ = allocate_differentiable(*_t(P, Nn, mask, w), return_dual=True)
        v = _local_points(P, Nn, mask, nu.numpy())
        x = project_pyramid_torch(torch.tensor(v), MU, FMAX).numpy()
        if (x[:, 0] > 1e-3).sum() >= 3 and _kink_margin(v) > 1e-3:
            return P, Nn, mask, w
    raise AssertionError("no smooth instance found")


def test_gradcheck_float64_small_instances():
    P, Nn, mask, w = _smooth_small_instance()
    p, n, wt = (torch.tensor(x, requires_grad=True) for x in (P, Nn, w))
    m = torch.tensor(mask)
    assert torch.autograd.gradcheck(lambda pp, nn, ww: allocate_differentiable(pp, nn, m, ww), (p, n, wt),
                                    eps=1e-7, atol=1e-5, rtol=1e-5)


def _proxsuite_kkt_jvp(P, Nn, mask, w, dP, dW, act_tol=1e-6):
    """Directional derivative of ProxSuite's solution: the active set from ProxSuite's duals
    (|z| > act_tol max |z|: with lam = 1e-4 the multipliers are O(lam |f|), so an absolute
    threshold misses active rows), then the implicit-function formula on the reduced KKT system
        [H  C_A^T; C_A  0] [dx; dz] = [-(dH x + dg); 0],
    dH x + dg = dG^T (G x - w) + G^T dG x - G^T dw (the bounds do not move with p or w). A least-
    squares solve: with several facets active at an apex C_A is rank deficient (dx is still unique,
    H being positive definite)."""
    from fold_warp.field.allocation import wrench_matrix

    solver = ProxSuiteAllocator(eps_abs=1e-11)
    probs = solver.build(P, Nn, mask, w)
    f, info = solver(P, Nn, mask, w)
    assert (info.status == 0).all()
    out = np.zeros_like(P)
    for b, pr in enumerate(probs):
        H, g, C, lo, hi, act = pr
        _, x, _, z = solver._prev[b]
        A = C[np.abs(z) > act_tol * np.abs(z).max(initial=1e-300)]
        G = wrench_matrix(P[b, act])
        dG = wrench_matrix(dP[b, act]) - wrench_matrix(np.zeros_like(dP[b, act]))  # G is affine in p
        r = G @ x - w[b]
        rhs = -(dG.T @ r + G.T @ (dG @ x) - G.T @ dW[b])
        n, q = H.shape[0], A.shape[0]
        K = np.block([[H, A.T], [A, np.zeros((q, q))]])
        sol = np.linalg.lstsq(K, np.concatenate([rhs, np.zeros(q)]), rcond=None)[0]
        out[b, act] = sol[:n].reshape(-1, 3)
    return out, f


@pytest.mark.parametrize("src", ["random", "box", "mixer"])
def test_backward_agrees_with_differentiating_proxsuites_kkt_solution(src):
    B = 5
    if src == "random":
        P, Nn, mask, w = _random_instances(B, 40, 14, 8)
    else:
        P, Nn, mask, w = _instances(src, B, {"box": 9, "mixer": 10}[src])
        # keep the dense KKT systems small (ProxSuite at eps 1e-11 on up to 150 anchors is slow)
        for b in range(B):
            idx = np.flatnonzero(mask[b])
            mask[b, idx[40:]] = False
    U, dP, dW = _directions(P, w, 20)
    ad, f = _vjp_dot(P, Nn, mask, w, U, dP, dW)
    jvp, fp = _proxsuite_kkt_jvp(P, Nn, mask, w, dP, dW)
    kkt = (jvp * U).sum(axis=(1, 2))
    assert np.abs(f - fp).max() < 1e-3  # ProxSuite's primal is only as good as its tolerance
    np.testing.assert_allclose(ad, kkt, rtol=1e-4, atol=1e-4)


def test_degenerate_worlds_give_zero_forces_and_zero_gradients():
    P, Nn, mask, w = _random_instances(3, 20, 8, 11)
    mask[1] = False  # no active anchor
    P[2, np.flatnonzero(mask[2])[0], 0] = np.nan  # non-finite input
    p, n, wt = (torch.tensor(x, requires_grad=True) for x in (P, Nn, w))
    f = allocate_differentiable(p, n, torch.tensor(mask), wt)
    assert torch.isfinite(f).all() and (f[1:] == 0).all() and (f[0] != 0).any()
    f.square().sum().backward()
    for g in (p.grad, n.grad, wt.grad):
        assert torch.isfinite(g).all() and (g[1:] == 0).all()
    assert (wt.grad[0] != 0).any()


def test_float32_in_float32_out():
    P, Nn, mask, w = _random_instances(2, 20, 8, 12)
    p, n, wt = (torch.tensor(x, dtype=torch.float32) for x in (P, Nn, w))
    wt.requires_grad_(True)
    f = allocate_differentiable(p, n, torch.tensor(mask), wt)
    assert f.dtype == torch.float32
    f.sum().backward()
    assert wt.grad.dtype == torch.float32 and torch.isfinite(wt.grad).all()


def _states(B, seed):
    rng = np.random.default_rng(seed)

    def quat():
        q = rng.normal(size=(B, 4))
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    s = {"pos": rng.normal(size=(B, 3)) * 0.01, "quat": quat(), "linvel": rng.normal(size=(B, 3)) * 0.1,
         "angvel": rng.normal(size=(B, 3)) * 0.5}
    s.update(tpos=s["pos"] + rng.normal(size=(B, 3)) * 0.01, tquat=quat(), tlinvel=rng.normal(size=(B, 3)) * 0.1,
             tangvel=rng.normal(size=(B, 3)) * 0.5)
    s["tquat"][: B // 2] = s["quat"][: B // 2] + rng.normal(size=(B // 2, 4)) * 0.02  # small rotation errors
    s["tquat"] /= np.linalg.norm(s["tquat"], axis=1, keepdims=True)
    return s


def test_corrective_wrench_torch_matches_the_kernel_and_its_tape():
    import warp as wp

    from fold_warp.kernels.types import vec6
    from fold_warp.kernels.wrench import corrective_wrench
    from fold_warp.sim.batch import init_warp

    init_warp()
    B = 64
    s = _states(B, 0)
    keys = ("pos", "quat", "linvel", "angvel", "tpos", "tquat", "tlinvel", "tangvel")
    arrs = {k: wp.array(s[k].astype(np.float32), dtype=wp.vec4 if "quat" in k else wp.vec3, device="cpu",
                        requires_grad=True) for k in keys}
    raw, cmd = wp.zeros(B, dtype=vec6, device="cpu", requires_grad=True), wp.zeros(B, dtype=vec6, device="cpu",
                                                                                 requires_grad=True)
    tape = wp.Tape()
    with tape:
        corrective_wrench(*(arrs[k] for k in keys), raw, cmd)
    ts = {k: torch.tensor(s[k], requires_grad=True) for k in keys}
    traw, tcmd = corrective_wrench_torch(*(ts[k] for k in keys))
    np.testing.assert_allclose(traw.detach().numpy(), raw.numpy(), rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(tcmd.detach().numpy(), cmd.numpy(), rtol=1e-4, atol=1e-3)
    assert (np.abs(tcmd.detach().numpy()) < np.abs(traw.detach().numpy()) - 1e-6).any()  # some clipping
    # gradients: the tape's adjoint of <G, cmd> against torch autograd
    Gc = np.random.default_rng(1).normal(size=(B, 6))
    tape.backward(grads={cmd: wp.array(Gc.astype(np.float32), dtype=vec6, device="cpu")})
    (tcmd * torch.tensor(Gc)).sum().backward()
    for k in keys:
        gt, gw = ts[k].grad.numpy(), arrs[k].grad.numpy()
        if "quat" in k:  # the formulas differ off the unit sphere: compare the tangent components
            q = s[k]
            gt, gw = (g - (g * q).sum(1, keepdims=True) * q for g in (gt, gw))
        np.testing.assert_allclose(gt, gw, rtol=1e-3, atol=1e-3 * np.abs(gt).max())


def test_field_from_object_state_gradient_matches_central_differences():
    from fold_warp.assets.objects import get_object

    A = get_object("box").sample_anchors(128, 0)
    B = 4
    P, Nn = np.tile(A.pos, (B, 1, 1)), np.tile(A.normal, (B, 1, 1))
    rng = np.random.default_rng(2)
    mask = np.zeros((B, 128), bool)
    for b in range(B):
        mask[b, rng.choice(128, 30, replace=False)] = True
    s = _states(B, 5)
    s["tquat"] = s["quat"].copy()  # pure position / velocity errors: no clipping of the torque
    ts = {k: torch.tensor(v, requires_grad=True) for k, v in s.items()}
    U = torch.tensor(rng.normal(size=P.shape))
    f = field_from_object_state(ts, *_t(P, Nn, mask))
    (f * U).sum().backward()
    h = 1e-6
    for k in ("pos", "linvel"):
        d = rng.normal(size=(B, 3))
        ad = (ts[k].grad.numpy() * d).sum(1)
        vals = []
        for sg in (1, -1):
            s2 = {kk: torch.tensor(v) for kk, v in s.items()}
            s2[k] = s2[k] + sg * h * torch.tensor(d)
            with torch.no_grad():
                vals.append((field_from_object_state(s2, *_t(P, Nn, mask)) * U).sum((1, 2)).numpy())
        fd = (vals[0] - vals[1]) / (2 * h)
        np.testing.assert_allclose(ad, fd, rtol=1e-5, atol=1e-6)
