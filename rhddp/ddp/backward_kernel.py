"""The backward sweep of the collocation model as one compiled (numba) loop.

The same equations as :func:`rhddp.ddp.backward.backward_sweep` with
:meth:`rhddp.ddp.qmodel.CollocationModel.q_tilde` (see those docstrings), fused: per problem
and step, the cloud values ``q_i = dr_i + 1/2 dY_i^T V' dY_i`` (one BLAS product), the fit
(the sparse gather of the minimal cloud or the dense operator), the regularized Cholesky of
``mu I - Q_uu``, the gains and the value update, without the per-operation overhead of many
small tensor operations per step (docs/performance.md). Used for CPU float tensors; the
torch sweep remains the reference (the tests compare the two) and serves every other case.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _factor(Qt, size, s1, m, mub, L, Y, Wk, y0k, Vk):
    """One step of the regularized sweep from the flattened homogeneous Qt (size^2,):
    the Cholesky ``L`` of ``mu I - Q_uu``, ``Y = L^{-1} Q_us``, ``Wk = L^{-T} Y = [k, K]``
    (m, s1), ``y0k = Y[:, 0]`` and ``Vk = Qt_ss + Y^T Y + mu W^T W`` (s1, s1); False where
    the factorization fails (L, Y scratch (m, m), (m, s1))."""
    # Cholesky of H = mu I - Q_uu (lower), Q_uu = Qt[s1:, s1:]
    for i in range(m):
        for j in range(i + 1):
            acc = -Qt[(s1 + i) * size + s1 + j]
            if i == j:
                acc += mub
            for t in range(j):
                acc -= L[i, t] * L[j, t]
            if i == j:
                if not acc > 0.0:  # also catches NaN
                    return False
                L[i, i] = np.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    # Y = L^{-1} Q_us, Q_us = Qt[s1:, :s1]
    for c in range(s1):
        for i in range(m):
            acc = Qt[(s1 + i) * size + c]
            for t in range(i):
                acc -= L[i, t] * Y[t, c]
            Y[i, c] = acc / L[i, i]
    # W = L^{-T} Y
    for c in range(s1):
        for i in range(m - 1, -1, -1):
            acc = Y[i, c]
            for t in range(i + 1, m):
                acc -= L[t, i] * Wk[t, c]
            Wk[i, c] = acc / L[i, i]
    for i in range(m):
        y0k[i] = Y[i, 0]
    # Vt = Qt_ss + Y^T Y + mu W^T W
    for i in range(s1):
        for j in range(i, s1):
            acc = Qt[i * size + j]
            for t in range(m):
                acc += Y[t, i] * Y[t, j] + mub * Wk[t, i] * Wk[t, j]
            Vk[i, j] = acc
            Vk[j, i] = acc
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sweep(dY, dr, r, rows, weights, P, use_gather, Vt_N, mu, W, Vt_all, y0, info):
    """dY (B, N, p, s1), dr (B, N, p), r (B, N); the fit: ``rows, weights (size^2, w)`` if
    ``use_gather`` else the dense ``P (p, size^2)``; Vt_N (B, s1, s1), mu (B,).

    Writes W (B, N, m, s1) = [k, K], Vt_all (B, N+1, s1, s1), y0 (B, N, m) (first column of
    ``Y = L^{-1} Q_us``) and info (B,): 0, or 1 + the step whose factorization failed.
    """
    B, N, p, s1 = dY.shape
    m = W.shape[2]
    size = s1 + m
    nnz = rows.shape[1]
    V = np.empty((s1, s1), dtype=dY.dtype)
    q = np.empty(p, dtype=dY.dtype)
    Qt = np.empty(size * size, dtype=dY.dtype)
    L = np.empty((m, m), dtype=dY.dtype)
    Y = np.empty((m, s1), dtype=dY.dtype)
    for b in range(B):
        info[b] = 0
        for i in range(s1):
            for j in range(s1):
                Vt_all[b, N, i, j] = Vt_N[b, i, j]
        mub = mu[b]
        for k in range(N - 1, -1, -1):
            for i in range(s1):
                for j in range(s1):
                    V[i, j] = Vt_all[b, k + 1, i, j]
            V0 = 0.5 * V[0, 0]
            V[0, 0] = 0.0
            Dk = dY[b, k]
            A = np.dot(Dk, V)  # (p, s1)
            for i in range(p):
                acc = 0.0
                for j in range(s1):
                    acc += A[i, j] * Dk[i, j]
                q[i] = dr[b, k, i] + 0.5 * acc
            if use_gather:
                for e in range(size * size):
                    acc = 0.0
                    for w in range(nnz):
                        acc += q[rows[e, w]] * weights[e, w]
                    Qt[e] = acc
            else:
                Qt[:] = np.dot(q, P)
            Qt[0] = 2.0 * (r[b, k] + V0)
            if not _factor(Qt, size, s1, m, mub, L, Y, W[b, k], y0[b, k], Vt_all[b, k]):
                info[b] = 1 + k
                break


def collocation_sweep(dY, dr, r, fit_gather, P, Vt_N, mu, m):
    """Run :func:`_sweep` on numpy arrays; returns (W, Vt_all, y0, info) as numpy arrays."""
    B, N, p, s1 = dY.shape
    dtype = dY.dtype
    W = np.zeros((B, N, m, s1), dtype=dtype)
    Vt_all = np.zeros((B, N + 1, s1, s1), dtype=dtype)
    y0 = np.zeros((B, N, m), dtype=dtype)
    info = np.zeros(B, dtype=np.int64)
    cast = lambda a: np.asarray(a, dtype=dtype)  # noqa: E731 - no copy when it is already
    _sweep(dY, dr, r, *_fit_inputs(fit_gather, P, dtype), cast(Vt_N), cast(mu), W, Vt_all, y0,
           info)
    return W, Vt_all, y0, info


def _fit_inputs(fit_gather, P, dtype):
    """:func:`_sweep`'s fit arguments ``(rows, weights, P, use_gather)``: the sparse gather
    ``fit_gather = (rows, weights)`` where given (and a placeholder P), else the dense P (and
    placeholder rows, weights); the floats as ``dtype`` (no copy when they are already)."""
    if fit_gather is not None:
        rows, weights = fit_gather
        return rows, np.asarray(weights, dtype=dtype), np.zeros((1, 1), dtype=dtype), True
    return (np.zeros((1, 1), dtype=np.int64), np.zeros((1, 1), dtype=dtype),
            np.asarray(P, dtype=dtype), False)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _derivative_sweep(r_tilde, F_tilde, Vt_N, mu, W, Vt_all, y0, info):
    """The derivative model's sweep: ``Qt = r_tilde + F_tilde^T V' F_tilde`` (eq. 4,
    Gauss-Newton) then :func:`_factor`. r_tilde (B, N, size, size), F_tilde (B, N, s1, size),
    Vt_N (B, s1, s1), mu (B,); writes W, Vt_all, y0, info as :func:`_sweep`."""
    B, N, s1, size = F_tilde.shape
    m = size - s1
    Qt = np.empty(size * size, dtype=r_tilde.dtype)
    L = np.empty((m, m), dtype=r_tilde.dtype)
    Y = np.empty((m, s1), dtype=r_tilde.dtype)
    for b in range(B):
        info[b] = 0
        Vt_all[b, N] = Vt_N[b]
        for k in range(N - 1, -1, -1):
            F = F_tilde[b, k]
            A = np.dot(Vt_all[b, k + 1], F)  # (s1, size)
            Q = np.dot(F.T, A)
            for i in range(size):
                for j in range(size):
                    Qt[i * size + j] = r_tilde[b, k, i, j] + Q[i, j]
            if not _factor(Qt, size, s1, m, mu[b], L, Y, W[b, k], y0[b, k], Vt_all[b, k]):
                info[b] = 1 + k
                break


def derivative_sweep(r_tilde, F_tilde, Vt_N, mu):
    """Run :func:`_derivative_sweep` on float64 numpy arrays; returns (W, Vt_all, y0, info)."""
    B, N, s1, size = F_tilde.shape
    m = size - s1
    W = np.zeros((B, N, m, s1))
    Vt_all = np.zeros((B, N + 1, s1, s1))
    y0 = np.zeros((B, N, m))
    info = np.zeros(B, dtype=np.int64)
    _derivative_sweep(np.ascontiguousarray(r_tilde), np.ascontiguousarray(F_tilde),
                      np.ascontiguousarray(Vt_N), np.ascontiguousarray(mu), W, Vt_all, y0, info)
    return W, Vt_all, y0, info


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _row_ok(info, W, Vt_all, b):
    """Row b's sweep succeeded: its factorizations and every entry of W, Vt_all finite."""
    if info[b] != 0:
        return False
    for v in W[b].ravel():
        if not np.isfinite(v):
            return False
    for v in Vt_all[b].ravel():
        if not np.isfinite(v):
            return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _grow(b, mu, delta, fallback, growth, mu_min, mu_max, limit):
    """``increase_regularization`` of :mod:`rhddp.ddp.solver` for row b; False once
    ``mu > mu_max`` (the row stops with REGULARIZATION_LIMIT)."""
    d = max(delta[b] * growth, growth)
    m = max(mu[b] * d, mu_min)
    if fallback.shape[0] > 0:
        m = max(m, fallback[b])
    mu[b], delta[b] = m, d
    if m > mu_max:
        limit[b] = True
        return False
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _regularized_collocation(dY, dr, r, rows, weights, P, use_gather, Vt_N, mu, delta, running,
                             fallback, growth, mu_min, mu_max, W, Vt_all, y0, info, limit):
    for b in range(dY.shape[0]):
        s = slice(b, b + 1)
        _sweep(dY[s], dr[s], r[s], rows, weights, P, use_gather, Vt_N[s], mu[s], W[s],
               Vt_all[s], y0[s], info[s])
        while running[b] and not _row_ok(info, W, Vt_all, b):
            if not _grow(b, mu, delta, fallback, growth, mu_min, mu_max, limit):
                break
            _sweep(dY[s], dr[s], r[s], rows, weights, P, use_gather, Vt_N[s], mu[s], W[s],
                   Vt_all[s], y0[s], info[s])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _regularized_derivative(r_tilde, F_tilde, Vt_N, mu, delta, running, fallback, growth,
                            mu_min, mu_max, W, Vt_all, y0, info, limit):
    for b in range(F_tilde.shape[0]):
        s = slice(b, b + 1)
        _derivative_sweep(r_tilde[s], F_tilde[s], Vt_N[s], mu[s], W[s], Vt_all[s], y0[s],
                          info[s])
        while running[b] and not _row_ok(info, W, Vt_all, b):
            if not _grow(b, mu, delta, fallback, growth, mu_min, mu_max, limit):
                break
            _derivative_sweep(r_tilde[s], F_tilde[s], Vt_N[s], mu[s], W[s], Vt_all[s], y0[s],
                              info[s])


def regularized_sweep(kind, data, m, Vt_N, mu, delta, running, fallback, growth, mu_min,
                      mu_max):
    """Rule 2 of :func:`rhddp.ddp.solve` in one compiled loop: each problem's sweep, repeated
    with a larger ``mu`` (the solver's ``increase_regularization``) while it fails, for the
    running problems (B,) bool. ``kind``: ``"collocation"`` with ``data = (dY, dr, r,
    fit_gather, P)`` (as :func:`collocation_sweep`) or ``"derivatives"`` with ``data =
    (r_tilde, F_tilde)``; m: action dimension; float64 numpy arrays. Returns (W, Vt_all, y0,
    info, mu, delta, limit): the sweep, the updated (B,) mu and delta, and limit (B,) bool,
    the problems pushed past ``mu_max``."""
    B, s1 = Vt_N.shape[0], Vt_N.shape[-1]
    mu, delta = np.array(mu, dtype=np.float64), np.array(delta, dtype=np.float64)
    fb = np.zeros(0) if fallback is None else np.ascontiguousarray(fallback, dtype=np.float64)
    limit, info = np.zeros(B, dtype=np.bool_), np.zeros(B, dtype=np.int64)
    running, Vt_N = np.ascontiguousarray(running, dtype=np.bool_), np.ascontiguousarray(Vt_N)
    rule = (float(growth), float(mu_min), float(mu_max))
    N = data[0].shape[1]
    W, Vt_all, y0 = np.zeros((B, N, m, s1)), np.zeros((B, N + 1, s1, s1)), np.zeros((B, N, m))
    if kind == "collocation":
        dY, dr, r, fit_gather, P = data
        _regularized_collocation(dY, dr, r, *_fit_inputs(fit_gather, P, np.float64), Vt_N, mu,
                                 delta, running, fb, *rule, W, Vt_all, y0, info, limit)
    else:
        r_tilde, F_tilde = (np.ascontiguousarray(a) for a in data)
        _regularized_derivative(r_tilde, F_tilde, Vt_N, mu, delta, running, fb, *rule, W,
                                Vt_all, y0, info, limit)
    return W, Vt_all, y0, info, mu, delta, limit
