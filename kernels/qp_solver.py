"""The batched force-allocation solver (paper Alg. 1), one block of `block_dim` lanes per world, FP64.

The problem and its per-anchor structure are `qp_assembly`'s. Per world the active anchors are
compacted into slots, lane l handles slots l, l + block_dim, ...; the 6-vector and 6x6 sums are
block reductions (``wp.tile_sum`` of per-lane partial sums, one packed vector per pass); every lane
then holds the same reduced values, so control flow stays uniform in the block and each world
exits as soon as it is certified. With block_dim = 1 (Warp's CPU default) the same code is the
serial solver. (The previous solver, one thread per world, is `qp_ipm`; it is latency-bound on a GPU:
each thread walks every interior-point iteration serially over its anchors and a warp waits for its
slowest world.)

Per world: (1) warm start: semismooth Newton on the 6-D dual from the previous call's certified
dual point; (2) if not certified: Mehrotra interior-point iterations from a cold start (the Newton
matrix blockdiag(K_a) + M^T M, M = G R of rank 6, inverted by Woodbury with k arrow-shaped 3x3
block inverses `k_inv` and one 6x6 Cholesky), then dual Newton from nu = G x - w; more IPM
iterations and another polish if still not certified. The dual: phi(nu) = 0.5 |nu|^2 +
nu.(w - G f(nu)) - 0.5 lam |f(nu)|^2 with f(nu) = P_K(-G^T nu / lam) (per-anchor projection,
always feasible), grad = -(G f - w - nu), generalized Hessian I + G J G^T / lam (J the projection's
Jacobian); the duality gap of f(nu) is exactly 0.5 |G f(nu) - w - nu|^2 (the certificate,
`info.gap`). Certified: gap <= tol * objective + 1e-14 (1 + |w|^2). The output is f(nu), or the
projected interior-point iterate where its objective is lower; masked anchors get exactly zero.

Per world `info` = (IPM iterations, Newton steps, duality-gap certificate, objective, dual
evaluations: Newton's and its line searches', the unit of its work) and `status`
= 0 solved (certified), 1 not certified within the budget, 2 non-finite input (zero field),
3 no active anchor (zero field).
"""

from __future__ import annotations

import warp as wp

from fold_warp.kernels.qp_assembly import a_mul, at_mul, b_vec, m_mul, mt_mul, project_pyramid, \
    project_pyramid_jac, skew, tangent_basis
from fold_warp.kernels.types import vec5d, vec6d

mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)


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


vec21d = wp.types.vector(length=21, dtype=wp.float64)  # symmetric 6x6, upper triangle row by row
vec28d = wp.types.vector(length=28, dtype=wp.float64)  # one packed block reduction: (y, scalar, sym 6x6)
vec10d = wp.types.vector(length=10, dtype=wp.float64)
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
            max_steps: int) -> vec10d:
    """Semismooth Newton with backtracking (Armijo on phi) on the dual from nu0. Returns
    (nu (6), gap, objective, steps, dual evaluations); every lane gets the same values."""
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
    evals = int(1)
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
            evals += 1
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
    out = vec10d()
    for j in range(6):
        out[j] = nu[j]
    out[6] = gap
    out[7] = obj
    out[8] = wp.float64(steps)
    out[9] = wp.float64(evals)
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
    ipm_first: int, ipm_more: int, newton_steps: int, tol: wp.float64, warm: int, warm_steps: int,
    NU: wp.array(dtype=vec6d), WOK: wp.array(dtype=wp.int32), IDX: wp.array2d(dtype=wp.int32),
    P: wp.array2d(dtype=wp.vec3d), BS: wp.array2d(dtype=wp.mat33d), X: wp.array2d(dtype=wp.vec3d),
    S: wp.array2d(dtype=vec5d), Z: wp.array2d(dtype=vec5d), DX: wp.array2d(dtype=wp.vec3d),
    DXA: wp.array2d(dtype=wp.vec3d),
    forces: wp.array2d(dtype=wp.vec3d), info: wp.array(dtype=vec5d), status: wp.array(dtype=wp.int32),
):
    """One block per world (launch_tiled). Work arrays are [world, slot]; NU/WOK: the warm-start
    dual point per world and whether it is valid (certified, not reset); `warm_steps`: the Newton
    budget of the warm attempt (0: every world solves cold)."""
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
            info[w] = vec5d()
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
    ev_it = int(0)
    done = int(0)
    nu_best = vec6d()
    gap_best = wp.float64(1e300)
    obj_best = wp.float64(0.0)
    if warm != 0 and warm_steps > 0 and WOK[w] != 0:
        r = _newton(w, lane, bd, nact, NU[w], wr, P, BS, mu, fmax, lam, tol, warm_steps)
        nt_it += int(r[8])
        ev_it += int(r[9])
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
            ev_it += int(r[9])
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
        info[w] = vec5d(wp.float64(ipm_it), wp.float64(nt_it), gap, obj, wp.float64(ev_it))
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
                   work, forces, info, status, warm_steps: int, block_dim: int = 32) -> None:
    """One launch for all worlds, one block of `block_dim` lanes per world (1 on Warp's CPU backend
    unless ``wp.config.enable_cpu_blocks``). `work` from ``alloc_work_tiled``. Graph-capturable:
    no host synchronisation, the warm flag is per world on the device (WOK). `warm_steps`: Newton
    steps of the warm attempt before a world falls back to the cold path."""
    wp.launch_tiled(_allocate_tiled, dim=[pos.shape[0]],
                    inputs=[pos, nrm, mask, wrench, wp.float64(mu), wp.float64(fmax), wp.float64(lam), int(max_iter),
                            int(ipm_first), int(ipm_more), int(newton_steps), wp.float64(tol), int(warm), int(warm_steps)],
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
