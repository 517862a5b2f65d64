"""Reverse mode (adjoint) of the swimmer's compiled step, and from it ``λᵀ F_zz`` (full DDP).

The derivative Q-model's second-order term (docs/design.md §4, eq. 4) needs only the
contraction ``Σ_i λ_i ∂²F_i/∂z²`` with ``λ = V'_x``, never the tensor ``F_zz``. It is the
Jacobian of the vector-Jacobian product ``g(z) = F_zᵀ λ``, and :mod:`rhddp.swimmer.kernel`'s
code is generic in the number type, so is the reverse pass written here: run with ``z`` complex
(``z + i h e_j``, ``h = 1e-30``) and ``λ`` real, ``Im g / h`` is row ``j`` of ``λᵀ F_zz``, exact
to rounding (complex-step over reverse mode: forward-over-reverse without dual numbers).

Notation as in :mod:`rhddp.swimmer.kernel`: ``d`` links, absolute state ``x (n = 4+2d)`` or
internal state ``z (2d+3)``, action ``u (m = d-1)``, parameters ``P (9, d)``, ``mu = m_i / M``.
A bar is an adjoint: ``x̄ = ∂(λᵀ F)/∂x``.

The adjoint of each piece of a step (:func:`rhddp.swimmer.kernel._f_one` and RK4):

* the joint forces solve ``A f = b`` with ``A`` symmetric block tridiagonal (the block Thomas
  of the forward pass): ``b̄ = A⁻¹ f̄`` by the same factorization, ``Ā = −b̄ fᵀ``, summed onto
  the entries ``β e eᵀ`` of each link it is built from;
* drag, torques and the centre velocities: the chain rule through the forward recursion,
  reversed;
* RK4 (and its ``substeps``): the stages in reverse, with each stage's input and dynamics
  scratch kept from the forward pass (the tape, a few hundred numbers per sample);
* internal coordinates: the placement at the nose-origin pose and the map back.
"""

from __future__ import annotations

import threading

import numba
import numpy as np

from rhddp._threads import run_parallel
from rhddp.swimmer.kernel import (
    _BLOCK,
    _N_SCRATCH,
    _chunk_spans,
    _chunks,
    _f_one,
    _nose_offset,
    _on_chunks,
    _spans,
    _threads,
    sincos,
)

#: Rows of the adjoint scratch ``G (_N_ADJ, d)`` of :func:`_f_vjp`.
_N_ADJ = 15


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _f_vjp(x, u, P, mu, total_mass, S, ob, xbar, ubar, G):
    """Adds ``[f_xᵀ ob, f_uᵀ ob]`` to ``xbar (n,)``, ``ubar (m,)``: the adjoint of
    :func:`_f_one` at ``(x, u)``, whose scratch ``S (_N_SCRATCH, d)`` it reads (the forward
    pass's values). G: scratch (_N_ADJ, d), rows ``0 s̄, 1 c̄, 2 w̄, 3 T̄, 4-5 F̄ (drag),
    6-7 R̄ (centre velocities), 8-9 f̄ then the eliminated b̄, 10-11 b̄, 12-14 Ā = (Ā11, Ā12,
    Ā22) of each link's β e eᵀ``."""
    d = P.shape[1]
    J = d - 1
    for r in range(_N_ADJ):
        for i in range(d):
            G[r, i] = 0.0 * ob[0]
    v0b = ob[0]
    v1b = ob[1]
    fsxb = ob[2 + d] / total_mass
    fsyb = ob[3 + d] / total_mass
    # out[4+d+i] = (T_i − ½ l_i (c_i sy_i − s_i sx_i)) / I_i, s_i = f_{i−1} + f_i
    for i in range(d):
        G[2, i] += ob[2 + i]
        q = ob[4 + d + i] / P[8, i]
        hl = P[4, i]
        sx = (S[19, i - 1] if i > 0 else 0.0) + (S[19, i] if i < J else 0.0)
        sy = (S[20, i - 1] if i > 0 else 0.0) + (S[20, i] if i < J else 0.0)
        G[3, i] += q
        G[1, i] += -q * hl * sy
        G[0, i] += q * hl * sx
        sxb = q * hl * S[1, i]
        syb = -q * hl * S[0, i]
        if i < J:
            G[8, i] += sxb
            G[9, i] += syb
        if i > 0:
            G[8, i - 1] += sxb
            G[9, i - 1] += syb
    # b̄ = A⁻¹ f̄ (A symmetric) with the forward pass's factorization: elimination, then back
    # substitution in place (rows 10-11)
    for j in range(J):
        bx = G[8, j]
        by = G[9, j]
        if j > 0:
            cxx = S[11, j] - P[1, j]
            cxy = S[12, j]
            cyy = S[13, j] - P[1, j]
            w11 = cxx * S[14, j - 1] + cxy * S[15, j - 1]
            w12 = cxx * S[15, j - 1] + cxy * S[16, j - 1]
            w21 = cxy * S[14, j - 1] + cyy * S[15, j - 1]
            w22 = cxy * S[15, j - 1] + cyy * S[16, j - 1]
            bx = bx - (w11 * G[10, j - 1] + w12 * G[11, j - 1])
            by = by - (w21 * G[10, j - 1] + w22 * G[11, j - 1])
        G[10, j] = bx
        G[11, j] = by
    for j in range(J - 1, -1, -1):
        bx = G[10, j]
        by = G[11, j]
        if j < J - 1:
            cxx = S[11, j + 1] - P[1, j + 1]
            cxy = S[12, j + 1]
            cyy = S[13, j + 1] - P[1, j + 1]
            bx = bx - (cxx * G[10, j + 1] + cxy * G[11, j + 1])
            by = by - (cxy * G[10, j + 1] + cyy * G[11, j + 1])
        G[10, j] = S[14, j] * bx + S[15, j] * by
        G[11, j] = S[15, j] * bx + S[16, j] * by
    # Ā = −b̄ fᵀ onto the link entries: diagonal block j holds links j and j+1, the
    # off-diagonal blocks (j−1, j) and (j, j−1) link j's (minus 1/m_j, a constant)
    for i in range(d):
        a11 = 0.0 * ob[0]
        a12 = 0.0 * ob[0]
        a22 = 0.0 * ob[0]
        for j in (i - 1, i):
            if 0 <= j < J:
                a11 -= G[10, j] * S[19, j]
                a12 -= G[10, j] * S[20, j] + G[11, j] * S[19, j]
                a22 -= G[11, j] * S[20, j]
        if 0 < i < J:
            p, c = i - 1, i
            a11 -= G[10, p] * S[19, c] + G[10, c] * S[19, p]
            a12 -= (G[10, p] * S[20, c] + G[11, p] * S[19, c]
                    + G[10, c] * S[20, p] + G[11, c] * S[19, p])
            a22 -= G[11, p] * S[20, c] + G[11, c] * S[20, p]
        G[12, i] = a11
        G[13, i] = a12
        G[14, i] = a22
    meanx = 0.0 * ob[0]
    meany = 0.0 * ob[0]
    for i in range(1, d):
        meanx += mu[i] * S[5, i]
        meany += mu[i] * S[6, i]
    meanxb = 0.0 * ob[0]
    meanyb = 0.0 * ob[0]
    for i in range(d):
        c = S[0, i]
        s = S[1, i]
        w = x[4 + d + i]
        inv_m, beta, h, hl = P[1, i], P[2, i], P[3, i], P[4, i]
        kn, kt, rot = P[5, i], P[6, i], P[7, i]
        # b_j = F_j/m_j − F_{j+1}/m_{j+1} + r_j + r_{j+1}
        bxi = G[10, i] if i < J else 0.0
        byi = G[11, i] if i < J else 0.0
        bxp = G[10, i - 1] if i > 0 else 0.0
        byp = G[11, i - 1] if i > 0 else 0.0
        gxb = bxi - bxp
        gyb = byi - byp
        r7b = bxi + bxp
        r8b = byi + byp
        Fxb = gxb * inv_m + fsxb
        Fyb = gyb * inv_m + fsyb
        # r_i = (−hT s − lw2 c, hT c − lw2 s), hT = h T, lw2 = ½ l w²
        T = S[4, i]
        hT = h * T
        lw2 = hl * w * w
        hTb = -r7b * s + r8b * c
        lw2b = -r7b * c - r8b * s
        sb = -r7b * hT - r8b * lw2
        cb = -r7b * lw2 + r8b * hT
        Tb = G[3, i] + h * hTb
        wb = G[2, i] + 2.0 * hl * w * lw2b
        # β e eᵀ = β (s², −s c, c²)
        sb += 2.0 * beta * s * G[12, i] - beta * c * G[13, i]
        cb += -beta * s * G[13, i] + 2.0 * beta * c * G[14, i]
        # T = τ_i − τ_{i−1} − rot w
        if i < J:
            ubar[i] += Tb
        if i > 0:
            ubar[i - 1] -= Tb
        wb -= rot * Tb
        # drag F = (−an s − at c, an c − at s), an = kn (vx s − vy c), at = kt (vx c + vy s)
        vx = x[2 + d] + S[5, i] - meanx
        vy = x[3 + d] + S[6, i] - meany
        an = kn * (vx * s - vy * c)
        at = kt * (vx * c + vy * s)
        anb = -Fxb * s + Fyb * c
        atb = -Fxb * c - Fyb * s
        sb += -Fxb * an - Fyb * at + kn * anb * vx + kt * atb * vy
        cb += -Fxb * at + Fyb * an - kn * anb * vy + kt * atb * vx
        vxb = kn * anb * s + kt * atb * c
        vyb = -kn * anb * c + kt * atb * s
        v0b += vxb
        v1b += vyb
        meanxb -= vxb
        meanyb -= vyb
        G[6, i] = vxb
        G[7, i] = vyb
        G[0, i] += sb
        G[1, i] += cb
        G[2, i] = wb
    for i in range(1, d):
        G[6, i] += mu[i] * meanxb
        G[7, i] += mu[i] * meanyb
    # centre velocities: R_i = R_{i−1} + ½ (l_{i−1} w_{i−1} e_{i−1} + l_i w_i e_i), reversed
    for i in range(d - 1, 0, -1):
        wi = P[0, i] * x[4 + d + i]
        wp = P[0, i - 1] * x[3 + d + i]
        r5b = G[6, i]
        r6b = G[7, i]
        G[6, i - 1] += r5b
        G[7, i - 1] += r6b
        wpb = -0.5 * r5b * S[1, i - 1] + 0.5 * r6b * S[0, i - 1]
        wib = -0.5 * r5b * S[1, i] + 0.5 * r6b * S[0, i]
        G[0, i - 1] += -0.5 * r5b * wp
        G[0, i] += -0.5 * r5b * wi
        G[1, i - 1] += 0.5 * r6b * wp
        G[1, i] += 0.5 * r6b * wi
        G[2, i] += P[0, i] * wib
        G[2, i - 1] += P[0, i - 1] * wpb
    for i in range(d):
        xbar[2 + i] += S[0, i] * G[0, i] - S[1, i] * G[1, i]
        xbar[4 + d + i] += G[2, i]
    xbar[2 + d] += v0b
    xbar[3 + d] += v1b


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_forward(x, u, P, mu, total_mass, dt, substeps, out, XS, SS, k):
    """The step of :func:`rhddp.swimmer.kernel._rk4_one`, keeping the tape: ``XS (substeps,
    4, n)`` the input of each stage, ``SS (substeps, 4, _N_SCRATCH, d)`` its dynamics scratch.
    k: scratch (4, n) (the stages)."""
    n = x.shape[0]
    for i in range(n):
        out[i] = x[i]
    for q in range(substeps):
        xs = XS[q]
        for i in range(n):
            xs[0, i] = out[i]
        _f_one(xs[0], u, P, mu, total_mass, k[0], SS[q, 0])
        for i in range(n):
            xs[1, i] = xs[0, i] + 0.5 * dt * k[0, i]
        _f_one(xs[1], u, P, mu, total_mass, k[1], SS[q, 1])
        for i in range(n):
            xs[2, i] = xs[0, i] + 0.5 * dt * k[1, i]
        _f_one(xs[2], u, P, mu, total_mass, k[2], SS[q, 2])
        for i in range(n):
            xs[3, i] = xs[0, i] + dt * k[2, i]
        _f_one(xs[3], u, P, mu, total_mass, k[3], SS[q, 3])
        for i in range(n):
            out[i] = xs[0, i] + (dt / 6.0) * (k[0, i] + 2.0 * (k[1, i] + k[2, i]) + k[3, i])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_vjp(u, P, mu, total_mass, dt, substeps, XS, SS, ob, xbar, ubar, kb, tb, oc, G):
    """The adjoint of :func:`_rk4_forward` from its tape: ``xbar (n,) = F_xᵀ ob`` (written)
    and ``ubar (m,) += F_uᵀ ob``. kb, tb, oc: scratch (n,) (a stage's adjoint, its input's,
    the substep output's)."""
    n = ob.shape[0]
    for i in range(n):
        xbar[i] = ob[i]
    for q in range(substeps - 1, -1, -1):
        # oc: the adjoint of this substep's output; out = x + dt/6 (k1 + 2 k2 + 2 k3 + k4)
        # and stage s > 0 reads x + a_s k_{s−1} (a = ½ dt, ½ dt, dt)
        for i in range(n):
            oc[i] = xbar[i]
        for s in range(3, -1, -1):
            w = dt / 6.0 if s == 0 or s == 3 else dt / 3.0
            for i in range(n):
                kb[i] = w * oc[i] + (tb[i] if s < 3 else 0.0)
                tb[i] = 0.0 * ob[0]
            _f_vjp(XS[q, s], u, P, mu, total_mass, SS[q, s], kb, tb, ubar, G)
            a = 0.0 if s == 0 else (dt if s == 3 else 0.5 * dt)
            # tb: the adjoint of stage s's input x + a k_{s−1}: to x, and a tb to k_{s−1}
            for i in range(n):
                xbar[i] += tb[i]
                tb[i] = a * tb[i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _nose_offset_vjp(th, P, mu, oxb, oyb, thbar, R):
    """Adds to ``thbar (d,)`` the adjoint of :func:`rhddp.swimmer.kernel._nose_offset` at the
    angles ``th (d,)`` for the output adjoints ``(oxb, oyb)``. R: scratch (2, d) (c̄, s̄)."""
    d = th.shape[0]
    for i in range(d):
        R[0, i] = 0.0 * oxb
        R[1, i] = 0.0 * oxb
    R[0, 0] = -P[4, 0] * oxb
    R[1, 0] = -P[4, 0] * oyb
    ax = 0.0 * oxb
    ay = 0.0 * oxb
    for i in range(d - 1, 0, -1):  # R_i = R_{i−1} + ½ (l_{i−1} t̂_{i−1} + l_i t̂_i), mean −Σ mu R
        ax -= mu[i] * oxb
        ay -= mu[i] * oyb
        R[0, i - 1] += 0.5 * P[0, i - 1] * ax
        R[0, i] += 0.5 * P[0, i] * ax
        R[1, i - 1] += 0.5 * P[0, i - 1] * ay
        R[1, i] += 0.5 * P[0, i] * ay
    for i in range(d):
        s, c = sincos(th[i])
        thbar[i] += c * R[1, i] - s * R[0, i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step_vjp_one(z, u, lam, P, mu, total_mass, dt, substeps, internal, zo, zbar, ubar, T):
    """The step ``zo = F(z, u)`` and ``zbar = F_zᵀ λ``, ``ubar = F_uᵀ λ`` (all written) at
    ``(z, u)``, absolute or ``internal``. T: the work arrays of :func:`_work`."""
    XS, SS, k, xa, xb, ob, xab, kb, tb, oc, G, R, th = T
    d = P.shape[1]
    for i in range(ubar.shape[0]):
        ubar[i] = 0.0 * lam[0]
    if not internal:
        _rk4_forward(z, u, P, mu, total_mass, dt, substeps, zo, XS, SS, k)
        for i in range(lam.shape[0]):
            ob[i] = lam[i]
        _rk4_vjp(u, P, mu, total_mass, dt, substeps, XS, SS, ob, zbar, ubar, kb, tb, oc, G)
        return
    # forward: the nose-origin pose of _internal_step_one, RK4, the map back
    xa[2] = 0.0 * z[0]
    for i in range(1, d):
        xa[2 + i] = xa[1 + i] + z[1 + i]
    ox, oy = _nose_offset(xa[2: 2 + d], P, mu, R)
    xa[0] = -ox
    xa[1] = -oy
    xa[2 + d] = z[d + 1]
    xa[3 + d] = -z[d + 2]
    for i in range(d):
        xa[4 + d + i] = z[d + 3 + i]
    _rk4_forward(xa, u, P, mu, total_mass, dt, substeps, xb, XS, SS, k)
    s0, c0 = sincos(xb[2])
    ox, oy = _nose_offset(xb[2: 2 + d], P, mu, R)
    px = z[0] - (xb[0] + ox)
    py = -z[1] - (xb[1] + oy)
    vx = xb[2 + d]
    vy = xb[3 + d]
    zo[0] = px * c0 + py * s0
    zo[1] = px * s0 - py * c0
    for i in range(d - 1):
        zo[2 + i] = xb[3 + i] - xb[2 + i]
    zo[d + 1] = vx * c0 + vy * s0
    zo[d + 2] = vx * s0 - vy * c0
    for i in range(d):
        zo[d + 3 + i] = xb[4 + d + i]
    # reverse of the map back: out0 = px c + py s, out1 = px s − py c (and the velocity)
    l0, l1, lv0, lv1 = lam[0], lam[1], lam[d + 1], lam[d + 2]
    pxb = l0 * c0 + l1 * s0
    pyb = l0 * s0 - l1 * c0
    cb = l0 * px - l1 * py + lv0 * vx - lv1 * vy
    sb = l0 * py + l1 * px + lv0 * vy + lv1 * vx
    for i in range(ob.shape[0]):
        ob[i] = 0.0 * lam[0]
    ob[2 + d] = lv0 * c0 + lv1 * s0
    ob[3 + d] = lv0 * s0 - lv1 * c0
    for i in range(d):
        ob[4 + d + i] = lam[d + 3 + i]
    for i in range(d - 1):  # out[2+i] = θ_{i+1} − θ_i
        ob[3 + i] += lam[2 + i]
        ob[2 + i] -= lam[2 + i]
    ob[0] = -pxb
    ob[1] = -pyb
    for i in range(d):
        th[i] = 0.0 * lam[0]
    _nose_offset_vjp(xb[2: 2 + d], P, mu, -pxb, -pyb, th, R)
    for i in range(d):
        ob[2 + i] += th[i]
    ob[2] += c0 * sb - s0 * cb
    _rk4_vjp(u, P, mu, total_mass, dt, substeps, XS, SS, ob, xab, ubar, kb, tb, oc, G)
    # reverse of the placement
    zbar[0] = pxb
    zbar[1] = -pyb
    zbar[d + 1] = xab[2 + d]
    zbar[d + 2] = -xab[3 + d]
    for i in range(d):
        zbar[d + 3 + i] = xab[4 + d + i]
        th[i] = xab[2 + i]
    _nose_offset_vjp(xa[2: 2 + d], P, mu, -xab[0], -xab[1], th, R)
    acc = 0.0 * lam[0]
    for i in range(d - 1, 0, -1):  # θ_i = Σ_{k<=i} z[1+k]
        acc += th[i]
        zbar[1 + i] = acc


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _work(like, d, substeps):
    """Work arrays of one sample's :func:`_step_vjp_one`, of ``like``'s dtype."""
    n = 4 + 2 * d
    t = like.dtype
    return (np.empty((substeps, 4, n), dtype=t), np.empty((substeps, 4, _N_SCRATCH, d), dtype=t),
            np.empty((4, n), dtype=t), np.empty(n, dtype=t), np.empty(n, dtype=t),
            np.empty(n, dtype=t), np.empty(n, dtype=t), np.empty(n, dtype=t),
            np.zeros(n, dtype=t), np.empty(n, dtype=t), np.empty((_N_ADJ, d), dtype=t),
            np.empty((2, d), dtype=t), np.empty(d, dtype=t))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _vjp_range(X, U, Lam, P, mu, total_mass, dt, substeps, internal, Zbar, Ubar, b0, b1):
    """:func:`_step_vjp_one` of the samples ``b0 <= b < b1`` (real arithmetic)."""
    T = _work(X, P.shape[1], substeps)
    zo = np.empty(X.shape[1], dtype=X.dtype)
    for b in range(b0, b1):
        _step_vjp_one(X[b], U[b], Lam[b], P, mu, total_mass, dt, substeps, internal, zo,
                      Zbar[b], Ubar[b], T)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _hvp_range(X, U, Lam, P, mu, total_mass, dt, substeps, internal, h, F, Fz, H, c0, c1):
    """Columns ``c0 <= c < c1`` of the ``B (n+m)`` complex-step copies (sample ``c // (n+m)``,
    direction ``j = c % (n+m)``) of the step and its reverse pass: ``X (B, n)``, ``U (B, m)``,
    ``Lam (B, n)`` -> row ``j`` of ``H (B, n+m, n+m) = λᵀ F_zz`` (the reverse pass), column
    ``j`` of ``Fz (B, n, n+m)`` (the forward pass: the complex-step Jacobian) and, at ``j = 0``,
    the step ``F (B, n)``."""
    n = X.shape[1]
    m = U.shape[1]
    D = n + m
    c128 = np.empty(1, dtype=np.complex128)
    T = _work(c128, P.shape[1], substeps)
    xc = np.empty(n, dtype=np.complex128)
    uc = np.empty(m, dtype=np.complex128)
    lc = np.empty(n, dtype=np.complex128)
    zo = np.empty(n, dtype=np.complex128)
    zb = np.empty(n, dtype=np.complex128)
    ub = np.empty(m, dtype=np.complex128)
    for c in range(c0, c1):
        b = c // D
        j = c - b * D
        for i in range(n):
            xc[i] = X[b, i]
            lc[i] = Lam[b, i]
        for i in range(m):
            uc[i] = U[b, i]
        if j < n:
            xc[j] = X[b, j] + 1j * h
        else:
            uc[j - n] = U[b, j - n] + 1j * h
        _step_vjp_one(xc, uc, lc, P, mu, total_mass, dt, substeps, internal, zo, zb, ub, T)
        for i in range(n):
            H[b, j, i] = zb[i].imag / h
            Fz[b, i, j] = zo[i].imag / h
        if j == 0:
            for i in range(n):
                F[b, i] = zo[i].real
        for i in range(m):
            H[b, j, n + i] = ub[i].imag / h


#: Columns (sample-directions) from which the contraction runs on several threads.
_PARALLEL_MIN_COLUMNS = 64


_WORK: dict[tuple, tuple] = {}


def _serial_work(kernel, m: int) -> tuple:
    """The blocked work arrays of one thread (``kernel_adjoint_block.hvp_work``), kept per
    shape and calling thread: allocating their ~2 MB cost as much as a 10-link call's work."""
    from rhddp.swimmer.kernel_adjoint_block import hvp_work

    d = kernel.params[np.float64].shape[1]
    key = (d, m, kernel.substeps, threading.get_ident())
    work = _WORK.get(key)
    if work is None:
        if len(_WORK) >= 16:
            _WORK.clear()
        work = _WORK[key] = hvp_work(d, m, kernel.substeps)
    return work


def step_vjp(kernel, X: np.ndarray, U: np.ndarray, Lam: np.ndarray, *, internal: bool = False
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(F_xᵀ λ (B, n), F_uᵀ λ (B, m))`` of the kernel's step for float64 ``X (B, n)``,
    ``U (B, m)``, ``Lam (B, n)`` (the reverse pass alone, real arithmetic)."""
    X, U, Lam = (np.ascontiguousarray(a, dtype=np.float64) for a in (X, U, Lam))
    Zb = np.empty_like(X)
    Ub = np.empty_like(U)
    _vjp_range(X, U, Lam, kernel.params[np.float64], kernel.mu[np.float64], kernel.total_mass,
               kernel.sub_dt, kernel.substeps, internal, Zb, Ub, 0, X.shape[0])
    return Zb, Ub


def _check_exact(kernel) -> None:
    if getattr(kernel, "equations", "exact") != "exact":
        raise ValueError(f"the compiled second-order terms are the exact equations'; this "
                         f"kernel's equations are {kernel.equations!r} (use torch)")


def step_second_order(kernel, X: np.ndarray, U: np.ndarray, Lam: np.ndarray, *,
                      internal: bool = False, blocked: bool = True
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's step ``F (B, n)``, its Jacobian ``F_z (B, n, n+m)`` (``z = [x, u]``) and
    ``λᵀ F_zz = Σ_i λ_i ∂²F_i/∂z²`` ``(B, n+m, n+m)``, symmetrized, for float64 ``X (B, n)``,
    ``U (B, m)``, ``Lam (B, n)``: ``n+m`` complex-step directions per sample through the step
    and its reverse pass (module docstring); the Jacobian is the forward pass's, free.
    ``blocked``: in SIMD blocks of samples (:mod:`rhddp.swimmer.kernel_adjoint_block`), else
    one column at a time (the per-sample reference, the same arithmetic)."""
    _check_exact(kernel)
    X, U, Lam = (np.ascontiguousarray(a, dtype=np.float64) for a in (X, U, Lam))
    B, n = X.shape
    D = n + U.shape[1]
    F = np.empty((B, n))
    Fz = np.empty((B, n, D))
    H = np.empty((B, D, D))
    cols = B * D
    args = (X, U, Lam, kernel.params[np.float64], kernel.mu[np.float64], kernel.total_mass,
            kernel.sub_dt, kernel.substeps, internal, 1e-30, F, Fz, H)
    threads = _threads() if cols >= _PARALLEL_MIN_COLUMNS else 1
    if blocked:
        from rhddp.swimmer.kernel_adjoint_block import _hvp_blocked_range

        cols = B * (D - 2)  # the first two directions follow (_hvp_blocked_range)
        n_chunks = min(threads, -(-cols // _BLOCK))
        if n_chunks <= 1:
            _hvp_blocked_range(*args, 0, cols, _serial_work(kernel, U.shape[1]))
        else:  # chunks of whole blocks, each thread with its own workspace
            m = U.shape[1]
            run_parallel(lambda a, b: _hvp_blocked_range(*args, a, b, _serial_work(kernel, m)),
                         _chunk_spans(n_chunks, cols))
    elif threads == 1:
        _hvp_range(*args, 0, cols)
    else:
        _on_chunks(_hvp_range, args, _spans(_chunks(cols, threads)))
    return F, Fz, 0.5 * (H + H.transpose(0, 2, 1))


def second_order_sweep(kernel, X: np.ndarray, U: np.ndarray, r_tilde: np.ndarray,
                       Vt_N: np.ndarray, mu: np.ndarray, *, internal: bool = False):
    """Full DDP's backward sweep with the compiled second-order terms, in one compiled loop
    (``kernel_adjoint_block._second_order_sweep``), for float64 numpy arrays: the nominal
    steps ``X (B, N, n)``, ``U (B, N, m)``, the reward's ``r_tilde (B, N, size, size)``,
    ``Vt_N (B, 1+n, 1+n)``, ``mu (B,)`` -> ``(W, Vt_all, y0, info)``
    (:class:`rhddp.ddp.backward.FusedSweep`). One thread."""
    _check_exact(kernel)
    from rhddp.swimmer.kernel_adjoint_block import _second_order_sweep

    c = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    X, U, r_tilde, Vt_N, mu = c(X), c(U), c(r_tilde), c(Vt_N), c(mu)
    B, N, n = X.shape
    m = U.shape[2]
    W = np.zeros((B, N, m, n + 1))
    Vt_all = np.zeros((B, N + 1, n + 1, n + 1))
    y0 = np.zeros((B, N, m))
    info = np.zeros(B, dtype=np.int64)
    _second_order_sweep(X, U, r_tilde, Vt_N, mu, kernel.params[np.float64],
                        kernel.mu[np.float64], kernel.total_mass, kernel.sub_dt,
                        kernel.substeps, internal, 1e-30, W, Vt_all, y0, info,
                        _serial_work(kernel, m))
    return W, Vt_all, y0, info
