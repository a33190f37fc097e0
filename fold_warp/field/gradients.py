"""Gradients of the force field through the allocation QP (implicit function theorem on the 6-D dual).

Per world the allocation (`fold_warp.field.allocation`) is

    min_f 0.5 ||G f - w||^2 + 0.5 lam ||f||^2,  f_a in P_a (active anchors), f_a = 0 (masked),

G_a = [I3; [p_a]x]. With nu the multiplier of the residual r = G f - w, the optimal forces are the
closed-form dual map f(nu) = P_K(-G^T nu / lam) (a per-anchor Euclidean projection onto the
truncated friction pyramid, `kernels/qp_assembly.py: project_pyramid`), and nu* is the root of the
dual gradient

    F(nu; w, p, n) = G(p) f(nu; p, n) - w - nu = 0          (the solver's sign convention)

Differentiating, with J_P = R J R^T the (global-frame) projection Jacobian of every active anchor
(J = `project_pyramid_jac`, the same element of Clarke's generalized Jacobian that the solver's
semismooth Newton uses):

    dF/dnu = -(1/lam) sum_a G_a J_P,a G_a^T - I       (6x6, symmetric negative definite: always invertible)
    dnu    = -(dF/dnu)^{-1} (dF/dw dw + dF/dp dp + dF/dn dn),  dF/dw = -I
    df     = df/dnu dnu + df/dp dp + df/dn dn

so a backward pass costs one 6x6 solve per world plus per-anchor 3x3 products: O(k), the same as
one dual Newton step. `allocate_differentiable` runs the batched Warp solver (or ProxSuite) for the
forward value, polishes nu* with a few semismooth Newton steps in torch (F is piecewise affine in
nu, so Newton lands on the exact root once the active set is right), and returns
f(nu*) through `_DualRoot` (a `torch.autograd.Function` whose backward is the implicit-function
formula above) and `_ProjectPyramid` (values and Jacobian from the solver's own Warp functions).
Gradients flow to the wrench, the anchor positions and the anchor normals; the mask is discrete.

Non-differentiable points: f(nu) is only piecewise smooth; at an active-set boundary (an anchor's
force exactly on a pyramid edge, on the apex, at n.f = fmax, or an anchor whose unconstrained
force lies exactly on the boundary of its normal cone) the map has a kink and the returned
"gradient" is the one-sided derivative of the piece `project_pyramid_jac` picks (strictly clipped
tangents are treated as clipped, x_n = 0 and x_n = fmax as saturated): an element of the
generalized Jacobian, the one the semismooth Newton uses. Away from those sets (almost every
instance) it is the true derivative.

`corrective_wrench_torch` re-implements the corrective wrench (paper eqs. 2-4, `kernels/wrench.py`)
in torch, so `field_from_object_state` gives d(forces)/d(object state, target) end to end (the
anchors are fixed in the object frame; the contact mask is treated as constant).
"""

from __future__ import annotations

import numpy as np
import torch

from fold_warp.field.allocation import FMAX, LAM, MU, AllocationError, allocate
from fold_warp.sim.batch import warp_stream
from fold_warp.sim.rewards import quat_apply_inv, quat_conj, quat_mul

__all__ = ["allocate_differentiable", "corrective_wrench_torch", "field_from_object_state", "dual_residual",
           "project_pyramid_torch", "project_pyramid_jac_torch", "local_frames"]

_KERNEL = None


def _pyramid_kernel():
    """Warp kernel: per point the solver's project_pyramid and project_pyramid_jac (FP64)."""
    global _KERNEL
    if _KERNEL is None:
        from fold_warp.kernels import qp_assembly
        from fold_warp.sim.batch import init_warp

        wp = init_warp()

        @wp.kernel(enable_backward=False)
        def _pyramid(v: wp.array(dtype=wp.vec3d), mu: wp.float64, fmax: wp.float64, x: wp.array(dtype=wp.vec3d),
                     J: wp.array(dtype=wp.mat33d)):
            i = wp.tid()
            x[i] = qp_assembly.project_pyramid(v[i], mu, fmax)
            J[i] = qp_assembly.project_pyramid_jac(v[i], mu, fmax)

        _KERNEL = _pyramid
    return _KERNEL


def _project_warp(v: torch.Tensor, mu: float, fmax: float):
    """(..., 3) float64 local-frame points -> projection (..., 3) and Jacobian (..., 3, 3), by the
    solver's Warp functions on v's device."""
    import warp as wp

    kern = _pyramid_kernel()
    shape = v.shape[:-1]
    vf = v.detach().reshape(-1, 3).contiguous()
    x = torch.empty_like(vf)
    J = torch.empty(vf.shape[0], 3, 3, dtype=vf.dtype, device=vf.device)
    if vf.shape[0]:
        cuda = vf.device.type == "cuda"
        dev = f"cuda:{vf.device.index or 0}" if cuda else "cpu"
        # on CUDA: launched on torch's current stream, so it is ordered with the tensors' producers
        wp.launch(kern, dim=vf.shape[0], inputs=[wp.from_torch(vf, dtype=wp.vec3d), wp.float64(mu), wp.float64(fmax)],
                  outputs=[wp.from_torch(x, dtype=wp.vec3d), wp.from_torch(J, dtype=wp.mat33d)], device=dev,
                  stream=warp_stream(torch.cuda.current_stream(vf.device)) if cuda else None)
    return x.reshape(*shape, 3), J.reshape(*shape, 3, 3)


class _ProjectPyramid(torch.autograd.Function):
    """x = P(v) per anchor (local frame); backward J^T g with J = project_pyramid_jac."""

    @staticmethod
    def forward(ctx, v, mu, fmax):
        x, J = _project_warp(v, mu, fmax)
        ctx.save_for_backward(J)
        return x

    @staticmethod
    def backward(ctx, gx):
        (J,) = ctx.saved_tensors
        return (J.transpose(-1, -2) @ gx[..., None])[..., 0], None, None


# ------------------------------------------------------------------ torch references (tests, docs)
def project_pyramid_torch(v: torch.Tensor, mu: float, fmax: float) -> torch.Tensor:
    """Torch transcription of `kernels/qp_assembly.py: project_pyramid` (the reference the Warp path is
    tested against)."""
    a1, a2 = v[..., 1].abs(), v[..., 2].abs()
    lo, hi = torch.minimum(a1, a2), torch.maximum(a1, a2)
    xn = (v[..., 0] + mu * (lo + hi)) / (1 + 2 * mu * mu)
    x1 = (v[..., 0] + mu * hi) / (1 + mu * mu)
    xn = torch.where(mu * xn >= lo, torch.where(mu * x1 >= hi, v[..., 0], x1), xn)
    xn = xn.clamp(0.0, fmax)
    lim = mu * xn
    return torch.stack([xn, torch.maximum(torch.minimum(v[..., 1], lim), -lim),
                        torch.maximum(torch.minimum(v[..., 2], lim), -lim)], -1)


def project_pyramid_jac_torch(v: torch.Tensor, mu: float, fmax: float) -> torch.Tensor:
    """Torch transcription of `project_pyramid_jac` (the generalized-Jacobian element at kinks)."""
    x = project_pyramid_torch(v, mu, fmax)
    xn = x[..., 0]
    lim = mu * xn
    c1, c2 = v[..., 1].abs() > lim, v[..., 2].abs() > lim
    nc = c1.to(v.dtype) + c2.to(v.dtype)
    beta = 1.0 / (1.0 + nc * mu * mu)
    u = torch.stack([torch.ones_like(xn), torch.where(c1, mu * torch.sign(v[..., 1]), 0.0 * xn),
                     torch.where(c2, mu * torch.sign(v[..., 2]), 0.0 * xn)], -1)
    inner = ((xn > 0) & (xn < fmax)).to(v.dtype)
    J = (inner * beta)[..., None, None] * u[..., :, None] * u[..., None, :]
    pos = (xn > 0).to(v.dtype)
    J = J + torch.diag_embed(torch.stack([0.0 * xn, pos * (~c1).to(v.dtype), pos * (~c2).to(v.dtype)], -1))
    return J


def local_frames(normal: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) columns (n, t1, t2) as `tangent_basis` (differentiable in the normal; the choice
    of the helper axis is piecewise constant)."""
    n = normal / normal.norm(dim=-1, keepdim=True)
    a = n.detach().abs()
    idx = torch.zeros(a.shape[:-1], dtype=torch.long, device=n.device)
    idx = torch.where((a[..., 1] < a[..., 0]) & (a[..., 1] <= a[..., 2]), 1, idx)
    idx = torch.where((a[..., 2] < a[..., 0]) & (a[..., 2] < a[..., 1]), 2, idx)
    e = torch.eye(3, dtype=n.dtype, device=n.device)[idx]
    t1 = torch.linalg.cross(n, e)
    t1 = t1 / t1.norm(dim=-1, keepdim=True)
    t2 = torch.linalg.cross(n, t1)
    return torch.stack([n, t1, t2], -1)


# ------------------------------------------------------------------ the dual map and its root
def _gt_nu(nu, p):
    """G_a^T nu per anchor (B, N, 3): nu_f + nu_t x p_a."""
    return nu[:, None, :3] + torch.linalg.cross(nu[:, None, 3:].expand_as(p), p)


def _g_f(f, p):
    """G f (B, 6)."""
    return torch.cat([f.sum(-2), torch.linalg.cross(p, f).sum(-2)], -1)


def _dual_map(nu, p, R, m, mu, fmax, lam, with_jac=False):
    """f(nu) = P_K(-G^T nu / lam) (B, N, 3), masked anchors zero; optionally the (B, N, 3, 3)
    global-frame projection Jacobians R J R^T (masked: 0)."""
    v = (R.transpose(-1, -2) @ (-_gt_nu(nu, p) / lam)[..., None])[..., 0]
    x = _ProjectPyramid.apply(v, mu, fmax)
    f = (R @ x[..., None])[..., 0] * m[..., None]
    if not with_jac:
        return f
    _, J = _project_warp(v, mu, fmax)
    Rd = R.detach()
    return f, (Rd @ J @ Rd.transpose(-1, -2)) * m[..., None, None]


def _skew(p):
    z = torch.zeros_like(p[..., 0])
    return torch.stack([torch.stack([z, -p[..., 2], p[..., 1]], -1), torch.stack([p[..., 2], z, -p[..., 0]], -1),
                        torch.stack([-p[..., 1], p[..., 0], z], -1)], -2)


def _dF_dnu(p, JP, lam):
    """(B, 6, 6) = -(1/lam) sum_a G_a JP_a G_a^T - I."""
    p = p.detach()
    eye = torch.eye(3, dtype=p.dtype, device=p.device).expand(p.shape[:-1] + (3, 3))
    Ga = torch.cat([eye, _skew(p)], -2)  # (B, N, 6, 3)
    H = torch.einsum("bnij,bnjk,bnlk->bil", Ga, JP, Ga)
    return -H / lam - torch.eye(6, dtype=p.dtype, device=p.device)


def dual_residual(nu, pos, normal, mask, wrench, mu=MU, fmax=FMAX, lam=LAM):
    """F(nu) = G f(nu) - w - nu (B, 6); 0.5 |F|^2 is the duality gap of the dual point nu."""
    m = mask.to(pos.dtype)
    f = _dual_map(nu, pos, local_frames(normal), m, mu, fmax, lam)
    return _g_f(f, pos) - wrench - nu


class _DualRoot(torch.autograd.Function):
    """nu*(w, p, n), the root of F; backward by the implicit function theorem:
    grad_theta = -(dF/dtheta)^T (dF/dnu)^{-T} grad_nu (one 6x6 solve per world)."""

    @staticmethod
    def forward(ctx, nu, w, p, n, m, mu, fmax, lam):
        ctx.save_for_backward(nu, w, p, n, m)
        ctx.consts = (mu, fmax, lam)
        return nu.clone()

    @staticmethod
    def backward(ctx, g_nu):
        nu, w, p, n, m = ctx.saved_tensors
        mu, fmax, lam = ctx.consts
        need = ctx.needs_input_grad
        with torch.enable_grad():
            wd, pd, nd = (t.detach().requires_grad_(True) for t in (w, p, n))
            f, JP = _dual_map(nu.detach(), pd, local_frames(nd), m, mu, fmax, lam, with_jac=True)
            F = _g_f(f, pd) - wd - nu.detach()
            A = _dF_dnu(pd, JP, lam)
            v = torch.linalg.solve(A.transpose(-1, -2), g_nu[..., None])[..., 0]
            ins = [t for t, k in zip((wd, pd, nd), need[1:4]) if k]
            grads = list(torch.autograd.grad(F, ins, grad_outputs=-v, allow_unused=True)) if ins else []
        out = []
        for t, k in zip((wd, pd, nd), need[1:4]):
            if k:
                g = grads.pop(0)
                out.append(torch.zeros_like(t) if g is None else g)
            else:
                out.append(None)
        return (None, *out, None, None, None, None)


def _polish(nu, p, R, m, w, mu, fmax, lam, steps, tol):
    """Semismooth Newton on F from nu (a step is kept only where it reduces |F|)."""
    def resid(x):
        f, JP = _dual_map(x, p, R, m, mu, fmax, lam, with_jac=True)
        return _g_f(f, p) - w - x, JP

    F, JP = resid(nu)
    scale = 1.0 + w.norm(dim=-1)
    for _ in range(steps):
        if bool((F.norm(dim=-1) <= tol * scale).all()):
            break
        nu_new = nu - torch.linalg.solve(_dF_dnu(p, JP, lam), F[..., None])[..., 0]
        F_new, JP_new = resid(nu_new)
        ok = F_new.norm(dim=-1) < F.norm(dim=-1)
        nu = torch.where(ok[:, None], nu_new, nu)
        F = torch.where(ok[:, None], F_new, F)
        JP = torch.where(ok[:, None, None, None], JP_new, JP)
    return nu, F


def allocate_differentiable(pos, normal, mask, wrench, mu: float = MU, fmax: float = FMAX, lam: float = LAM, *,
                            solver: str = "warp", polish_steps: int = 8, tol: float = 1e-13,
                            return_dual: bool = False):
    """Forces (B, N, 3) of the allocation QP for torch tensors pos (B, N, 3), inward normals
    (B, N, 3), mask (B, N) and wrench (B, 6), differentiable in wrench, pos and normal (torch
    autograd, CPU or CUDA; computed in float64, returned in the wrench's floating dtype).

    The forward value is the batched solver's (``solver="warp"`` or ``"proxsuite"``) dual point
    nu = G f - w, polished by semismooth Newton to |F(nu)| <= tol (1 + |w|), mapped back to forces by
    f(nu) = P_K(-G^T nu / lam). A world with non-finite inputs gets zero forces and zero gradients;
    a world with no active anchor gets zero forces. ``return_dual``: also (nu (B, 6), |F(nu)| (B,))."""
    for name, t in (("pos", pos), ("normal", normal), ("wrench", wrench)):
        if not isinstance(t, torch.Tensor):
            raise AllocationError(f"allocate_differentiable: {name} must be a torch tensor (got {type(t).__name__})")
    if pos.ndim != 3 or pos.shape[-1] != 3 or normal.shape != pos.shape or wrench.shape != (pos.shape[0], 6) \
            or tuple(mask.shape) != tuple(pos.shape[:2]):
        raise AllocationError(f"allocate_differentiable: shapes pos {tuple(pos.shape)}, normal {tuple(normal.shape)}, "
                              f"mask {tuple(mask.shape)}, wrench {tuple(wrench.shape)}; expected (B,N,3) x2, (B,N), (B,6)")
    if not (mu > 0 and fmax > 0 and lam > 0):
        raise AllocationError(f"allocate_differentiable: mu, fmax and lam must be positive (got {mu}, {fmax}, {lam})")
    out_dtype = wrench.dtype if wrench.dtype.is_floating_point else torch.float64
    dev = pos.device
    m = torch.as_tensor(mask, device=dev).bool()
    p, n, w = (t.to(device=dev, dtype=torch.float64) for t in (pos, normal, wrench))
    with torch.no_grad():
        fin = torch.isfinite(w).all(-1) & torch.where(m, torch.isfinite(p).all(-1) & torch.isfinite(n).all(-1),
                                                       True).all(-1)
    if not bool(fin.all()):  # zero forces and zero gradients there
        keep = fin[:, None, None]
        p = torch.where(keep, p, 0.0)
        n = torch.where(keep, n, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64, device=dev))
        w = torch.where(fin[:, None], w, 0.0)
        m = m & fin[:, None]
    # masked anchors never enter: give them a harmless normal (a zero normal would make NaN frames)
    n = torch.where(m[..., None], n, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64, device=dev))
    mf = m.to(torch.float64)
    with torch.no_grad():
        pn, nn, mn, wn = (t.detach().cpu().numpy() for t in (p, n, m, w))
        f0 = allocate(pn, nn, mn, wn, mu=mu, fmax=fmax, lam=lam, solver=solver,
                      device=None if solver != "warp" else ("cpu" if dev.type == "cpu" else f"cuda:{dev.index or 0}"))
        f0 = torch.as_tensor(np.asarray(f0), dtype=torch.float64, device=dev)
        pd, wd = p.detach(), w.detach()
        nu0 = _g_f(f0 * mf[..., None], pd) - wd
        nu0, F = _polish(nu0, pd, local_frames(n.detach()), mf, wd, mu, fmax, lam, polish_steps, tol)
    nu = _DualRoot.apply(nu0, w, p, n, mf, mu, fmax, lam)
    f = _dual_map(nu, p, local_frames(n), mf, mu, fmax, lam).to(out_dtype)
    if return_dual:
        return f, nu.detach(), F.norm(dim=-1)
    return f


# ------------------------------------------------------------------ corrective wrench (eqs. 2-4)


def _rotvec(q):
    """Log map of a unit quaternion (shortest rotation), as `kernels/wrench.py: rotvec_of`."""
    s, v = q[..., 0], q[..., 1:]
    sg = torch.where(s < 0, -1.0, 1.0).to(q.dtype)
    s, v = s * sg, v * sg[..., None]
    nrm = v.norm(dim=-1)
    small = nrm < 1e-7
    safe = torch.where(small, 1.0, nrm)
    k = torch.where(small, 2.0 / s, 2.0 * torch.atan2(safe, s) / safe)
    return v * k[..., None]


def corrective_wrench_torch(pos, quat, linvel, angvel, tpos, tquat, tlinvel, tangvel, *, kp=200.0, kd=20.0, kr=20.0,
                            kw=2.0, force_scale=25.0, torque_scale=3.0, limit=5.0):
    """(raw, cmd) (B, 6) as `kernels/wrench.py: corrective_wrench` (quaternions w x y z, world-frame
    state and target in, object-frame wrench out, cmd clipped per component), differentiable."""
    F = kp * (tpos - pos) + kd * (tlinvel - linvel)
    tau = kr * _rotvec(quat_mul(tquat, quat_conj(quat))) + kw * (tangvel - angvel)
    raw = torch.cat([quat_apply_inv(quat, F), quat_apply_inv(quat, tau)], -1)
    sc = torch.tensor([force_scale] * 3 + [torque_scale] * 3, dtype=raw.dtype, device=raw.device)
    cmd = (raw / sc).clamp(-limit, limit) * sc
    return raw, cmd


def field_from_object_state(state: dict, anchor_pos, anchor_normal, mask, *, gains: dict | None = None,
                            mu: float = MU, fmax: float = FMAX, lam: float = LAM, **kw):
    """Forces (B, N, 3) from the object state: ``state`` has pos, quat, linvel, angvel and the target
    tpos, tquat, tlinvel, tangvel ((B, 3) / (B, 4) tensors); anchors (B, N, 3) in the object frame.
    Differentiable in every state tensor (through the clipped PD wrench: zero where a component is
    clipped) and in the anchors."""
    keys = ("pos", "quat", "linvel", "angvel", "tpos", "tquat", "tlinvel", "tangvel")
    _, cmd = corrective_wrench_torch(*(state[k] for k in keys), **(gains or {}))
    return allocate_differentiable(anchor_pos, anchor_normal, mask, cmd, mu, fmax, lam, **kw)
