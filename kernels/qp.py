"""Batched force-allocation QP (paper eq. 6, Alg. 1): its FP64 inputs from the simulator and a
structure-exploiting interior-point solver, one thread per world, FP64.

Problem per world (object frame), k = active anchors (mask != 0):

    min_f  0.5 ||G f - w||^2 + 0.5 lam ||f||^2     G_a = [I3; [c_a]x]
    s.t.   f_a = 0                     for masked anchors
           0 <= n_a . f_a <= fmax,  |t1_a . f_a| <= mu n_a . f_a,  |t2_a . f_a| <= mu n_a . f_a

Each anchor's force is written in its local frame R_a = [n, t1, t2] (x_a = R_a^T f_a), where every
anchor has the same five rows A x <= b (x_n <= fmax and the four facets; x_n >= 0 is implied).
The tangents are a fixed function of the normal (`tangent_basis`: t1 = n x e / |n x e| with e the
coordinate axis least aligned with n, ties to the lower index; t2 = n x t1).

Solver: primal-dual Mehrotra predictor-corrector. The Newton matrix blockdiag(K_a) + M^T M
(M = G R, rank 6) is inverted by Woodbury with k arrow-shaped 3x3 block inverses (a formula that
never subtracts large numbers) and one 6x6 Cholesky, plus one step of iterative refinement: O(k)
per iteration. After the last iteration the dual point nu = G f - w gives the exactly feasible
primal f(nu) = P_K(-G^T nu / lam) (closed-form projection onto each truncated pyramid) and the
certified duality gap 0.5 ||G f(nu) - w - nu||^2; the better of f(nu) and the projected
interior-point iterate is returned. Masked anchors get exactly zero. A world with no active anchor
gets a zero field; a world whose inputs are not finite gets a zero field and status 2.

Per world `info` = (iterations, complementarity mu, duality-gap certificate, objective) and
`status` = 0 solved, 1 iteration budget reached, 2 non-finite input, 3 no active anchor.
"""

from __future__ import annotations

import warp as wp

from fold_warp.kernels.types import vec4d, vec5d, vec6, vec6d

mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)


@wp.func
def tangent_basis(n: wp.vec3d) -> wp.mat33d:
    """Columns (n, t1, t2): t1 = n x e normalised, e the axis least aligned with n; t2 = n x t1."""
    ax = wp.abs(n[0])
    ay = wp.abs(n[1])
    az = wp.abs(n[2])
    e = wp.vec3d(wp.float64(1.0), wp.float64(0.0), wp.float64(0.0))
    if ay < ax and ay <= az:
        e = wp.vec3d(wp.float64(0.0), wp.float64(1.0), wp.float64(0.0))
    elif az < ax and az < ay:
        e = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(1.0))
    t1 = wp.normalize(wp.cross(n, e))
    t2 = wp.cross(n, t1)
    return wp.mat33d(n[0], t1[0], t2[0], n[1], t1[1], t2[1], n[2], t1[2], t2[2])


@wp.func
def a_mul(x: wp.vec3d, mu: wp.float64) -> vec5d:
    return vec5d(x[0], x[1] - mu * x[0], -x[1] - mu * x[0], x[2] - mu * x[0], -x[2] - mu * x[0])


@wp.func
def at_mul(v: vec5d, mu: wp.float64) -> wp.vec3d:
    return wp.vec3d(v[0] - mu * (v[1] + v[2] + v[3] + v[4]), v[1] - v[2], v[3] - v[4])


@wp.func
def b_vec(fmax: wp.float64) -> vec5d:
    z = wp.float64(0.0)
    return vec5d(fmax, z, z, z, z)


@wp.func
def m_mul(R: wp.mat33d, c: wp.vec3d, x: wp.vec3d) -> vec6d:
    f = R * x
    t = wp.cross(c, f)
    return vec6d(f[0], f[1], f[2], t[0], t[1], t[2])


@wp.func
def mt_mul(R: wp.mat33d, c: wp.vec3d, v: vec6d) -> wp.vec3d:
    vf = wp.vec3d(v[0], v[1], v[2])
    vt = wp.vec3d(v[3], v[4], v[5])
    return wp.transpose(R) * (vf + wp.cross(vt, c))


@wp.func
def k_inv(s: vec5d, z: vec5d, lam: wp.float64, mu: wp.float64) -> wp.mat33d:
    """Inverse of K = lam I + A^T diag(z/s) A (arrow shaped), without cancellation."""
    d0 = z[0] / s[0]
    d1 = z[1] / s[1]
    d2 = z[2] / s[2]
    d3 = z[3] / s[3]
    d4 = z[4] / s[4]
    dp = lam + d1 + d2
    ep = lam + d3 + d4
    b = -mu * (d1 - d2)
    c = -mu * (d3 - d4)
    alpha = lam + d0 + mu * mu * (lam * (d1 + d2) + wp.float64(4.0) * d1 * d2) / dp \
        + mu * mu * (lam * (d3 + d4) + wp.float64(4.0) * d3 * d4) / ep
    ia = wp.float64(1.0) / alpha
    i01 = -b / (dp * alpha)
    i02 = -c / (ep * alpha)
    i11 = wp.float64(1.0) / dp + b * b / (dp * dp * alpha)
    i22 = wp.float64(1.0) / ep + c * c / (ep * ep * alpha)
    i12 = b * c / (dp * ep * alpha)
    return wp.mat33d(ia, i01, i02, i01, i11, i12, i02, i12, i22)


@wp.func
def k_mul(s: vec5d, z: vec5d, lam: wp.float64, mu: wp.float64, x: wp.vec3d) -> wp.vec3d:
    ax = a_mul(x, mu)
    d = vec5d(z[0] / s[0] * ax[0], z[1] / s[1] * ax[1], z[2] / s[2] * ax[2], z[3] / s[3] * ax[3], z[4] / s[4] * ax[4])
    return lam * x + at_mul(d, mu)


@wp.func
def skew(c: wp.vec3d) -> wp.mat33d:
    z = wp.float64(0.0)
    return wp.mat33d(z, -c[2], c[1], c[2], z, -c[0], -c[1], c[0], z)


@wp.func
def project_pyramid(p: wp.vec3d, mu: wp.float64, fmax: wp.float64) -> wp.vec3d:
    """Euclidean projection onto {0 <= x_n <= fmax, |x_t1| <= mu x_n, |x_t2| <= mu x_n} (local)."""
    a1 = wp.abs(p[1])
    a2 = wp.abs(p[2])
    lo = wp.min(a1, a2)
    hi = wp.max(a1, a2)
    # 1-D convex problem in x_n: both tangents clipped, only the larger clipped, none clipped
    xn = (p[0] + mu * (lo + hi)) / (wp.float64(1.0) + wp.float64(2.0) * mu * mu)
    if mu * xn >= lo:
        xn = (p[0] + mu * hi) / (wp.float64(1.0) + mu * mu)
        if mu * xn >= hi:
            xn = p[0]
    xn = wp.clamp(xn, wp.float64(0.0), fmax)
    lim = mu * xn
    return wp.vec3d(xn, wp.clamp(p[1], -lim, lim), wp.clamp(p[2], -lim, lim))


@wp.func
def chol6(A: mat66d) -> mat66d:
    L = mat66d()
    for j in range(6):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        d = wp.sqrt(wp.max(s, wp.float64(1e-300)))
        L[j, j] = d
        for i in range(j + 1, 6):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return L


@wp.func
def chol6_solve(L: mat66d, b: vec6d) -> vec6d:
    y = vec6d()
    for i in range(6):
        t = b[i]
        for k in range(i):
            t -= L[i, k] * y[k]
        y[i] = t / L[i, i]
    x = vec6d()
    for ii in range(6):
        i = 5 - ii
        t = y[i]
        for k in range(i + 1, 6):
            t -= L[k, i] * x[k]
        x[i] = t / L[i, i]
    return x


@wp.func
def max_step(v: vec5d, dv: vec5d, alpha: wp.float64) -> wp.float64:
    a = alpha
    for i in range(5):
        if dv[i] < wp.float64(0.0):
            a = wp.min(a, -v[i] / dv[i])
    return a


@wp.func
def corrector_dz(s: vec5d, z: vec5d, ds_aff: vec5d, ds: vec5d, sigma_mu: wp.float64) -> vec5d:
    """Dual step of the corrector: Z ds + S dz = -(s z + ds_aff dz_aff - sigma mu)."""
    dz = vec5d()
    for j in range(5):
        dz_aff = -z[j] - z[j] * ds_aff[j] / s[j]
        rc = s[j] * z[j] + ds_aff[j] * dz_aff - sigma_mu
        dz[j] = (-rc - z[j] * ds[j]) / s[j]
    return dz


@wp.func
def woodbury_solve(w: int, nact: int, P: wp.array2d(dtype=wp.vec3d), BS: wp.array2d(dtype=wp.mat33d),
                   S: wp.array2d(dtype=vec5d), Z: wp.array2d(dtype=vec5d), RHS: wp.array2d(dtype=wp.vec3d),
                   U: wp.array2d(dtype=wp.vec3d), OUT: wp.array2d(dtype=wp.vec3d), L: mat66d, lam: wp.float64,
                   mu: wp.float64, accumulate: int):
    """OUT (+)= (blockdiag K + M^T M)^{-1} RHS by Woodbury (U is scratch). Slot-major arrays [i, w]."""
    v = vec6d()
    for i in range(nact):
        u = k_inv(S[i, w], Z[i, w], lam, mu) * RHS[i, w]
        U[i, w] = u
        v += m_mul(BS[i, w], P[i, w], u)
    q = chol6_solve(L, v)
    for i in range(nact):
        dx = U[i, w] - k_inv(S[i, w], Z[i, w], lam, mu) * mt_mul(BS[i, w], P[i, w], q)
        if accumulate != 0:
            OUT[i, w] = OUT[i, w] + dx
        else:
            OUT[i, w] = dx


@wp.func
def newton_solve(w: int, nact: int, P: wp.array2d(dtype=wp.vec3d), BS: wp.array2d(dtype=wp.mat33d),
                 S: wp.array2d(dtype=vec5d), Z: wp.array2d(dtype=vec5d), RHS: wp.array2d(dtype=wp.vec3d),
                 U: wp.array2d(dtype=wp.vec3d), R2: wp.array2d(dtype=wp.vec3d), DX: wp.array2d(dtype=wp.vec3d),
                 L: mat66d, lam: wp.float64, mu: wp.float64):
    """DX = Newton matrix^{-1} RHS, with one step of iterative refinement (R2 is scratch)."""
    woodbury_solve(w, nact, P, BS, S, Z, RHS, U, DX, L, lam, mu, 0)
    t = vec6d()
    for i in range(nact):
        t += m_mul(BS[i, w], P[i, w], DX[i, w])
    for i in range(nact):
        R2[i, w] = RHS[i, w] - k_mul(S[i, w], Z[i, w], lam, mu, DX[i, w]) - mt_mul(BS[i, w], P[i, w], t)
    woodbury_solve(w, nact, P, BS, S, Z, R2, U, DX, L, lam, mu, 1)


@wp.kernel(enable_backward=False)
def _allocate_ipm(
    pos: wp.array2d(dtype=wp.vec3d), nrm: wp.array2d(dtype=wp.vec3d), mask: wp.array2d(dtype=wp.int32),
    wrench: wp.array(dtype=vec6d), mu: wp.float64, fmax: wp.float64, lam: wp.float64, max_iter: int,
    tol: wp.float64, warm: int,
    XW: wp.array2d(dtype=wp.vec3d), IDX: wp.array2d(dtype=wp.int32), P: wp.array2d(dtype=wp.vec3d),
    BS: wp.array2d(dtype=wp.mat33d), X: wp.array2d(dtype=wp.vec3d), S: wp.array2d(dtype=vec5d),
    Z: wp.array2d(dtype=vec5d), DX: wp.array2d(dtype=wp.vec3d), DXA: wp.array2d(dtype=wp.vec3d),
    U: wp.array2d(dtype=wp.vec3d), RHS: wp.array2d(dtype=wp.vec3d), R2: wp.array2d(dtype=wp.vec3d),
    forces: wp.array2d(dtype=wp.vec3d), info: wp.array(dtype=vec4d), status: wp.array(dtype=wp.int32),
):
    """One thread per world. The active anchors are first packed into slot-major work arrays
    [slot, world] (coalesced across the threads of a warp); XW [world, anchor] keeps each anchor's
    last local force for warm starts."""
    w = wp.tid()
    n = pos.shape[1]
    wr = wrench[w]
    zero3 = wp.vec3d()
    finite = int(1)
    for i in range(6):
        if not wp.isfinite(wr[i]):
            finite = 0
    nact = int(0)
    for a in range(n):
        forces[w, a] = zero3
        if mask[w, a] != 0:
            c = pos[w, a]
            nn = nrm[w, a]
            if not (wp.isfinite(c[0]) and wp.isfinite(c[1]) and wp.isfinite(c[2]) and wp.isfinite(nn[0])
                    and wp.isfinite(nn[1]) and wp.isfinite(nn[2])):
                finite = 0
            IDX[nact, w] = a
            nact += 1
    if finite == 0 or nact == 0:
        info[w] = vec4d()
        if finite == 0:
            status[w] = 2
        else:
            status[w] = 3
        return
    one = wp.float64(1.0)
    b = b_vec(fmax)
    scale = wp.max(one, wp.length(wr))
    for i in range(nact):
        a = IDX[i, w]
        P[i, w] = pos[w, a]
        BS[i, w] = tangent_basis(wp.normalize(nrm[w, a]))
        x0 = wp.vec3d(wp.float64(0.01) * fmax, wp.float64(0.0), wp.float64(0.0))
        if warm != 0:
            # the anchor's previous local force, pushed back into the interior
            xp = XW[w, a]
            x0 = wp.vec3d(wp.clamp(xp[0], wp.float64(1e-3) * fmax, wp.float64(0.99) * fmax),
                          xp[1] * wp.float64(0.9), xp[2] * wp.float64(0.9))
        X[i, w] = x0
        s0 = b - a_mul(x0, mu)
        sv = vec5d()
        zv = vec5d()
        for r in range(5):
            sv[r] = wp.max(s0[r], wp.float64(1e-2) * scale)
            zv[r] = one
        S[i, w] = sv
        Z[i, w] = zv
    m = wp.float64(5 * nact)
    it = int(0)
    mu_c = wp.float64(0.0)
    st = int(1)
    for k in range(max_iter):
        it = k
        # residuals: r6 = G f - w, rd = M^T r6 + lam x + A^T z, rp = A x + s - b
        y = vec6d()
        sz = wp.float64(0.0)
        for i in range(nact):
            y += m_mul(BS[i, w], P[i, w], X[i, w])
            sz += wp.dot(S[i, w], Z[i, w])
        r6 = y - wr
        mu_c = sz / m
        rd_max = wp.float64(0.0)
        rp_max = wp.float64(0.0)
        for i in range(nact):
            rd = mt_mul(BS[i, w], P[i, w], r6) + lam * X[i, w] + at_mul(Z[i, w], mu)
            rp = a_mul(X[i, w], mu) + S[i, w] - b
            for j in range(3):
                rd_max = wp.max(rd_max, wp.abs(rd[j]))
            for j in range(5):
                rp_max = wp.max(rp_max, wp.abs(rp[j]))
        # stop when the complementarity gap s.z (= the objective's distance to optimal, to first
        # order) is below tol relative to the wrench scale and the residuals are small
        if sz < tol * scale and rd_max < wp.float64(1e-6) * scale and rp_max < wp.float64(1e-6) * scale:
            st = 0
            break
        # Woodbury capacitance I6 + sum M K^-1 M^T, factorised once for both solves
        C6 = mat66d()
        for j in range(6):
            C6[j, j] = one
        for i in range(nact):
            R = BS[i, w]
            Pm = R * k_inv(S[i, w], Z[i, w], lam, mu) * wp.transpose(R)
            Cx = skew(P[i, w])
            PC = Pm * wp.transpose(Cx)
            CPC = Cx * PC
            for r in range(3):
                for q3 in range(3):
                    C6[r, q3] += Pm[r, q3]
                    C6[r, q3 + 3] += PC[r, q3]
                    C6[r + 3, q3] += PC[q3, r]
                    C6[r + 3, q3 + 3] += CPC[r, q3]
        L = chol6(C6)
        # predictor (affine scaling): rc = s z
        for i in range(nact):
            s = S[i, w]
            zz = Z[i, w]
            rd = mt_mul(BS[i, w], P[i, w], r6) + lam * X[i, w] + at_mul(zz, mu)
            rp = a_mul(X[i, w], mu) + s - b
            t5 = vec5d()
            for j in range(5):
                t5[j] = (zz[j] * rp[j] - s[j] * zz[j]) / s[j]
            RHS[i, w] = -rd - at_mul(t5, mu)
        newton_solve(w, nact, P, BS, S, Z, RHS, U, R2, DXA, L, lam, mu)
        alpha = one
        for i in range(nact):
            s = S[i, w]
            zz = Z[i, w]
            rp = a_mul(X[i, w], mu) + s - b
            ds = -rp - a_mul(DXA[i, w], mu)
            dz = vec5d()
            for j in range(5):
                dz[j] = -zz[j] - zz[j] * ds[j] / s[j]
            alpha = max_step(s, ds, alpha)
            alpha = max_step(zz, dz, alpha)
        mu_aff = wp.float64(0.0)
        for i in range(nact):
            s = S[i, w]
            zz = Z[i, w]
            rp = a_mul(X[i, w], mu) + s - b
            ds = -rp - a_mul(DXA[i, w], mu)
            for j in range(5):
                dzj = -zz[j] - zz[j] * ds[j] / s[j]
                mu_aff += (s[j] + alpha * ds[j]) * (zz[j] + alpha * dzj)
        mu_aff = mu_aff / m
        sigma = mu_aff / mu_c
        sigma = sigma * sigma * sigma
        # corrector: rc = s z + ds_aff dz_aff - sigma mu
        for i in range(nact):
            s = S[i, w]
            zz = Z[i, w]
            rd = mt_mul(BS[i, w], P[i, w], r6) + lam * X[i, w] + at_mul(zz, mu)
            rp = a_mul(X[i, w], mu) + s - b
            ds = -rp - a_mul(DXA[i, w], mu)
            t5 = vec5d()
            for j in range(5):
                dzj = -zz[j] - zz[j] * ds[j] / s[j]
                rc = s[j] * zz[j] + ds[j] * dzj - sigma * mu_c
                t5[j] = (zz[j] * rp[j] - rc) / s[j]
            RHS[i, w] = -rd - at_mul(t5, mu)
        newton_solve(w, nact, P, BS, S, Z, RHS, U, R2, DX, L, lam, mu)
        alpha = one
        for i in range(nact):
            s = S[i, w]
            zz = Z[i, w]
            rp = a_mul(X[i, w], mu) + s - b
            ds = -rp - a_mul(DX[i, w], mu)
            dz = corrector_dz(s, zz, -rp - a_mul(DXA[i, w], mu), ds, sigma * mu_c)
            alpha = max_step(s, ds, alpha)
            alpha = max_step(zz, dz, alpha)
        alpha = wp.min(one, wp.float64(0.99) * alpha)
        if not (alpha > wp.float64(1e-12)) or not wp.isfinite(sigma):
            break  # stalled at the limits of FP64: keep the current (interior) point
        for i in range(nact):
            s = S[i, w]
            zz = Z[i, w]
            rp = a_mul(X[i, w], mu) + s - b
            ds = -rp - a_mul(DX[i, w], mu)
            dz = corrector_dz(s, zz, -rp - a_mul(DXA[i, w], mu), ds, sigma * mu_c)
            X[i, w] = X[i, w] + alpha * DX[i, w]
            S[i, w] = s + alpha * ds
            Z[i, w] = zz + alpha * dz
        it = k + 1
    # dual certificate: nu = G f - w, f(nu) = P_K(-G^T nu / lam) exactly feasible
    y = vec6d()
    for i in range(nact):
        y += m_mul(BS[i, w], P[i, w], X[i, w])
    nu = y - wr
    yd = vec6d()
    yp = vec6d()
    ff_d = wp.float64(0.0)
    ff_p = wp.float64(0.0)
    for i in range(nact):
        R = BS[i, w]
        xd = project_pyramid(-mt_mul(R, P[i, w], nu) / lam, mu, fmax)
        xp = project_pyramid(X[i, w], mu, fmax)
        DX[i, w] = xd
        DXA[i, w] = xp
        yd += m_mul(R, P[i, w], xd)
        yp += m_mul(R, P[i, w], xp)
        ff_d += wp.dot(xd, xd)
        ff_p += wp.dot(xp, xp)
    half = wp.float64(0.5)
    obj_d = half * wp.dot(yd - wr, yd - wr) + half * lam * ff_d
    obj_p = half * wp.dot(yp - wr, yp - wr) + half * lam * ff_p
    gap = half * wp.dot(yd - wr - nu, yd - wr - nu)
    use_dual = obj_d <= obj_p
    for i in range(nact):
        xa = DXA[i, w]
        if use_dual:
            xa = DX[i, w]
        a = IDX[i, w]
        XW[w, a] = xa
        forces[w, a] = BS[i, w] * xa
    obj = obj_p
    if use_dual:
        obj = obj_d
    info[w] = vec4d(wp.float64(it), mu_c, gap, obj)
    status[w] = st


def allocate_ipm(pos, nrm, mask, wrench, mu, fmax, lam, max_iter, tol, warm, work, forces, info, status) -> None:
    """Launch the solver over all worlds. `work` from ``alloc_work``: XW (nworld, nanchor) keeps the
    last local forces for warm starts; the others are slot-major (nanchor, nworld) scratch."""
    wp.launch(_allocate_ipm, dim=pos.shape[0],
              inputs=[pos, nrm, mask, wrench, wp.float64(mu), wp.float64(fmax), wp.float64(lam), int(max_iter),
                      wp.float64(tol), int(warm)],
              outputs=[work["XW"], work["IDX"], work["P"], work["BS"], work["X"], work["S"], work["Z"], work["DX"],
                       work["DXA"], work["U"], work["RHS"], work["R2"], forces, info, status], device=pos.device)


def alloc_work(nworld: int, nanchor: int, device) -> dict:
    slot = {"IDX": wp.int32, "P": wp.vec3d, "BS": wp.mat33d, "X": wp.vec3d, "S": vec5d, "Z": vec5d, "DX": wp.vec3d,
            "DXA": wp.vec3d, "U": wp.vec3d, "RHS": wp.vec3d, "R2": wp.vec3d}
    work = {k: wp.zeros((nanchor, nworld), dtype=t, device=device) for k, t in slot.items()}
    work["XW"] = wp.zeros((nworld, nanchor), dtype=wp.vec3d, device=device)
    return work


# ------------------------------------------------------------------ inputs from the simulator
@wp.kernel
def _qp_inputs(
    obj_pos: wp.array2d(dtype=wp.vec3), obj_nrm: wp.array2d(dtype=wp.vec3), mask_in: wp.array2d(dtype=wp.int32),
    cmd: wp.array(dtype=vec6), anchor_pos: wp.array(dtype=wp.vec3),
    anchor_nrm: wp.array(dtype=wp.vec3), anchor_part: wp.array(dtype=int), alpha: wp.array(dtype=float),
    use_alpha: int,
    pos: wp.array2d(dtype=wp.vec3d), nrm: wp.array2d(dtype=wp.vec3d), mask: wp.array2d(dtype=wp.int32),
    wrench: wp.array(dtype=vec6d),
):
    """FP32 simulator quantities -> FP64 QP inputs. use_alpha: place the top part's anchors at the
    given (reference) articulation instead of the current one."""
    w, a = wp.tid()
    p = obj_pos[w, a]
    nn = obj_nrm[w, a]
    if use_alpha != 0:
        p = anchor_pos[a]
        nn = anchor_nrm[a]
        if anchor_part[a] == 0:
            c = wp.cos(alpha[w])
            s = wp.sin(alpha[w])
            # R_z(-alpha): the axis-angle types.HINGE_AXIS * alpha, written out for that axis
            p = wp.vec3(c * p[0] + s * p[1], -s * p[0] + c * p[1], p[2])
            nn = wp.vec3(c * nn[0] + s * nn[1], -s * nn[0] + c * nn[1], nn[2])
    pos[w, a] = wp.vec3d(wp.float64(p[0]), wp.float64(p[1]), wp.float64(p[2]))
    nrm[w, a] = wp.vec3d(wp.float64(nn[0]), wp.float64(nn[1]), wp.float64(nn[2]))
    mask[w, a] = mask_in[w, a]
    if a == 0:
        c6 = cmd[w]
        wrench[w] = vec6d(wp.float64(c6[0]), wp.float64(c6[1]), wp.float64(c6[2]), wp.float64(c6[3]),
                          wp.float64(c6[4]), wp.float64(c6[5]))


def qp_inputs(obj_pos, obj_nrm, mask_in, cmd, anchor_pos, anchor_nrm, anchor_part, alpha, use_alpha, pos, nrm, mask,
              wrench) -> None:
    wp.launch(_qp_inputs, dim=obj_pos.shape,
              inputs=[obj_pos, obj_nrm, mask_in, cmd, anchor_pos, anchor_nrm, anchor_part, alpha, int(use_alpha)],
              outputs=[pos, nrm, mask, wrench], device=obj_pos.device)


@wp.kernel
def _to_float32(f64: wp.array2d(dtype=wp.vec3d), f32: wp.array2d(dtype=wp.vec3)):
    w, a = wp.tid()
    v = f64[w, a]
    f32[w, a] = wp.vec3(float(v[0]), float(v[1]), float(v[2]))


def to_float32(f64, f32) -> None:
    wp.launch(_to_float32, dim=f64.shape, inputs=[f64], outputs=[f32], device=f64.device)


# ------------------------------------------------------------------ one block per world (tiles)
# The solver above runs one thread per world and is latency-bound on a GPU (each thread walks every
# interior-point iteration serially over its anchors; a warp waits for its slowest world). The
# solver below runs one block of `block_dim` lanes per world (``wp.launch_tiled``): the world's
# active anchors are compacted into slots, lane l handles slots l, l + block_dim, ...; the 6-vector
# and 6x6 sums are block reductions (``wp.tile_sum`` of per-lane partial sums, one packed vector per
# pass); every lane then holds the same reduced values, so control flow stays uniform in the block
# and each world exits as soon as it is certified. With block_dim = 1 (Warp's CPU default) the same
# code is the serial solver.
#
# Per world: (1) warm start: semismooth Newton on the 6-D dual from the previous call's certified
# dual point; (2) if not certified: Mehrotra interior-point iterations (Woodbury + 6x6 Cholesky)
# from a cold start, then dual Newton from nu = G x - w; more IPM iterations and another polish if
# still not certified. The dual: phi(nu) = 0.5 |nu|^2 + nu.(w - G f(nu)) - 0.5 lam |f(nu)|^2 with
# f(nu) = P_K(-G^T nu / lam) (per-anchor projection, always feasible), grad = -(G f - w - nu),
# generalized Hessian I + G J G^T / lam (J the projection's Jacobian); the duality gap of f(nu) is
# exactly 0.5 |G f(nu) - w - nu|^2 (the certificate, `info.gap`). Certified: gap <= tol * objective
# + 1e-14 (1 + |w|^2).

vec21d = wp.types.vector(length=21, dtype=wp.float64)  # symmetric 6x6, upper triangle row by row
vec28d = wp.types.vector(length=28, dtype=wp.float64)  # one packed block reduction: (y, scalar, sym 6x6)
vec9d = wp.types.vector(length=9, dtype=wp.float64)
vec3i = wp.types.vector(length=3, dtype=wp.int32)


@wp.func
def _pack(y: vec6d, s: wp.float64, C: vec21d) -> vec28d:
    v = vec28d()
    for i in range(6):
        v[i] = y[i]
    v[6] = s
    for i in range(21):
        v[7 + i] = C[i]
    return v


@wp.func
def _unpack_y(v: vec28d) -> vec6d:
    return vec6d(v[0], v[1], v[2], v[3], v[4], v[5])


@wp.func
def _unpack_C(v: vec28d) -> mat66d:
    """The packed symmetric 6x6 as a full matrix."""
    C = mat66d()
    k = int(7)
    for i in range(6):
        for j in range(i, 6):
            C[i, j] = v[k]
            C[j, i] = v[k]
            k += 1
    return C


@wp.func
def add_gqg(C: vec21d, Q: wp.mat33d, c: wp.vec3d) -> vec21d:
    """C + G_a Q G_a^T (upper triangle) with G_a = [I3; [c]x] (Q symmetric, object frame):
    blocks Q, Q Cx^T, Cx Q Cx^T."""
    Cx = skew(c)
    QC = Q * wp.transpose(Cx)
    CQC = Cx * QC
    out = C
    k = int(0)
    for i in range(6):
        for j in range(i, 6):
            if i < 3 and j < 3:
                out[k] += Q[i, j]
            elif i < 3:
                out[k] += QC[i, j - 3]
            else:
                out[k] += CQC[i - 3, j - 3]
            k += 1
    return out


@wp.func
def project_pyramid_jac(p: wp.vec3d, mu: wp.float64, fmax: wp.float64) -> wp.mat33d:
    """Jacobian of `project_pyramid` at p (local frame; an element of the generalized Jacobian at
    kinks): xn = clamp((p_n + mu sum_C |p_i|) / (1 + |C| mu^2)), C = the clipped tangents."""
    a1 = wp.abs(p[1])
    a2 = wp.abs(p[2])
    s1 = wp.sign(p[1])
    s2 = wp.sign(p[2])
    x = project_pyramid(p, mu, fmax)
    z = wp.float64(0.0)
    one = wp.float64(1.0)
    J = wp.mat33d()
    xn = x[0]
    lim = mu * xn
    c1 = a1 > lim
    c2 = a2 > lim
    if xn > z and xn < fmax:
        nc = z
        if c1:
            nc += one
        if c2:
            nc += one
        beta = one / (one + nc * mu * mu)
        u = wp.vec3d(one, z, z)
        if c1:
            u[1] = mu * s1
        if c2:
            u[2] = mu * s2
        J = beta * wp.outer(u, u)
    if xn > z:
        if not c1:
            J[1, 1] = J[1, 1] + one
        if not c2:
            J[2, 2] = J[2, 2] + one
    return J


@wp.func
def _tile_sum28(v: vec28d) -> vec28d:
    return wp.tile_sum(wp.tile(v, preserve_type=True))[0]


@wp.func
def _tile_sum6(v: vec6d) -> vec6d:
    return wp.tile_sum(wp.tile(v, preserve_type=True))[0]


@wp.func
def _tile_min(a: wp.float64) -> wp.float64:
    return wp.tile_min(wp.tile(a))[0]


@wp.func
def _dual_eval(w: int, lane: int, bd: int, nact: int, nu: vec6d, P: wp.array2d(dtype=wp.vec3d),
               BS: wp.array2d(dtype=wp.mat33d), mu: wp.float64, fmax: wp.float64, lam: wp.float64) -> vec28d:
    """Block sums at nu: y = G f(nu) (0..5), |f(nu)|^2 (6), G J G^T (7..42, unscaled)."""
    y = vec6d()
    ff = wp.float64(0.0)
    H = vec21d()
    for i in range(lane, nact, bd):
        R = BS[w, i]
        c = P[w, i]
        v = -mt_mul(R, c, nu) / lam
        x = project_pyramid(v, mu, fmax)
        J = project_pyramid_jac(v, mu, fmax)
        y += m_mul(R, c, x)
        ff += wp.dot(x, x)
        H = add_gqg(H, R * J * wp.transpose(R), c)
    return _tile_sum28(_pack(y, ff, H))


@wp.func
def _certified(gap: wp.float64, obj: wp.float64, tol: wp.float64, wr: vec6d) -> bool:
    return gap <= tol * obj + wp.float64(1e-14) * (wp.float64(1.0) + wp.dot(wr, wr))


@wp.func
def _newton(w: int, lane: int, bd: int, nact: int, nu0: vec6d, wr: vec6d, P: wp.array2d(dtype=wp.vec3d),
            BS: wp.array2d(dtype=wp.mat33d), mu: wp.float64, fmax: wp.float64, lam: wp.float64, tol: wp.float64,
            max_steps: int) -> vec9d:
    """Semismooth Newton with backtracking (Armijo on phi) on the dual from nu0. Returns
    (nu (6), gap, objective, steps); every lane gets the same values."""
    half = wp.float64(0.5)
    one = wp.float64(1.0)
    nu = nu0
    e = _dual_eval(w, lane, bd, nact, nu, P, BS, mu, fmax, lam)
    y = _unpack_y(e)
    ff = e[6]
    H = _unpack_C(e)
    r = y - wr
    g = r - nu
    phi = half * wp.dot(nu, nu) - wp.dot(nu, r) - half * lam * ff
    gap = half * wp.dot(g, g)
    obj = half * wp.dot(r, r) + half * lam * ff
    steps = int(0)
    for k in range(max_steps):
        if _certified(gap, obj, tol, wr):
            break
        Hs = H / lam
        for j in range(6):
            Hs[j, j] = Hs[j, j] + one
        d = chol6_solve(chol6(Hs), g)
        slope = -wp.dot(g, d)  # directional derivative of phi along d (< 0)
        t = one
        accepted = int(0)
        for ls in range(12):
            nt = nu + t * d
            e2 = _dual_eval(w, lane, bd, nact, nt, P, BS, mu, fmax, lam)
            y2 = _unpack_y(e2)
            r2 = y2 - wr
            g2 = r2 - nt
            phi2 = half * wp.dot(nt, nt) - wp.dot(nt, r2) - half * lam * e2[6]
            gap2 = half * wp.dot(g2, g2)
            # Armijo, with slack for rounding in phi near the optimum (the gap is then tiny)
            if phi2 <= phi + wp.float64(1e-4) * t * slope + wp.float64(1e-15) * (wp.abs(phi) + one) or gap2 < wp.float64(1e-3) * gap:
                nu = nt
                y = y2
                ff = e2[6]
                H = _unpack_C(e2)
                r = r2
                g = g2
                phi = phi2
                gap = gap2
                obj = half * wp.dot(r, r) + half * lam * ff
                accepted = 1
                break
            t = t * half
        steps = k + 1
        if accepted == 0:
            break
    out = vec9d()
    for j in range(6):
        out[j] = nu[j]
    out[6] = gap
    out[7] = obj
    out[8] = wp.float64(steps)
    return out


@wp.func
def _ipm_iterations(w: int, lane: int, bd: int, nact: int, n_iter: int, wr: vec6d, P: wp.array2d(dtype=wp.vec3d),
                    BS: wp.array2d(dtype=wp.mat33d), X: wp.array2d(dtype=wp.vec3d), S: wp.array2d(dtype=vec5d),
                    Z: wp.array2d(dtype=vec5d), DXA: wp.array2d(dtype=wp.vec3d), DX: wp.array2d(dtype=wp.vec3d),
                    mu: wp.float64, fmax: wp.float64, lam: wp.float64) -> vec3i:
    """Up to n_iter Mehrotra predictor-corrector iterations on the block's slots (X, S, Z updated in
    place). Returns (iterations done, stalled, 0)."""
    one = wp.float64(1.0)
    b = b_vec(fmax)
    m = wp.float64(5 * nact)
    done = int(0)
    stalled = int(0)
    for k in range(n_iter):
        # pass A: y = G f, s.z and the Woodbury capacitance I + sum M K^-1 M^T
        y = vec6d()
        sz = wp.float64(0.0)
        C6 = vec21d()
        for i in range(lane, nact, bd):
            R = BS[w, i]
            s = S[w, i]
            zz = Z[w, i]
            y += m_mul(R, P[w, i], X[w, i])
            sz += wp.dot(s, zz)
            C6 = add_gqg(C6, R * k_inv(s, zz, lam, mu) * wp.transpose(R), P[w, i])
        e = _tile_sum28(_pack(y, sz, C6))
        r6 = _unpack_y(e) - wr
        mu_c = e[6] / m
        Cm = _unpack_C(e)
        for j in range(6):
            Cm[j, j] = Cm[j, j] + one
        L = chol6(Cm)
        # predictor: u = K^-1 rhs (kept in DXA), v = sum M u
        v = vec6d()
        for i in range(lane, nact, bd):
            R = BS[w, i]
            c = P[w, i]
            s = S[w, i]
            zz = Z[w, i]
            x = X[w, i]
            rd = mt_mul(R, c, r6) + lam * x + at_mul(zz, mu)
            rp = a_mul(x, mu) + s - b
            t5 = vec5d()
            for j in range(5):
                t5[j] = (zz[j] * rp[j] - s[j] * zz[j]) / s[j]
            u = k_inv(s, zz, lam, mu) * (-rd - at_mul(t5, mu))
            DXA[w, i] = u
            v += m_mul(R, c, u)
        q = chol6_solve(L, _tile_sum6(v))
        # affine step: dx = u - K^-1 M^T q; step length and the terms of mu_aff(alpha)
        alpha = one
        a1 = wp.float64(0.0)
        a2 = wp.float64(0.0)
        for i in range(lane, nact, bd):
            R = BS[w, i]
            c = P[w, i]
            s = S[w, i]
            zz = Z[w, i]
            dxa = DXA[w, i] - k_inv(s, zz, lam, mu) * mt_mul(R, c, q)
            DXA[w, i] = dxa
            rp = a_mul(X[w, i], mu) + s - b
            ds = -rp - a_mul(dxa, mu)
            dz = vec5d()
            for j in range(5):
                dz[j] = -zz[j] - zz[j] * ds[j] / s[j]
            alpha = max_step(s, ds, alpha)
            alpha = max_step(zz, dz, alpha)
            a1 += wp.dot(s, dz) + wp.dot(zz, ds)
            a2 += wp.dot(ds, dz)
        alpha = _tile_min(alpha)
        aa = _tile_sum6(vec6d(a1, a2, wp.float64(0.0), wp.float64(0.0), wp.float64(0.0), wp.float64(0.0)))
        mu_aff = (e[6] + alpha * aa[0] + alpha * alpha * aa[1]) / m
        sigma = mu_aff / mu_c
        sigma = sigma * sigma * sigma
        sm = sigma * mu_c
        # corrector: rc = s z + ds_aff dz_aff - sigma mu
        v = vec6d()
        for i in range(lane, nact, bd):
            R = BS[w, i]
            c = P[w, i]
            s = S[w, i]
            zz = Z[w, i]
            x = X[w, i]
            rd = mt_mul(R, c, r6) + lam * x + at_mul(zz, mu)
            rp = a_mul(x, mu) + s - b
            ds = -rp - a_mul(DXA[w, i], mu)
            t5 = vec5d()
            for j in range(5):
                dzj = -zz[j] - zz[j] * ds[j] / s[j]
                rc = s[j] * zz[j] + ds[j] * dzj - sm
                t5[j] = (zz[j] * rp[j] - rc) / s[j]
            u = k_inv(s, zz, lam, mu) * (-rd - at_mul(t5, mu))
            DX[w, i] = u
            v += m_mul(R, c, u)
        q = chol6_solve(L, _tile_sum6(v))
        alpha = one
        for i in range(lane, nact, bd):
            R = BS[w, i]
            c = P[w, i]
            s = S[w, i]
            zz = Z[w, i]
            dx = DX[w, i] - k_inv(s, zz, lam, mu) * mt_mul(R, c, q)
            DX[w, i] = dx
            rp = a_mul(X[w, i], mu) + s - b
            ds = -rp - a_mul(dx, mu)
            dz = corrector_dz(s, zz, -rp - a_mul(DXA[w, i], mu), ds, sm)
            alpha = max_step(s, ds, alpha)
            alpha = max_step(zz, dz, alpha)
        alpha = wp.min(one, wp.float64(0.99) * _tile_min(alpha))
        if not (alpha > wp.float64(1e-12)) or not wp.isfinite(sigma):
            stalled = 1
            break  # at the limits of FP64: keep the current (interior) point
        for i in range(lane, nact, bd):
            s = S[w, i]
            zz = Z[w, i]
            x = X[w, i]
            rp = a_mul(x, mu) + s - b
            dx = DX[w, i]
            ds = -rp - a_mul(dx, mu)
            dz = corrector_dz(s, zz, -rp - a_mul(DXA[w, i], mu), ds, sm)
            X[w, i] = x + alpha * dx
            S[w, i] = s + alpha * ds
            Z[w, i] = zz + alpha * dz
        done = k + 1
    return vec3i(done, stalled, 0)


@wp.kernel(enable_backward=False)
def _allocate_tiled(
    pos: wp.array2d(dtype=wp.vec3d), nrm: wp.array2d(dtype=wp.vec3d), mask: wp.array2d(dtype=wp.int32),
    wrench: wp.array(dtype=vec6d), mu: wp.float64, fmax: wp.float64, lam: wp.float64, max_iter: int,
    ipm_first: int, ipm_more: int, newton_steps: int, tol: wp.float64, warm: int,
    NU: wp.array(dtype=vec6d), WOK: wp.array(dtype=wp.int32), IDX: wp.array2d(dtype=wp.int32),
    P: wp.array2d(dtype=wp.vec3d), BS: wp.array2d(dtype=wp.mat33d), X: wp.array2d(dtype=wp.vec3d),
    S: wp.array2d(dtype=vec5d), Z: wp.array2d(dtype=vec5d), DX: wp.array2d(dtype=wp.vec3d),
    DXA: wp.array2d(dtype=wp.vec3d),
    forces: wp.array2d(dtype=wp.vec3d), info: wp.array(dtype=vec4d), status: wp.array(dtype=wp.int32),
):
    """One block per world (launch_tiled). Work arrays are [world, slot]; NU/WOK: the warm-start
    dual point per world and whether it is valid (certified, not reset)."""
    w, lane = wp.tid()
    bd = wp.block_dim()
    n = pos.shape[1]
    wr = wrench[w]
    zero3 = wp.vec3d()
    one = wp.float64(1.0)
    half = wp.float64(0.5)
    # compaction: lane l owns anchors l, l + bd, ...; slots in (lane, anchor) order
    cnt = int(0)
    bad = int(0)
    for a in range(lane, n, bd):
        if mask[w, a] != 0:
            cnt += 1
            c = pos[w, a]
            nn = nrm[w, a]
            if not (wp.isfinite(c[0]) and wp.isfinite(c[1]) and wp.isfinite(c[2]) and wp.isfinite(nn[0])
                    and wp.isfinite(nn[1]) and wp.isfinite(nn[2])):
                bad = 1
        else:
            forces[w, a] = zero3
    if lane == 0:
        for i in range(6):
            if not wp.isfinite(wr[i]):
                bad = 1
    off = wp.untile(wp.tile_scan_exclusive(wp.tile(cnt)))
    nact = wp.tile_sum(wp.tile(cnt))[0]
    bad = wp.tile_max(wp.tile(bad))[0]
    if bad != 0 or nact == 0:
        for a in range(lane, n, bd):
            forces[w, a] = zero3
        if lane == 0:
            info[w] = vec4d()
            WOK[w] = 0
            if bad != 0:
                status[w] = 2
            else:
                status[w] = 3
        return
    k = off
    for a in range(lane, n, bd):
        if mask[w, a] != 0:
            IDX[w, k] = a
            P[w, k] = pos[w, a]
            BS[w, k] = tangent_basis(wp.normalize(nrm[w, a]))
            k += 1
    # the compacted slots are read by other lanes below: the block reduction is the barrier
    nact = wp.tile_sum(wp.tile(k - off))[0]
    ipm_it = int(0)
    nt_it = int(0)
    done = int(0)
    nu_best = vec6d()
    gap_best = wp.float64(1e300)
    obj_best = wp.float64(0.0)
    if warm != 0 and WOK[w] != 0:
        r = _newton(w, lane, bd, nact, NU[w], wr, P, BS, mu, fmax, lam, tol, newton_steps)
        nt_it += int(r[8])
        if r[6] < gap_best:  # false for a non-finite warm start: it is ignored
            nu_best = vec6d(r[0], r[1], r[2], r[3], r[4], r[5])
            gap_best = r[6]
            obj_best = r[7]
            if _certified(gap_best, obj_best, tol, wr):
                done = 1
    used_ipm = int(0)
    if done == 0:
        used_ipm = 1
        b = b_vec(fmax)
        scale = wp.max(one, wp.length(wr))
        for i in range(lane, nact, bd):
            x0 = wp.vec3d(wp.float64(0.01) * fmax, wp.float64(0.0), wp.float64(0.0))
            X[w, i] = x0
            s0 = b - a_mul(x0, mu)
            sv = vec5d()
            zv = vec5d()
            for r5 in range(5):
                sv[r5] = wp.max(s0[r5], wp.float64(1e-2) * scale)
                zv[r5] = one
            S[w, i] = sv
            Z[w, i] = zv
        n_run = ipm_first
        while done == 0 and ipm_it < max_iter:
            n_run = wp.min(n_run, max_iter - ipm_it)
            res = _ipm_iterations(w, lane, bd, nact, n_run, wr, P, BS, X, S, Z, DXA, DX, mu, fmax, lam)
            ipm_it += res[0]
            y = vec6d()
            for i in range(lane, nact, bd):
                y += m_mul(BS[w, i], P[w, i], X[w, i])
            nu0 = _tile_sum6(y) - wr
            r = _newton(w, lane, bd, nact, nu0, wr, P, BS, mu, fmax, lam, tol, newton_steps)
            nt_it += int(r[8])
            if r[6] < gap_best:
                nu_best = vec6d(r[0], r[1], r[2], r[3], r[4], r[5])
                gap_best = r[6]
                obj_best = r[7]
            if _certified(gap_best, obj_best, tol, wr) or res[1] != 0:
                done = 1
            n_run = ipm_more
    # output: f(nu_best), or the projected interior-point iterate where its objective is lower
    yd = vec6d()
    yp = vec6d()
    ffd = wp.float64(0.0)
    ffp = wp.float64(0.0)
    for i in range(lane, nact, bd):
        R = BS[w, i]
        c = P[w, i]
        xd = project_pyramid(-mt_mul(R, c, nu_best) / lam, mu, fmax)
        DX[w, i] = xd
        yd += m_mul(R, c, xd)
        ffd += wp.dot(xd, xd)
        if used_ipm != 0:
            xp = project_pyramid(X[w, i], mu, fmax)
            DXA[w, i] = xp
            yp += m_mul(R, c, xp)
            ffp += wp.dot(xp, xp)
    Cp = vec21d()  # the projected iterate's sums ride in the 6x6 slot
    for j in range(6):
        Cp[j] = yp[j]
    Cp[6] = ffp
    e = _tile_sum28(_pack(yd, ffd, Cp))
    yd = _unpack_y(e)
    ffd = e[6]
    yp = vec6d(e[7], e[8], e[9], e[10], e[11], e[12])
    ffp = e[13]
    obj_d = half * wp.dot(yd - wr, yd - wr) + half * lam * ffd
    gd = yd - wr - nu_best
    gap = half * wp.dot(gd, gd)
    obj = obj_d
    use_p = int(0)
    if used_ipm != 0:
        obj_p = half * wp.dot(yp - wr, yp - wr) + half * lam * ffp
        if obj_p < obj_d:
            use_p = 1
            obj = obj_p
            gap = wp.max(gap - (obj_d - obj_p), wp.float64(0.0))
    for i in range(lane, nact, bd):
        xa = DX[w, i]
        if use_p != 0:
            xa = DXA[w, i]
        forces[w, IDX[w, i]] = BS[w, i] * xa
    if lane == 0:
        ok = _certified(gap, obj, tol, wr)
        info[w] = vec4d(wp.float64(ipm_it), wp.float64(nt_it), gap, obj)
        NU[w] = nu_best
        if ok:
            status[w] = 0
            WOK[w] = 1
        else:
            status[w] = 1
            WOK[w] = 0


def alloc_work_tiled(nworld: int, nanchor: int, device) -> dict:
    slot = {"IDX": wp.int32, "P": wp.vec3d, "BS": wp.mat33d, "X": wp.vec3d, "S": vec5d, "Z": vec5d, "DX": wp.vec3d,
            "DXA": wp.vec3d}
    work = {k: wp.zeros((nworld, nanchor), dtype=t, device=device) for k, t in slot.items()}
    work["NU"] = wp.zeros(nworld, dtype=vec6d, device=device)
    work["WOK"] = wp.zeros(nworld, dtype=wp.int32, device=device)
    return work


def allocate_tiled(pos, nrm, mask, wrench, mu, fmax, lam, max_iter, ipm_first, ipm_more, newton_steps, tol, warm,
                   work, forces, info, status, block_dim: int = 32) -> None:
    """One launch for all worlds, one block of `block_dim` lanes per world (1 on Warp's CPU backend
    unless ``wp.config.enable_cpu_blocks``). `work` from ``alloc_work_tiled``. Graph-capturable:
    no host synchronisation, the warm flag is per world on the device (WOK)."""
    wp.launch_tiled(_allocate_tiled, dim=[pos.shape[0]],
                    inputs=[pos, nrm, mask, wrench, wp.float64(mu), wp.float64(fmax), wp.float64(lam), int(max_iter),
                            int(ipm_first), int(ipm_more), int(newton_steps), wp.float64(tol), int(warm)],
                    outputs=[work["NU"], work["WOK"], work["IDX"], work["P"], work["BS"], work["X"], work["S"],
                             work["Z"], work["DX"], work["DXA"], forces, info, status],
                    block_dim=block_dim, device=pos.device)


@wp.kernel(enable_backward=False)
def _reset_warm(mask: wp.array(dtype=wp.int32), WOK: wp.array(dtype=wp.int32)):
    w = wp.tid()
    if mask[w] != 0:
        WOK[w] = 0


def reset_warm(mask, WOK) -> None:
    """Worlds with mask != 0 start their next solve cold."""
    wp.launch(_reset_warm, dim=WOK.shape[0], inputs=[mask], outputs=[WOK], device=WOK.device)
