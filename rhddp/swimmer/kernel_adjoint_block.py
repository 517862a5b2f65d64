"""The reverse pass of :mod:`rhddp.swimmer.kernel_adjoint` in blocks of samples (the layout of
the kernel's blocked step, :func:`rhddp.swimmer.kernel._f_block`): ``(rows, _BLOCK)`` arrays,
samples innermost, so that every statement is a loop over the columns of a block.

The columns of a block are the complex-step copies ``(sample, direction)`` of ``λᵀ F_zz``; the
forward pass is the kernel's own blocked dynamics, whose scratch (one per RK4 stage, the tape)
the reverse pass reads. The same arithmetic as the per-sample :func:`~rhddp.swimmer.
kernel_adjoint._f_vjp` (its test oracle), in the blocked scratch layout (row ``r d + i`` is
entry ``(r, i)``): after :func:`_f_block`, rows ``17 d, 18 d`` hold the net joint forces and
``21 d, 21 d + 1`` the centre-velocity means.
"""

from __future__ import annotations

import numba
import numpy as np

from rhddp.ddp.backward_kernel import _factor
from rhddp.swimmer.kernel import _BLOCK, _N_SCRATCH, _f_block, _nose_offset_block, _padded, sincos

#: Rows of the adjoint scratch ``G``: 15 per link (those of ``kernel_adjoint._f_vjp``), then
#: ``v̄_0, v̄_1``, the means' adjoints and a row of zeros.
_N_ADJ = 15


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _f_vjp_block(x, P, mu, total_mass, S, ob, xbar, ubar, G, L):
    """Adds ``[f_xᵀ ob, f_uᵀ ob]`` to ``xbar (n, _BLOCK)``, ``ubar (m, _BLOCK)`` for the first
    ``L`` columns, from the scratch ``S (_N_SCRATCH d, _BLOCK)`` :func:`_f_block` left at ``x``.
    G: scratch (_N_ADJ d + 5, _BLOCK)."""
    d = P.shape[1]
    J = d - 1
    V0, V1, MX, MY, ZR = 15 * d, 15 * d + 1, 15 * d + 2, 15 * d + 3, 15 * d + 4
    z0 = 0.0 * ob[0, 0]
    for r in range(G.shape[0]):
        for b in range(L):
            G[r, b] = z0
    for b in range(L):
        G[V0, b] = ob[0, b]
        G[V1, b] = ob[1, b]
    inv_M = 1.0 / total_mass
    # out[4+d+i] = (T_i − ½ l_i (c_i sy_i − s_i sx_i)) / I_i; sx, sy: rows 17 d, 18 d
    for i in range(d):
        k = P[4, i] / P[8, i]
        inv_I = 1.0 / P[8, i]
        for b in range(L):
            q = ob[4 + d + i, b]
            G[2 * d + i, b] = ob[2 + i, b]
            G[3 * d + i, b] = q * inv_I
            G[d + i, b] = -q * k * S[18 * d + i, b]
            G[i, b] = q * k * S[17 * d + i, b]
        for j in (i - 1, i):  # f_j enters the links j and j + 1
            if 0 <= j < J:
                for b in range(L):
                    q = ob[4 + d + i, b] * k
                    G[8 * d + j, b] += q * S[d + i, b]
                    G[9 * d + j, b] -= q * S[i, b]
    # b̄ = A⁻¹ f̄ with the forward factorization (rows 10 d, 11 d)
    for j in range(J):
        if j == 0:
            for b in range(L):
                G[10 * d, b] = G[8 * d, b]
                G[11 * d, b] = G[9 * d, b]
        else:
            inv_mj = P[1, j]
            for b in range(L):
                cxx = S[11 * d + j, b] - inv_mj
                cxy = S[12 * d + j, b]
                cyy = S[13 * d + j, b] - inv_mj
                w11 = cxx * S[14 * d + j - 1, b] + cxy * S[15 * d + j - 1, b]
                w12 = cxx * S[15 * d + j - 1, b] + cxy * S[16 * d + j - 1, b]
                w21 = cxy * S[14 * d + j - 1, b] + cyy * S[15 * d + j - 1, b]
                w22 = cxy * S[15 * d + j - 1, b] + cyy * S[16 * d + j - 1, b]
                G[10 * d + j, b] = G[8 * d + j, b] - (w11 * G[10 * d + j - 1, b]
                                                      + w12 * G[11 * d + j - 1, b])
                G[11 * d + j, b] = G[9 * d + j, b] - (w21 * G[10 * d + j - 1, b]
                                                      + w22 * G[11 * d + j - 1, b])
    for j in range(J - 1, -1, -1):
        if j == J - 1:
            for b in range(L):
                bx = G[10 * d + j, b]
                by = G[11 * d + j, b]
                G[10 * d + j, b] = S[14 * d + j, b] * bx + S[15 * d + j, b] * by
                G[11 * d + j, b] = S[15 * d + j, b] * bx + S[16 * d + j, b] * by
        else:
            inv_mn = P[1, j + 1]
            for b in range(L):
                cxx = S[11 * d + j + 1, b] - inv_mn
                cxy = S[12 * d + j + 1, b]
                cyy = S[13 * d + j + 1, b] - inv_mn
                bx = G[10 * d + j, b] - (cxx * G[10 * d + j + 1, b] + cxy * G[11 * d + j + 1, b])
                by = G[11 * d + j, b] - (cxy * G[10 * d + j + 1, b] + cyy * G[11 * d + j + 1, b])
                G[10 * d + j, b] = S[14 * d + j, b] * bx + S[15 * d + j, b] * by
                G[11 * d + j, b] = S[15 * d + j, b] * bx + S[16 * d + j, b] * by
    # Ā = −b̄ fᵀ onto the links' β e eᵀ (rows 12 d-14 d); f: rows 19 d, 20 d
    for i in range(d):
        for j in (i - 1, i):  # the diagonal blocks that hold link i
            if 0 <= j < J:
                for b in range(L):
                    G[12 * d + i, b] -= G[10 * d + j, b] * S[19 * d + j, b]
                    G[13 * d + i, b] -= (G[10 * d + j, b] * S[20 * d + j, b]
                                         + G[11 * d + j, b] * S[19 * d + j, b])
                    G[14 * d + i, b] -= G[11 * d + j, b] * S[20 * d + j, b]
        if 0 < i < J:  # the off-diagonal blocks (i−1, i), (i, i−1)
            p = i - 1
            for b in range(L):
                G[12 * d + i, b] -= (G[10 * d + p, b] * S[19 * d + i, b]
                                     + G[10 * d + i, b] * S[19 * d + p, b])
                G[13 * d + i, b] -= (G[10 * d + p, b] * S[20 * d + i, b]
                                     + G[11 * d + p, b] * S[19 * d + i, b]
                                     + G[10 * d + i, b] * S[20 * d + p, b]
                                     + G[11 * d + i, b] * S[19 * d + p, b])
                G[14 * d + i, b] -= (G[11 * d + p, b] * S[20 * d + i, b]
                                     + G[11 * d + i, b] * S[20 * d + p, b])
    for i in range(d):
        inv_m, beta, h, hl = P[1, i], P[2, i], P[3, i], P[4, i]
        kn, kt, rot = P[5, i], P[6, i], P[7, i]
        # b_j = F_j/m_j − F_{j+1}/m_{j+1} + r_j + r_{j+1}: link i is in b_i and b_{i−1}
        rix, riy = (10 * d + i, 11 * d + i) if i < J else (ZR, ZR)
        rpx, rpy = (10 * d + i - 1, 11 * d + i - 1) if i > 0 else (ZR, ZR)
        for b in range(L):
            c = S[i, b]
            s = S[d + i, b]
            w = x[4 + d + i, b]
            r7b = G[rix, b] + G[rpx, b]
            r8b = G[riy, b] + G[rpy, b]
            Fxb = (G[rix, b] - G[rpx, b]) * inv_m + ob[2 + d, b] * inv_M
            Fyb = (G[riy, b] - G[rpy, b]) * inv_m + ob[3 + d, b] * inv_M
            hT = h * S[4 * d + i, b]
            lw2 = hl * w * w
            hTb = -r7b * s + r8b * c
            lw2b = -r7b * c - r8b * s
            a11, a12, a22 = G[12 * d + i, b], G[13 * d + i, b], G[14 * d + i, b]
            sb = -r7b * hT - r8b * lw2 + 2.0 * beta * s * a11 - beta * c * a12
            cb = -r7b * lw2 + r8b * hT - beta * s * a12 + 2.0 * beta * c * a22
            Tb = G[3 * d + i, b] + h * hTb
            G[3 * d + i, b] = Tb
            wb = G[2 * d + i, b] + 2.0 * hl * w * lw2b - rot * Tb
            vx = x[2 + d, b] + S[5 * d + i, b] - S[21 * d, b]
            vy = x[3 + d, b] + S[6 * d + i, b] - S[21 * d + 1, b]
            an = kn * (vx * s - vy * c)
            at = kt * (vx * c + vy * s)
            anb = -Fxb * s + Fyb * c
            atb = -Fxb * c - Fyb * s
            sb += -Fxb * an - Fyb * at + kn * anb * vx + kt * atb * vy
            cb += -Fxb * at + Fyb * an - kn * anb * vy + kt * atb * vx
            vxb = kn * anb * s + kt * atb * c
            vyb = -kn * anb * c + kt * atb * s
            G[V0, b] += vxb
            G[V1, b] += vyb
            G[MX, b] -= vxb
            G[MY, b] -= vyb
            G[6 * d + i, b] = vxb
            G[7 * d + i, b] = vyb
            G[i, b] += sb
            G[d + i, b] += cb
            G[2 * d + i, b] = wb
        if i < J:  # T = τ_i − τ_{i−1} − rot w
            for b in range(L):
                ubar[i, b] += G[3 * d + i, b]
        if i > 0:
            for b in range(L):
                ubar[i - 1, b] -= G[3 * d + i, b]
    for i in range(1, d):
        m_i = mu[i]
        for b in range(L):
            G[6 * d + i, b] += m_i * G[MX, b]
            G[7 * d + i, b] += m_i * G[MY, b]
    for i in range(d - 1, 0, -1):  # the centre velocities' recursion, reversed
        li, lp = P[0, i], P[0, i - 1]
        for b in range(L):
            wi = li * x[4 + d + i, b]
            wp = lp * x[3 + d + i, b]
            r5b = G[6 * d + i, b]
            r6b = G[7 * d + i, b]
            G[6 * d + i - 1, b] += r5b
            G[7 * d + i - 1, b] += r6b
            wpb = -0.5 * r5b * S[d + i - 1, b] + 0.5 * r6b * S[i - 1, b]
            wib = -0.5 * r5b * S[d + i, b] + 0.5 * r6b * S[i, b]
            G[i - 1, b] += -0.5 * r5b * wp
            G[i, b] += -0.5 * r5b * wi
            G[d + i - 1, b] += 0.5 * r6b * wp
            G[d + i, b] += 0.5 * r6b * wi
            G[2 * d + i, b] += li * wib
            G[2 * d + i - 1, b] += lp * wpb
    for i in range(d):
        for b in range(L):
            xbar[2 + i, b] += S[i, b] * G[i, b] - S[d + i, b] * G[d + i, b]
            xbar[4 + d + i, b] += G[2 * d + i, b]
    for b in range(L):
        xbar[2 + d, b] += G[V0, b]
        xbar[3 + d, b] += G[V1, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_forward_block(x, u, P, mu, total_mass, dt, substeps, out, XS, SS, k, L):
    """The blocked step, keeping the tape: ``XS (substeps, 4, n, _BLOCK)`` each stage's input,
    ``SS (substeps, 4, _N_SCRATCH d, _BLOCK)`` its scratch; k: (4, n, _BLOCK) the stages."""
    n = x.shape[0]
    for i in range(n):
        for b in range(L):
            out[i, b] = x[i, b]
    for q in range(substeps):
        xs = XS[q]
        for i in range(n):
            for b in range(L):
                xs[0, i, b] = out[i, b]
        for s in range(4):
            if s > 0:
                a = dt if s == 3 else 0.5 * dt
                for i in range(n):
                    for b in range(L):
                        xs[s, i, b] = xs[0, i, b] + a * k[s - 1, i, b]
            _f_block(xs[s], u, P, mu, total_mass, k[s], SS[q, s], L)
        for i in range(n):
            for b in range(L):
                out[i, b] = xs[0, i, b] + (dt / 6.0) * (k[0, i, b] + 2.0 * (k[1, i, b] + k[2, i, b])
                                                       + k[3, i, b])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_vjp_block(P, mu, total_mass, dt, substeps, XS, SS, ob, xbar, ubar, kb, tb, oc, G, L):
    """The adjoint of :func:`_rk4_forward_block` from its tape: ``xbar = F_xᵀ ob`` (written),
    ``ubar += F_uᵀ ob``; kb, tb, oc: scratch (n, _BLOCK)."""
    n = ob.shape[0]
    for i in range(n):
        for b in range(L):
            xbar[i, b] = ob[i, b]
            tb[i, b] = 0.0 * ob[0, 0]
    for q in range(substeps - 1, -1, -1):
        for i in range(n):
            for b in range(L):
                oc[i, b] = xbar[i, b]
        for s in range(3, -1, -1):
            w = dt / 6.0 if s == 0 or s == 3 else dt / 3.0
            for i in range(n):
                for b in range(L):
                    kb[i, b] = w * oc[i, b] + tb[i, b]
                    tb[i, b] = 0.0 * ob[0, 0]
            _f_vjp_block(XS[q, s], P, mu, total_mass, SS[q, s], kb, tb, ubar, G, L)
            a = 0.0 if s == 0 else (dt if s == 3 else 0.5 * dt)
            for i in range(n):
                for b in range(L):
                    xbar[i, b] += tb[i, b]
                    tb[i, b] = a * tb[i, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _nose_offset_vjp_block(th, P, mu, oxb, oyb, thbar, R, L):
    """Adds to ``thbar (d, _BLOCK)`` the adjoint of the nose offset at the angles ``th (d,
    _BLOCK)`` for ``oxb, oyb (_BLOCK,)``. R: scratch (2 d + 2, _BLOCK) (c̄, s̄, running sums)."""
    d = th.shape[0]
    ax, ay = 2 * d, 2 * d + 1
    for r in range(2 * d + 2):
        for b in range(L):
            R[r, b] = 0.0 * oxb[0]
    h0 = P[4, 0]
    for b in range(L):
        R[0, b] = -h0 * oxb[b]
        R[d, b] = -h0 * oyb[b]
    for i in range(d - 1, 0, -1):
        m_i, lp, li = mu[i], 0.5 * P[0, i - 1], 0.5 * P[0, i]
        for b in range(L):
            R[ax, b] -= m_i * oxb[b]
            R[ay, b] -= m_i * oyb[b]
            R[i - 1, b] += lp * R[ax, b]
            R[i, b] += li * R[ax, b]
            R[d + i - 1, b] += lp * R[ay, b]
            R[d + i, b] += li * R[ay, b]
    for i in range(d):
        for b in range(L):
            s, c = sincos(th[i, b])
            thbar[i, b] += c * R[d + i, b] - s * R[i, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step_vjp_block(z, u, lam, P, mu, total_mass, dt, substeps, internal, zo, zbar, ubar, T, L):
    """:func:`~rhddp.swimmer.kernel_adjoint._step_vjp_one` for the first ``L`` columns of
    ``z (n, _BLOCK)``, ``u (m, _BLOCK)``, ``lam (n, _BLOCK)``: writes the step ``zo``, ``zbar``
    and ``ubar``. T: the work arrays of :func:`_block_work`."""
    XS, SS, k, xa, xb, ob, xab, kb, tb, oc, G, R, R2, th, c0, ox, oy, v = T
    d = P.shape[1]
    z0 = 0.0 * lam[0, 0]
    for i in range(ubar.shape[0]):
        for b in range(L):
            ubar[i, b] = z0
    if not internal:
        _rk4_forward_block(z, u, P, mu, total_mass, dt, substeps, zo, XS, SS, k, L)
        _rk4_vjp_block(P, mu, total_mass, dt, substeps, XS, SS, lam, zbar, ubar, kb, tb, oc, G, L)
        return
    # forward: the nose-origin pose, RK4, the map back (kernel._internal_block)
    for b in range(L):
        xa[2, b] = z0
    for i in range(1, d):
        for b in range(L):
            xa[2 + i, b] = xa[1 + i, b] + z[1 + i, b]
    _nose_offset_block(xa[2: 2 + d], P, mu, R2, ox, oy, c0, L)
    for b in range(L):
        xa[0, b] = -ox[b]
        xa[1, b] = -oy[b]
        xa[2 + d, b] = z[d + 1, b]
        xa[3 + d, b] = -z[d + 2, b]
    for i in range(d):
        for b in range(L):
            xa[4 + d + i, b] = z[d + 3 + i, b]
    _rk4_forward_block(xa, u, P, mu, total_mass, dt, substeps, xb, XS, SS, k, L)
    _nose_offset_block(xb[2: 2 + d], P, mu, R2, ox, oy, c0, L)
    for i in range(ob.shape[0]):
        for b in range(L):
            ob[i, b] = z0
    for b in range(L):
        c, s = c0[0, b], c0[1, b]
        px = z[0, b] - (xb[0, b] + ox[b])
        py = -z[1, b] - (xb[1, b] + oy[b])
        vx, vy = xb[2 + d, b], xb[3 + d, b]
        zo[0, b] = px * c + py * s
        zo[1, b] = px * s - py * c
        zo[d + 1, b] = vx * c + vy * s
        zo[d + 2, b] = vx * s - vy * c
        l0, l1, lv0, lv1 = lam[0, b], lam[1, b], lam[d + 1, b], lam[d + 2, b]
        pxb = l0 * c + l1 * s
        pyb = l0 * s - l1 * c
        cb = l0 * px - l1 * py + lv0 * vx - lv1 * vy
        sb = l0 * py + l1 * px + lv0 * vy + lv1 * vx
        ob[2 + d, b] = lv0 * c + lv1 * s
        ob[3 + d, b] = lv0 * s - lv1 * c
        ob[0, b] = -pxb
        ob[1, b] = -pyb
        ob[2, b] = c * sb - s * cb
        zbar[0, b] = pxb
        zbar[1, b] = -pyb
        v[0, b] = -pxb
        v[1, b] = -pyb
    for i in range(d - 1):
        for b in range(L):
            zo[2 + i, b] = xb[3 + i, b] - xb[2 + i, b]
            ob[3 + i, b] += lam[2 + i, b]
            ob[2 + i, b] -= lam[2 + i, b]
    for i in range(d):
        for b in range(L):
            zo[d + 3 + i, b] = xb[4 + d + i, b]
            ob[4 + d + i, b] = lam[d + 3 + i, b]
            th[i, b] = z0
    _nose_offset_vjp_block(xb[2: 2 + d], P, mu, v[0], v[1], th, R, L)
    for i in range(d):
        for b in range(L):
            ob[2 + i, b] += th[i, b]
    _rk4_vjp_block(P, mu, total_mass, dt, substeps, XS, SS, ob, xab, ubar, kb, tb, oc, G, L)
    # reverse of the placement
    for b in range(L):
        zbar[d + 1, b] = xab[2 + d, b]
        zbar[d + 2, b] = -xab[3 + d, b]
        v[0, b] = -xab[0, b]
        v[1, b] = -xab[1, b]
    for i in range(d):
        for b in range(L):
            zbar[d + 3 + i, b] = xab[4 + d + i, b]
            th[i, b] = xab[2 + i, b]
    _nose_offset_vjp_block(xa[2: 2 + d], P, mu, v[0], v[1], th, R, L)
    for b in range(L):
        v[0, b] = z0
    for i in range(d - 1, 0, -1):  # θ_i = Σ_{k<=i} z[1+k]
        for b in range(L):
            v[0, b] += th[i, b]
            zbar[1 + i, b] = v[0, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _block_work(like, d, substeps):
    """Work arrays of :func:`_step_vjp_block`, of ``like``'s dtype."""
    n = 4 + 2 * d
    t = like.dtype
    B = _BLOCK
    return (np.zeros((substeps, 4, n, B), dtype=t),
            np.zeros((substeps, 4, _N_SCRATCH * d, B), dtype=t), np.zeros((4, n, B), dtype=t),
            np.zeros((n, B), dtype=t), np.zeros((n, B), dtype=t), np.zeros((n, B), dtype=t),
            np.zeros((n, B), dtype=t), np.zeros((n, B), dtype=t), np.zeros((n, B), dtype=t),
            np.zeros((n, B), dtype=t), np.zeros((_N_ADJ * d + 5, B), dtype=t),
            np.zeros((2 * d + 2, B), dtype=t), np.zeros((4, B), dtype=t),
            np.zeros((d, B), dtype=t), np.zeros((2, B), dtype=t), np.zeros(B, dtype=t),
            np.zeros(B, dtype=t), np.zeros((2, B), dtype=t))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def hvp_work(d, m, substeps):
    """The work arrays of :func:`_hvp_blocked_range` (complex128): the step's
    (:func:`_block_work`) and the block's columns ``xc, uc, lc, zo, zb, ub`` (zeroed: padding
    columns start as finite numbers). About 2 MB at 10 links, so a caller keeps them."""
    c128 = np.empty(1, dtype=np.complex128)
    n = 4 + 2 * d
    return (_block_work(c128, d, substeps), np.zeros((n, _BLOCK), dtype=np.complex128),
            np.zeros((m, _BLOCK), dtype=np.complex128), np.zeros((n, _BLOCK), dtype=np.complex128),
            np.zeros((n, _BLOCK), dtype=np.complex128), np.zeros((n, _BLOCK), dtype=np.complex128),
            np.zeros((m, _BLOCK), dtype=np.complex128))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _hvp_blocked_range(X, U, Lam, P, mu, total_mass, dt, substeps, internal, h, F, Fz, H,
                       c0_, c1_, W):
    """:func:`~rhddp.swimmer.kernel_adjoint._hvp_range` in blocks of ``_BLOCK`` columns, over
    the ``n+m−2`` directions ``j >= 2`` of each sample only (column ``c``: sample ``c // (n+m−2)``,
    direction ``2 + c % (n+m−2)``). The first two entries enter a step affinely (the target of
    internal states, docs/design.md §4 "Target-affine samples"; the position of absolute ones):
    ``F(z + [δ, 0], u) = F(z, u) + [R δ, 0]`` with ``R`` the rotation ``[[c, −s], [s, c]]`` by
    the next nose-link angle (internal) or the identity (absolute). So ``F_z``'s first two
    columns are ``[R; 0]``, and ``λᵀ F_zz`` has a zero top-left 2×2 block and its first two rows
    are its first two columns (symmetry), which the other directions give."""
    n = X.shape[1]
    m = U.shape[1]
    E = n + m - 2
    T, xc, uc, lc, zo, zb, ub = W
    rot = T[14]  # (cos, sin) of the next nose-link angle, left by the internal forward pass
    for g0 in range(c0_, c1_, _BLOCK):
        L = min(_BLOCK, c1_ - g0)
        for j in range(L):
            b = (g0 + j) // E
            k = 2 + (g0 + j) % E
            for i in range(n):
                xc[i, j] = X[b, i]
                lc[i, j] = Lam[b, i]
            for i in range(m):
                uc[i, j] = U[b, i]
            if k < n:
                xc[k, j] = X[b, k] + 1j * h
            else:
                uc[k - n, j] = U[b, k - n] + 1j * h
        _step_vjp_block(xc, uc, lc, P, mu, total_mass, dt, substeps, internal, zo, zb, ub, T,
                        _padded(L))
        for j in range(L):
            b = (g0 + j) // E
            k = 2 + (g0 + j) % E
            for i in range(n):
                H[b, k, i] = zb[i, j].imag / h
                Fz[b, i, k] = zo[i, j].imag / h
            for i in range(m):
                H[b, k, n + i] = ub[i, j].imag / h
            H[b, 0, k] = H[b, k, 0]
            H[b, 1, k] = H[b, k, 1]
            if k == 2:
                c, s = (rot[0, j].real, rot[1, j].real) if internal else (1.0, 0.0)
                for i in range(n):
                    F[b, i] = zo[i, j].real
                    Fz[b, i, 0] = 0.0
                    Fz[b, i, 1] = 0.0
                Fz[b, 0, 0] = c
                Fz[b, 0, 1] = -s
                Fz[b, 1, 0] = s
                Fz[b, 1, 1] = c
                for i in range(2):
                    for i2 in range(2):
                        H[b, i, i2] = 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _second_order_sweep(X, U, r_tilde, Vt_N, mu, P, mu_l, total_mass, dt, substeps, internal,
                        h, W, Vt_all, y0, info, work):
    """Full DDP's backward sweep in one loop (docs/design.md §4, eqs. 4-6): at each step ``k``
    (from the last), ``λ = V'_x`` of every problem from the step after, ``F_z`` and ``λᵀ F_zz``
    of all problems at once (:func:`_hvp_blocked_range`), ``Qt = r̃ + F̃ᵀ V' F̃ + [0, λᵀ F_zz]``
    and the regularized factorization (``rhddp.ddp.backward_kernel._factor``).

    X (B, N, n), U (B, N, m) the nominal steps, r_tilde (B, N, size, size), Vt_N (B, s1, s1),
    mu (B,); writes W (B, N, m, s1), Vt_all (B, N+1, s1, s1), y0 (B, N, m) and info (B,) as
    ``backward_kernel._sweep`` (0, or 1 + the step whose factorization failed; a failed
    problem's later steps are left zero)."""
    B, N, n = X.shape
    m = U.shape[2]
    s1 = n + 1
    size = s1 + m
    Xk = np.empty((B, n))
    Uk = np.empty((B, m))
    Lk = np.empty((B, n))
    F = np.empty((B, n))
    Fz = np.empty((B, n, n + m))
    H = np.empty((B, n + m, n + m))
    Ft = np.zeros((s1, size))
    Ft[0, 0] = 1.0
    Qt = np.empty(size * size)
    L = np.empty((m, m))
    Y = np.empty((m, s1))
    for b in range(B):
        info[b] = 0
        Vt_all[b, N] = Vt_N[b]
    for k in range(N - 1, -1, -1):
        for b in range(B):
            for i in range(n):
                Xk[b, i] = X[b, k, i]
                Lk[b, i] = Vt_all[b, k + 1, 1 + i, 0]
            for i in range(m):
                Uk[b, i] = U[b, k, i]
        _hvp_blocked_range(Xk, Uk, Lk, P, mu_l, total_mass, dt, substeps, internal, h, F, Fz, H,
                           0, B * (n + m - 2), work)
        for b in range(B):
            if info[b] != 0:
                continue
            for i in range(n):
                for j in range(n + m):
                    Ft[1 + i, 1 + j] = Fz[b, i, j]
            Q = np.dot(Ft.T, np.dot(Vt_all[b, k + 1], Ft))
            for i in range(size):
                for j in range(size):
                    Qt[i * size + j] = r_tilde[b, k, i, j] + Q[i, j]
            for i in range(n + m):
                for j in range(n + m):
                    Qt[(1 + i) * size + 1 + j] += 0.5 * (H[b, i, j] + H[b, j, i])
            if not _factor(Qt, size, s1, m, mu[b], L, Y, W[b, k], y0[b, k], Vt_all[b, k]):
                info[b] = 1 + k
