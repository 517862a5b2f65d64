"""Compiled (numba) kernels for the swimmer: the equations of :mod:`rhddp.swimmer.dynamics`.

Why a second implementation: an eager PyTorch step of the 10-link swimmer is ~1900 small tensor
operations, so it costs milliseconds even for one swimmer, and the DDP line search and the
collocation clouds call it thousands of times. These kernels do one swimmer at a time in
compiled loops over the batch (threads over chunks of the batch), or, for batches of 10 and
more, in SIMD blocks of 128 samples (see the blocked kernels below).

The kernels are generic in the number type: called with ``complex128`` arrays they propagate a
complex perturbation, which gives *complex-step* derivatives, exact to rounding error
(``∂F/∂x_k = Im F(x + i h e_k) / h`` with ``h = 1e-30``; no subtractive cancellation), because
every operation in the dynamics is real-analytic. Complex inputs are only ever such
perturbations (the complex ``sincos`` assumes a tiny imaginary part); the Jacobians of a batch
run the B (n+m) perturbed copies through the blocked kernels.

Parameter layout ``P`` (float64, shape ``(9, d)``): rows ``length, inv_m, beta, h, half_l,
kn_l, kt_l, rot_drag, inertia`` (``SwimmerConstants.kernel_params``), plus ``mu = m / M``
passed separately (``SwimmerConstants.mass_fraction``), and the total mass ``M``.

Time step: the compiled functions take ``dt``, the length of one RK4 *substep*, and
``substeps``, how many of them make one step (docs/design.md §2); :class:`Kernel` passes
``dt / substeps`` of the swimmer's control period. With ``substeps = 1`` (the paper's setting)
a step is one RK4 step of the full ``dt``, computed exactly as before substeps existed.
Complex-step Jacobians stay exact through the composed substeps: every substep is analytic.
"""

from __future__ import annotations

import os

import numba
import numpy as np
from numba.extending import overload

from rhddp._threads import run_parallel

# The kernels run no numba parallel loops (their threads: rhddp._threads.run_parallel), but
# numba.get_num_threads() (the thread count, _threads) starts numba's threading layer: its
# OpenMP layer makes later MKL calls in the same process (torch's batched Cholesky in the DDP
# backward sweep) 10–100× slower; its own work-queue layer does not.
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

_N_SCRATCH = 23
#: Rows of the parameter layout ``P`` (module docstring); a ``P`` with more rows carries the
#: ``equations="rlpy"`` variant's ``G`` (``d`` rows) after them.
_N_PARAMS = 9


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sincos_select(x):
    """``(sin x, cos x)`` for a float: Cody–Waite reduction by π/2 and fdlibm's kernel
    polynomials, within 2 ulp of libm for |x| < 1e5, NaN in, NaN out. The quadrant is picked
    by selects, not branches, so loops over samples vectorize (SIMD); about 10× two libm calls
    there, ~2× in scalar code. The dynamics spend much of their time here."""
    k = np.floor(x * 6.36619772367581382433e-01 + 0.5)
    r = x - k * 1.57079632673412561417e00
    r = r - k * 6.07710050630396597660e-11
    r = r - k * 2.02226624871116645580e-21
    z = r * r
    s = r + r * z * (-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 + z * (
        -1.98412698298579493134e-04 + z * (2.75573137070700676789e-06 + z * (
            -2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))))
    c = 1.0 - 0.5 * z + z * z * (4.16666666666666019037e-02 + z * (
        -1.38888888888741095749e-03 + z * (2.48015872894767294178e-05 + z * (
            -2.75573143513906633035e-07 + z * (2.08757232129817482790e-09
                                               + z * -1.13596475577881948265e-11)))))
    q = k - 4.0 * np.floor(0.25 * k)
    odd = (q == 1.0) | (q == 3.0)
    ss = c if odd else s
    cc = s if odd else c
    ss = -ss if q >= 2.0 else ss
    cc = -cc if (q == 1.0) | (q == 2.0) else cc
    return ss, cc


def sincos(x):  # pragma: no cover - replaced by the overload inside compiled code
    return np.sin(x), np.cos(x)


@overload(sincos)
def _sincos_overload(x):
    if isinstance(x, numba.types.Complex):
        def impl(x):
            # sin(a+ib) = sin a cosh b + i cos a sinh b; cos(a+ib) = cos a cosh b − i sin a sinh b.
            # The kernels see complex numbers only as complex-step perturbations (|b| ~ 1e-30
            # times a derivative), where cosh b = 1 + b²/2 and sinh b = b (1 + b²/6) are exact
            # in float64; no libm call, so the blocked loops stay vectorizable.
            s, c = _sincos_select(x.real)
            b = x.imag
            b2 = b * b
            ch = 1.0 + 0.5 * b2
            sh = b * (1.0 + b2 / 6.0)
            return complex(s * ch, c * sh), complex(c * ch, -s * sh)
        return impl

    def impl(x):
        return _sincos_select(x)
    return impl
_PARALLEL_MIN_BATCH = 256
_BLOCKED_MIN_BATCH = 10


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rlpy_extra_one(x, P, S, d):
    """The ``equations="rlpy"`` variant's extra generalized force on each angle,
    ``θ̇_i (sin θ_i Σ_k G_ik cos θ_k θ̇_k − cos θ_i Σ_k G_ik sin θ_k θ̇_k)``
    (:func:`rhddp.swimmer.dynamics.rlpy_extra_force`; ``G`` in ``P``'s rows after the first
    :data:`_N_PARAMS`), into ``S[19]`` (free until the back substitution). Needs ``S[0]``,
    ``S[1]``: cos θ, sin θ."""
    for i in range(d):
        gc = 0.0 * S[0, 0]  # of x's type (complex under the complex step)
        gs = 0.0 * S[0, 0]
        for k in range(d):
            g = P[_N_PARAMS + i, k]
            wk = x[4 + d + k]
            gc += g * (S[0, k] * wk)
            gs += g * (S[1, k] * wk)
        S[19, i] = x[4 + d + i] * (S[1, i] * gc - S[0, i] * gs)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _f_one(x, u, P, mu, total_mass, out, S):
    """xdot for one swimmer: x (n,), u (m,), writes out (n,). S: scratch (_N_SCRATCH, d).

    Scratch rows (indexed directly: array views cost more than the arithmetic here):
    0 cos θ, 1 sin θ, 2-3 drag force F, 4 link torque T, 5-6 centre velocity relative to link 1,
    7-8 r_i, 9-10 F/m, 11-13 β e eᵀ, 14-16 inverses of the eliminated blocks, 17-18 eliminated
    right-hand sides, 19-20 joint forces f. ``P`` rows: see the module docstring.
    """
    d = P.shape[1]
    J = d - 1
    v0 = x[2 + d]
    v1 = x[3 + d]
    for i in range(d):
        S[1, i], S[0, i] = sincos(x[2 + i])
    rlpy = P.shape[0] > _N_PARAMS
    if rlpy:  # the variant's extra force on each angle (module docstring), into row 19
        _rlpy_extra_one(x, P, S, d)
    # centre velocities relative to link 1's centre: x_{i+1} − x_i = ½ l_i t̂_i + ½ l_{i+1} t̂_{i+1}
    S[5, 0] = 0.0
    S[6, 0] = 0.0
    meanx = 0.0
    meany = 0.0
    for i in range(1, d):
        wi = P[0, i] * x[4 + d + i]
        wp = P[0, i - 1] * x[3 + d + i]
        S[5, i] = S[5, i - 1] - 0.5 * (wp * S[1, i - 1] + wi * S[1, i])
        S[6, i] = S[6, i - 1] + 0.5 * (wp * S[0, i - 1] + wi * S[0, i])
        meanx += mu[i] * S[5, i]
        meany += mu[i] * S[6, i]
    fsumx = 0.0
    fsumy = 0.0
    for i in range(d):
        w = x[4 + d + i]
        vx = v0 + S[5, i] - meanx
        vy = v1 + S[6, i] - meany
        an = P[5, i] * (vx * S[1, i] - vy * S[0, i])
        at = P[6, i] * (vx * S[0, i] + vy * S[1, i])
        S[2, i] = -an * S[1, i] - at * S[0, i]
        S[3, i] = an * S[0, i] - at * S[1, i]
        fsumx += S[2, i]
        fsumy += S[3, i]
        tau_hi = u[i] if i < J else 0.0
        tau_lo = u[i - 1] if i > 0 else 0.0
        S[4, i] = tau_hi - tau_lo - P[7, i] * w
        if rlpy:
            S[4, i] = S[4, i] + S[19, i]
        S[11, i] = P[2, i] * S[1, i] * S[1, i]
        S[12, i] = -P[2, i] * S[1, i] * S[0, i]
        S[13, i] = P[2, i] * S[0, i] * S[0, i]
        hT = P[3, i] * S[4, i]
        lw2 = P[4, i] * w * w
        S[7, i] = -hT * S[1, i] - lw2 * S[0, i]
        S[8, i] = hT * S[0, i] - lw2 * S[1, i]
        S[9, i] = S[2, i] * P[1, i]
        S[10, i] = S[3, i] * P[1, i]
    # block Thomas on the joint forces (see swimmer._block_thomas)
    for j in range(J):
        im2 = P[1, j] + P[1, j + 1]
        dxx = im2 + S[11, j] + S[11, j + 1]
        dxy = S[12, j] + S[12, j + 1]
        dyy = im2 + S[13, j] + S[13, j + 1]
        bx = S[9, j] - S[9, j + 1] + S[7, j] + S[7, j + 1]
        by = S[10, j] - S[10, j + 1] + S[8, j] + S[8, j + 1]
        if j > 0:
            cxx = S[11, j] - P[1, j]
            cxy = S[12, j]
            cyy = S[13, j] - P[1, j]
            w11 = cxx * S[14, j - 1] + cxy * S[15, j - 1]
            w12 = cxx * S[15, j - 1] + cxy * S[16, j - 1]
            w21 = cxy * S[14, j - 1] + cyy * S[15, j - 1]
            w22 = cxy * S[15, j - 1] + cyy * S[16, j - 1]
            dxx = dxx - (w11 * cxx + w12 * cxy)
            dxy = dxy - (w11 * cxy + w12 * cyy)
            dyy = dyy - (w21 * cxy + w22 * cyy)
            bx = bx - (w11 * S[17, j - 1] + w12 * S[18, j - 1])
            by = by - (w21 * S[17, j - 1] + w22 * S[18, j - 1])
        rdet = 1.0 / (dxx * dyy - dxy * dxy)
        S[14, j] = dyy * rdet
        S[15, j] = -dxy * rdet
        S[16, j] = dxx * rdet
        S[17, j] = bx
        S[18, j] = by
    for j in range(J - 1, -1, -1):
        bx = S[17, j]
        by = S[18, j]
        if j < J - 1:
            cxx = S[11, j + 1] - P[1, j + 1]
            cxy = S[12, j + 1]
            cyy = S[13, j + 1] - P[1, j + 1]
            bx = bx - (cxx * S[19, j + 1] + cxy * S[20, j + 1])
            by = by - (cxy * S[19, j + 1] + cyy * S[20, j + 1])
        S[19, j] = S[14, j] * bx + S[15, j] * by
        S[20, j] = S[15, j] * bx + S[16, j] * by
    out[0] = v0
    out[1] = v1
    for i in range(d):
        out[2 + i] = x[4 + d + i]
        sx = (S[19, i - 1] if i > 0 else 0.0) + (S[19, i] if i < J else 0.0)
        sy = (S[20, i - 1] if i > 0 else 0.0) + (S[20, i] if i < J else 0.0)
        out[4 + d + i] = (S[4, i] - P[4, i] * (S[0, i] * sy - S[1, i] * sx)) / P[8, i]
    out[2 + d] = fsumx / total_mass
    out[3 + d] = fsumy / total_mass


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_one(x, u, P, mu, total_mass, dt, substeps, out, K, S):
    """One step for one swimmer: ``substeps`` RK4 steps of length ``dt`` each, ``u`` held;
    K: scratch (6, n) (rows 0-4 the RK4 stages, 5 the state between substeps)."""
    if substeps == 1:  # the paper's setting, without the copies
        _rk4_substep(x, u, P, mu, total_mass, dt, out, K, S)
        return
    n = x.shape[0]
    xs = K[5]
    for i in range(n):
        xs[i] = x[i]
    for k in range(substeps):
        _rk4_substep(xs, u, P, mu, total_mass, dt, out, K, S)
        if k + 1 < substeps:
            for i in range(n):
                xs[i] = out[i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_substep(x, u, P, mu, total_mass, dt, out, K, S):
    """One classical RK4 step of length ``dt`` for one swimmer; K: scratch (>= 5, n)."""
    n = x.shape[0]
    k1, k2, k3, k4, xt = K[0], K[1], K[2], K[3], K[4]
    _f_one(x, u, P, mu, total_mass, k1, S)
    for i in range(n):
        xt[i] = x[i] + 0.5 * dt * k1[i]
    _f_one(xt, u, P, mu, total_mass, k2, S)
    for i in range(n):
        xt[i] = x[i] + 0.5 * dt * k2[i]
    _f_one(xt, u, P, mu, total_mass, k3, S)
    for i in range(n):
        xt[i] = x[i] + dt * k3[i]
    _f_one(xt, u, P, mu, total_mass, k4, S)
    for i in range(n):
        out[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _nose_offset(th, P, mu, R):
    """Nose minus CoM for angles ``th (d,)``: returns (x, y). R: scratch (2, d)."""
    d = th.shape[0]
    R[0, 0] = 0.0
    R[1, 0] = 0.0
    meanx = 0.0 * th[0]
    meany = 0.0 * th[0]
    s0, c0 = sincos(th[0])
    sp, cp = s0, c0
    for i in range(1, d):
        si, ci = sincos(th[i])
        R[0, i] = R[0, i - 1] + 0.5 * (P[0, i - 1] * cp + P[0, i] * ci)
        R[1, i] = R[1, i - 1] + 0.5 * (P[0, i - 1] * sp + P[0, i] * si)
        meanx += mu[i] * R[0, i]
        meany += mu[i] * R[1, i]
        sp, cp = si, ci
    # x̄_1 − ½ l_1 t̂_1 with x̄_1 = −mean (link 1's centre is the origin of R)
    return -meanx - P[4, 0] * c0, -meany - P[4, 0] * s0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _internal_step_one(z, u, P, mu, total_mass, dt, substeps, out, K, S, W):
    """Internal-coordinate step: place ``z`` at the nose-origin pose, RK4, map back.

    W: scratch (4, n) (rows 0-1 absolute states, 2-3 position scratch).
    """
    d = P.shape[1]
    xa, xb, R = W[0], W[1], W[2:4]
    # from_internal with θ_1 = 0 and the nose at the origin: t̂_1 = (1, 0), n̂_1 = (0, −1)
    xa[2] = 0.0 * z[0]
    for i in range(1, d):
        xa[2 + i] = xa[1 + i] + z[1 + i]
    ox, oy = _nose_offset(xa[2 : 2 + d], P, mu, R)
    xa[0] = -ox
    xa[1] = -oy
    xa[2 + d] = z[d + 1]
    xa[3 + d] = -z[d + 2]
    for i in range(d):
        xa[4 + d + i] = z[d + 3 + i]
    tx = z[0]
    ty = -z[1]
    _rk4_one(xa, u, P, mu, total_mass, dt, substeps, xb, K, S)
    # to_internal
    s0, c0 = sincos(xb[2])
    ox, oy = _nose_offset(xb[2 : 2 + d], P, mu, R)
    px = tx - (xb[0] + ox)
    py = ty - (xb[1] + oy)
    out[0] = px * c0 + py * s0
    out[1] = px * s0 - py * c0
    for i in range(d - 1):
        out[2 + i] = xb[3 + i] - xb[2 + i]
    vx = xb[2 + d]
    vy = xb[3 + d]
    out[d + 1] = vx * c0 + vy * s0
    out[d + 2] = vx * s0 - vy * c0
    for i in range(d):
        out[d + 3 + i] = xb[4 + d + i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _any_step_one(x, u, P, mu, total_mass, dt, substeps, out, K, S, W, internal):
    if internal:
        _internal_step_one(x, u, P, mu, total_mass, dt, substeps, out, K, S, W)
    else:
        _rk4_one(x, u, P, mu, total_mass, dt, substeps, out, K, S)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step_serial(X, U, P, mu, total_mass, dt, substeps, out, internal):
    n = 4 + 2 * P.shape[1]
    K = np.empty((6, n), dtype=X.dtype)
    S = np.empty((_N_SCRATCH, P.shape[1]), dtype=X.dtype)
    W = np.empty((4, n), dtype=X.dtype)
    for b in range(X.shape[0]):
        _any_step_one(X[b], U[b], P, mu, total_mass, dt, substeps, out[b], K, S, W, internal)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rollout_serial(x0, U, P, mu, total_mass, dt, substeps, X, internal):
    """Open-loop rollouts ``X (B, N+1, n)`` from ``x0 (B, n)`` under ``U (B, N, m)``, one sample
    at a time: each step is :func:`_step_serial`'s, so the rollout is bitwise ``N`` calls of
    :meth:`Kernel.step` for batches below the blocked size."""
    n = 4 + 2 * P.shape[1]
    K = np.empty((6, n), dtype=X.dtype)
    S = np.empty((_N_SCRATCH, P.shape[1]), dtype=X.dtype)
    W = np.empty((4, n), dtype=X.dtype)
    for b in range(X.shape[0]):
        for i in range(X.shape[2]):
            X[b, 0, i] = x0[b, i]
        for t in range(U.shape[1]):
            _any_step_one(X[b, t], U[b, t], P, mu, total_mass, dt, substeps, X[b, t + 1], K, S,
                          W, internal)


def _chunks(batch: int, n_chunks: int) -> np.ndarray:
    return np.linspace(0, batch, n_chunks + 1).astype(np.int64)


def _spans(bounds) -> list[tuple[int, int]]:
    """``[(bounds[i], bounds[i+1])]``: the ranges of consecutive chunk bounds."""
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _on_chunks(range_fn, args: tuple, spans) -> None:
    """``range_fn(*args, a, b)`` for every chunk ``(a, b)`` of ``spans``, in parallel."""
    run_parallel(range_fn, [(*args, a, b) for a, b in spans])


def _chunk_spans(n_chunks: int, total: int) -> list[tuple[int, int]]:
    """Samples ``[a, b)`` of each of ``n_chunks`` chunks of whole blocks (``_BLOCK`` samples)
    of ``total`` samples."""
    n_blocks = -(-total // _BLOCK)
    return [((ci * n_blocks // n_chunks) * _BLOCK,
             min(total, ((ci + 1) * n_blocks // n_chunks) * _BLOCK)) for ci in range(n_chunks)]


# The ``*_range`` functions below each compute the samples ``b0 <= b < b1`` of a batch with
# their own scratch buffers; several threads run disjoint ranges of one batch at once
# (:func:`rhddp._threads.run_parallel`, :meth:`Kernel.step` and the others).
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step_range(X, U, P, mu, total_mass, dt, substeps, out, internal, b0, b1):
    """:func:`_step_serial` of the samples ``b0 <= b < b1``."""
    n = 4 + 2 * P.shape[1]
    K = np.empty((6, n), dtype=X.dtype)
    S = np.empty((_N_SCRATCH, P.shape[1]), dtype=X.dtype)
    W = np.empty((4, n), dtype=X.dtype)
    for b in range(b0, b1):
        _any_step_one(X[b], U[b], P, mu, total_mass, dt, substeps, out[b], K, S, W, internal)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _f_range(X, U, P, mu, total_mass, out, b0, b1):
    """The dynamics ``f(x, u)`` of the samples ``b0 <= b < b1``."""
    S = np.empty((_N_SCRATCH, P.shape[1]), dtype=X.dtype)
    for b in range(b0, b1):
        _f_one(X[b], U[b], P, mu, total_mass, out[b], S)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _jac_range(X, U, P, mu, total_mass, dt, substeps, h, Fxu, Xnext, internal, b0, b1):
    """Complex-step Jacobian ``[F_x F_u]`` (B, n, n+m) and the step itself (B, n) of the
    samples ``b0 <= b < b1``, one sample at a time."""
    n = X.shape[1]
    m = U.shape[1]
    d = P.shape[1]
    na = 4 + 2 * d
    K = np.empty((6, na), dtype=np.complex128)
    S = np.empty((_N_SCRATCH, d), dtype=np.complex128)
    W = np.empty((4, na), dtype=np.complex128)
    xc = np.empty(n, dtype=np.complex128)
    uc = np.empty(m, dtype=np.complex128)
    yc = np.empty(n, dtype=np.complex128)
    for b in range(b0, b1):
        for i in range(n):
            xc[i] = X[b, i]
        for i in range(m):
            uc[i] = U[b, i]
        for k in range(n + m):
            if k < n:
                xc[k] = X[b, k] + 1j * h
            else:
                uc[k - n] = U[b, k - n] + 1j * h
            _any_step_one(xc, uc, P, mu, total_mass, dt, substeps, yc, K, S, W, internal)
            for i in range(n):
                Fxu[b, i, k] = yc[i].imag / h
            if k < n:
                xc[k] = X[b, k]
            else:
                uc[k - n] = U[b, k - n]
        for i in range(n):
            Xnext[b, i] = yc[i].real


def _threads() -> int:
    """Threads for the kernels: numba's setting, capped by torch's, so that one thread count
    (``torch.set_num_threads``, the pipeline's ``runtime.threads``) governs both."""
    import torch

    return max(1, min(numba.get_num_threads(), torch.get_num_threads()))


def _over_samples(range_fn, args: tuple, total: int) -> None:
    """``range_fn(*args, 0, total)`` on one thread, or for large batches when several threads
    are allowed ``range_fn(*args, a, b)`` on chunks ``[a, b)`` of whole blocks in parallel."""
    threads = _threads() if total >= _PARALLEL_MIN_BATCH else 1
    if threads == 1:
        range_fn(*args, 0, total)
    else:
        n_chunks = max(1, min(threads, -(-total // _BLOCK)))
        _on_chunks(range_fn, args, _chunk_spans(n_chunks, total))


class Kernel:
    """Binds the compiled kernels to one swimmer's parameters (float64 and float32)."""

    def __init__(self, params: np.ndarray, mu: np.ndarray, total_mass: float, dt: float,
                 substeps: int = 1, G: np.ndarray | None = None):
        #: ``"exact"``, or ``"rlpy"`` where ``G`` (the variant's ``(d, d)`` matrix,
        #: :func:`rhddp.swimmer.dynamics.rlpy_extra_force`) is given: it rides in ``P``'s rows
        #: after the first :data:`_N_PARAMS`. The second-order (adjoint) kernels take exact
        #: swimmers only.
        self.equations = "exact" if G is None else "rlpy"
        if G is not None:
            params = np.vstack((params, np.asarray(G, dtype=np.float64)))
        self.params = {np.float64: params.astype(np.float64), np.float32: params.astype(np.float32)}
        self.mu = {np.float64: mu.astype(np.float64), np.float32: mu.astype(np.float32)}
        self.total_mass = float(total_mass)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.sub_dt = self.dt / self.substeps  # the compiled functions' ``dt``: one substep

    @classmethod
    def of(cls, constants, dt: float, substeps: int = 1, equations: str = "exact") -> Kernel:
        """The kernel of a swimmer's constants (:class:`rhddp.swimmer.constants.SwimmerConstants`:
        its ``kernel_params``, ``mass_fraction`` and ``total_mass``; its ``G`` for
        ``equations="rlpy"``), control period ``dt``."""
        if equations not in ("exact", "rlpy"):
            raise ValueError(f"equations must be 'exact' or 'rlpy', got {equations!r}")
        G = constants.G.detach().to("cpu").double().numpy() if equations == "rlpy" else None
        return cls(constants.kernel_params, constants.mass_fraction, constants.total_mass, dt,
                   substeps, G)

    def _bounds(self, batch: int) -> np.ndarray:
        threads = _threads() if batch >= _PARALLEL_MIN_BATCH else 1
        return _chunks(batch, max(1, min(threads, batch)))

    def step(self, X: np.ndarray, U: np.ndarray, internal: bool = False) -> np.ndarray:
        """Steps ``(B, n)`` for contiguous ``X (B, n)``, ``U (B, m)`` of one float dtype.

        ``internal``: ``X`` holds internal states (``n = 2d+3``), see ``_internal_step_one``.
        """
        t = X.dtype.type
        out = np.empty_like(X)
        if X.shape[0] >= _BLOCKED_MIN_BATCH:
            args = (X, U, self.params[t], self.mu[t], t(self.total_mass), t(self.sub_dt),
                    self.substeps, out, internal)
            n_blocks = -(-X.shape[0] // _BLOCK)
            threads = _threads()
            if X.shape[0] < _PARALLEL_MIN_BATCH or threads == 1:
                _blocked_range(*args, 0, n_blocks)
            else:
                nc = max(1, min(threads, n_blocks))
                _on_chunks(_blocked_range, args, [(ci * n_blocks // nc, (ci + 1) * n_blocks // nc)
                                                  for ci in range(nc)])
            return out
        args = (X, U, self.params[t], self.mu[t], t(self.total_mass), t(self.sub_dt),
                self.substeps, out, internal)
        if X.shape[0] < _PARALLEL_MIN_BATCH or _threads() == 1:
            _step_serial(*args)
        else:
            _on_chunks(_step_range, args, _spans(self._bounds(X.shape[0])))
        return out

    def rollout(self, x0: np.ndarray, U: np.ndarray, internal: bool = False) -> np.ndarray:
        """Open-loop rollouts ``(B, N+1, n)`` from ``x0 (B, n)`` under ``U (B, N, m)``
        (contiguous, one float dtype): bitwise ``N`` calls of :meth:`step`, in one compiled
        loop below the blocked batch size."""
        B, N = U.shape[:2]
        X = np.empty((B, N + 1, x0.shape[1]), dtype=x0.dtype)
        if B >= _BLOCKED_MIN_BATCH:
            X[:, 0] = x0
            for t in range(N):
                X[:, t + 1] = self.step(np.ascontiguousarray(X[:, t]),
                                        np.ascontiguousarray(U[:, t]), internal)
            return X
        t_ = x0.dtype.type
        _rollout_serial(x0, U, self.params[t_], self.mu[t_], t_(self.total_mass),
                        t_(self.sub_dt), self.substeps, X, internal)
        return X

    def policy_rollout(self, x0: np.ndarray, Xn: np.ndarray, Uff: np.ndarray, K: np.ndarray,
                       owner: np.ndarray, internal: bool = False
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Closed-loop rollouts ``(S, N+1, n)``, ``(S, N, m)`` (see
        :func:`_policy_rollout_range`) for contiguous arrays of one float dtype."""
        t = x0.dtype.type
        S, N, m = Uff.shape
        Xout = np.empty((S, N + 1, x0.shape[1]), dtype=x0.dtype)
        Uout = np.empty((S, N, m), dtype=x0.dtype)
        args = (x0, Xn, Uff, K, owner, self.params[t], self.mu[t], t(self.total_mass),
                t(self.sub_dt), self.substeps, internal, Xout, Uout)
        _over_samples(_policy_rollout_range, args, S)
        return Xout, Uout

    def cloud_residuals(self, X: np.ndarray, U: np.ndarray, offs: np.ndarray,
                        internal: bool = False, expand: tuple | None = None,
                        rotations: bool = False):
        """``[1, F(x_k + dx_i, u_k + du_i) − x_{k+1}]`` as ``(B N p, 1+n)`` (see
        :func:`_cloud_range`) for contiguous arrays of one float dtype.

        ``expand = (offs_c, source, shift)``: step only the points ``offs_c`` (contiguous, a
        subset of ``offs``) and take the others from them (:func:`_cloud_expand`;
        ``rhddp.swimmer.hooks.kernel_expansion``), exact up to rounding because the target
        entries (internal) or positions (absolute) enter the step affinely. ``rotations``: also
        return each point's ``(cos, sin)`` of that affine map, ``(B N p, 2)``."""
        t = X.dtype.type
        B, N1, n = X.shape
        G = B * (N1 - 1)
        p = offs.shape[0]
        if expand is not None:
            offs_c, source, shift = expand
            S = G * offs_c.shape[0]
            dYc = np.empty((S, 1 + n), dtype=X.dtype)
            CS = np.empty((S, 2), dtype=X.dtype)
            args = (X, U, offs_c, self.params[t], self.mu[t], t(self.total_mass),
                    t(self.sub_dt), self.substeps, internal, dYc, CS)
            _over_samples(_cloud_range, args, S)
            dY = np.empty((G * p, 1 + n), dtype=X.dtype)
            _cloud_expand(dYc, CS, source, shift, dY)
            if not rotations:
                return dY
            return dY, CS.reshape(G, -1, 2)[:, source].reshape(G * p, 2)
        S = G * p
        dY = np.empty((S, 1 + n), dtype=X.dtype)
        CS = np.empty((S if rotations else 0, 2), dtype=X.dtype)
        args = (X, U, offs, self.params[t], self.mu[t], t(self.total_mass), t(self.sub_dt),
                self.substeps, internal, dY, CS)
        _over_samples(_cloud_range, args, S)
        return (dY, CS) if rotations else dY

    def dynamics(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        t = X.dtype.type
        out = np.empty_like(X)
        args = (X, U, self.params[t], self.mu[t], t(self.total_mass), out)
        _on_chunks(_f_range, args, _spans(self._bounds(X.shape[0])))
        return out

    def step_jacobian(
        self, X: np.ndarray, U: np.ndarray, internal: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(F(X, U), [F_x F_u])`` in float64 by complex step: ``(B, n)``, ``(B, n, n+m)``."""
        X = np.ascontiguousarray(X, dtype=np.float64)
        U = np.ascontiguousarray(U, dtype=np.float64)
        B, n = X.shape
        D = n + U.shape[1]
        Fxu = np.empty((B, n, D))
        Xn = np.empty((B, n))
        args = (X, U, self.params[np.float64], self.mu[np.float64], self.total_mass, self.sub_dt,
                self.substeps, 1e-30, Fxu, Xn, internal)
        if B * D >= _BLOCK:  # blocked: the B (n+m) perturbed copies, a block at a time
            n_blocks = -(-(B * D) // _BLOCK)
            threads = _threads() if B * D >= 4 * _PARALLEL_MIN_BATCH else 1
            if threads == 1:
                _jac_blocked_range(*args, 0, B * D)
            else:
                nc = max(1, min(threads, n_blocks))
                _on_chunks(_jac_blocked_range, args, _chunk_spans(nc, B * D))
            return Xn, Fxu
        threads = _threads() if B >= 8 else 1
        _on_chunks(_jac_range, args, _spans(_chunks(B, max(1, min(threads, B)))))
        return Xn, Fxu


# ---------------------------------------------------------------------------------------
# Blocked kernels: the same equations for a block of L samples at a time, samples innermost
# (links-first layout ``(n, L)``), so that every statement is a loop over samples that LLVM
# vectorizes (SIMD) — the serial chain recursion and the trigonometry then run on several
# swimmers per instruction. Used for plain float batches of absolute and internal states; the
# per-sample kernels above remain for small batches.
#: Samples per block. 128 rather than 64: the 10-link collocation cloud (22,440 samples) ran
#: 9-13 % faster in thread time, bit-identical, and the 3-link one 10 % (docs/performance.md).
_BLOCK = 128


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rlpy_extra_block(x, P, S, L, d, i):
    """:func:`_rlpy_extra_one` for link ``i`` of a block, added to its joint torques
    ``S[4 d + i]``; ``S[19 d + i]``, ``S[20 d + i]`` (free until the back substitution) hold
    the two sums."""
    rc, rs = 19 * d + i, 20 * d + i
    for b in range(L):
        S[rc, b] = 0.0
        S[rs, b] = 0.0
    for k in range(d):
        g = P[_N_PARAMS + i, k]
        for b in range(L):
            wk = x[4 + d + k, b]
            S[rc, b] += g * (S[k, b] * wk)
            S[rs, b] += g * (S[d + k, b] * wk)
    r4 = 4 * d + i
    for b in range(L):
        S[r4, b] += x[4 + d + i, b] * (S[d + i, b] * S[rc, b] - S[i, b] * S[rs, b])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _f_block(x, u, P, mu, total_mass, out, S, L):
    """xdot for the first ``L`` columns of ``x (n, _BLOCK)``, ``u (m, _BLOCK)`` into ``out``.

    S: scratch (_N_SCRATCH d, _BLOCK): row ``r d + i`` holds entry ``(r, i)`` of ``_f_one``'s
    scratch, and rows ``21 d, 21 d + 1`` the CoM-relative velocity means (x, y), ``22 d,
    22 d + 1`` the drag force sums; rows 17 d.. and 18 d.. are reused for the net joint forces
    once the back substitution is done.

    Written for LLVM's loop vectorizer, which gives up on a loop that needs too many run-time
    alias checks (it cannot tell the rows of S, P and x apart): 2-D rows rather than a 3-D
    (r, i, b) scratch, the parameters read into scalars before each sample loop, few store
    streams per loop, and no conditional loads inside one (what this layout gained:
    docs/performance.md, ``benchmarks/bench_swimmer.py``).
    """
    d = P.shape[1]
    J = d - 1
    for i in range(d):
        for b in range(L):
            s_, c_ = sincos(x[2 + i, b])
            S[i, b] = c_
            S[d + i, b] = s_
    for b in range(L):
        S[5 * d, b] = 0.0
        S[6 * d, b] = 0.0
        S[21 * d, b] = 0.0
        S[21 * d + 1, b] = 0.0
        S[22 * d, b] = 0.0
        S[22 * d + 1, b] = 0.0
    for i in range(1, d):
        li, lp, mui = P[0, i], P[0, i - 1], mu[i]
        for b in range(L):
            wi = li * x[4 + d + i, b]
            wp = lp * x[3 + d + i, b]
            S[5 * d + i, b] = S[5 * d + i - 1, b] - 0.5 * (wp * S[d + i - 1, b] + wi * S[d + i, b])
            S[6 * d + i, b] = S[6 * d + i - 1, b] + 0.5 * (wp * S[i - 1, b] + wi * S[i, b])
            S[21 * d, b] += mui * S[5 * d + i, b]
            S[21 * d + 1, b] += mui * S[6 * d + i, b]
    for i in range(d):
        # the joint torques on link i, tau_i - tau_{i-1} (none below link 1 or above link d),
        # in a loop of their own: a conditional load in the loop below stops it vectorizing
        r4 = 4 * d + i
        if i == 0:
            for b in range(L):
                S[r4, b] = u[0, b] - 0.0
        elif i == J:
            for b in range(L):
                S[r4, b] = 0.0 - u[J - 1, b]
        else:
            for b in range(L):
                S[r4, b] = u[i, b] - u[i - 1, b]
        if P.shape[0] > _N_PARAMS:
            _rlpy_extra_block(x, P, S, L, d, i)
        inv_m, beta, h, half_l = P[1, i], P[2, i], P[3, i], P[4, i]
        kn, kt, rot = P[5, i], P[6, i], P[7, i]
        for b in range(L):  # drag forces (few store streams per loop: LLVM vectorizes it)
            c = S[i, b]
            s = S[d + i, b]
            vx = x[2 + d, b] + S[5 * d + i, b] - S[21 * d, b]
            vy = x[3 + d, b] + S[6 * d + i, b] - S[21 * d + 1, b]
            an = kn * (vx * s - vy * c)
            at = kt * (vx * c + vy * s)
            Fx = -an * s - at * c
            Fy = an * c - at * s
            S[22 * d, b] += Fx
            S[22 * d + 1, b] += Fy
            S[9 * d + i, b] = Fx * inv_m
            S[10 * d + i, b] = Fy * inv_m
        for b in range(L):  # link torques and the joint-constraint terms
            w = x[4 + d + i, b]
            c = S[i, b]
            s = S[d + i, b]
            T = S[r4, b] - rot * w
            S[r4, b] = T
            S[11 * d + i, b] = beta * s * s
            S[12 * d + i, b] = -beta * s * c
            S[13 * d + i, b] = beta * c * c
            hT = h * T
            lw2 = half_l * w * w
            S[7 * d + i, b] = -hT * s - lw2 * c
            S[8 * d + i, b] = hT * c - lw2 * s
    for j in range(J):
        inv_mj = P[1, j]  # constants hoisted: LLVM cannot tell that P is not S
        im2 = inv_mj + P[1, j + 1]
        if j == 0:
            for b in range(L):
                dxx = im2 + S[11 * d, b] + S[11 * d + 1, b]
                dxy = S[12 * d, b] + S[12 * d + 1, b]
                dyy = im2 + S[13 * d, b] + S[13 * d + 1, b]
                rdet = 1.0 / (dxx * dyy - dxy * dxy)
                S[14 * d, b] = dyy * rdet
                S[15 * d, b] = -dxy * rdet
                S[16 * d, b] = dxx * rdet
                S[17 * d, b] = S[9 * d, b] - S[9 * d + 1, b] + S[7 * d, b] + S[7 * d + 1, b]
                S[18 * d, b] = S[10 * d, b] - S[10 * d + 1, b] + S[8 * d, b] + S[8 * d + 1, b]
        else:
            for b in range(L):
                dxx = im2 + S[11 * d + j, b] + S[11 * d + j + 1, b]
                dxy = S[12 * d + j, b] + S[12 * d + j + 1, b]
                dyy = im2 + S[13 * d + j, b] + S[13 * d + j + 1, b]
                bx = S[9 * d + j, b] - S[9 * d + j + 1, b] + S[7 * d + j, b] + S[7 * d + j + 1, b]
                by = S[10 * d + j, b] - S[10 * d + j + 1, b] + S[8 * d + j, b] + S[8 * d + j + 1, b]
                cxx = S[11 * d + j, b] - inv_mj
                cxy = S[12 * d + j, b]
                cyy = S[13 * d + j, b] - inv_mj
                w11 = cxx * S[14 * d + j - 1, b] + cxy * S[15 * d + j - 1, b]
                w12 = cxx * S[15 * d + j - 1, b] + cxy * S[16 * d + j - 1, b]
                w21 = cxy * S[14 * d + j - 1, b] + cyy * S[15 * d + j - 1, b]
                w22 = cxy * S[15 * d + j - 1, b] + cyy * S[16 * d + j - 1, b]
                dxx = dxx - (w11 * cxx + w12 * cxy)
                dxy = dxy - (w11 * cxy + w12 * cyy)
                dyy = dyy - (w21 * cxy + w22 * cyy)
                rdet = 1.0 / (dxx * dyy - dxy * dxy)
                S[14 * d + j, b] = dyy * rdet
                S[15 * d + j, b] = -dxy * rdet
                S[16 * d + j, b] = dxx * rdet
                S[17 * d + j, b] = bx - (w11 * S[17 * d + j - 1, b] + w12 * S[18 * d + j - 1, b])
                S[18 * d + j, b] = by - (w21 * S[17 * d + j - 1, b] + w22 * S[18 * d + j - 1, b])
    for j in range(J - 1, -1, -1):
        if j == J - 1:
            for b in range(L):
                bx = S[17 * d + j, b]
                by = S[18 * d + j, b]
                S[19 * d + j, b] = S[14 * d + j, b] * bx + S[15 * d + j, b] * by
                S[20 * d + j, b] = S[15 * d + j, b] * bx + S[16 * d + j, b] * by
        else:
            inv_mn = P[1, j + 1]
            for b in range(L):
                cxx = S[11 * d + j + 1, b] - inv_mn
                cxy = S[12 * d + j + 1, b]
                cyy = S[13 * d + j + 1, b] - inv_mn
                bx = S[17 * d + j, b] - (cxx * S[19 * d + j + 1, b] + cxy * S[20 * d + j + 1, b])
                by = S[18 * d + j, b] - (cxy * S[19 * d + j + 1, b] + cyy * S[20 * d + j + 1, b])
                S[19 * d + j, b] = S[14 * d + j, b] * bx + S[15 * d + j, b] * by
                S[20 * d + j, b] = S[15 * d + j, b] * bx + S[16 * d + j, b] * by
    for b in range(L):
        out[0, b] = x[2 + d, b]
        out[1, b] = x[3 + d, b]
        out[2 + d, b] = S[22 * d, b] / total_mass
        out[3 + d, b] = S[22 * d + 1, b] / total_mass
    for i in range(d):
        # net joint force on link i, f_i + f_{i-1} (none below link 1 or above link d),
        # again in a loop of its own
        lo = max(i - 1, 0)
        if i == 0:
            for b in range(L):
                S[17 * d + i, b] = 0.0 + S[19 * d, b]
                S[18 * d + i, b] = 0.0 + S[20 * d, b]
        elif i == J:
            for b in range(L):
                S[17 * d + i, b] = S[19 * d + lo, b] + 0.0
                S[18 * d + i, b] = S[20 * d + lo, b] + 0.0
        else:
            for b in range(L):
                S[17 * d + i, b] = S[19 * d + lo, b] + S[19 * d + i, b]
                S[18 * d + i, b] = S[20 * d + lo, b] + S[20 * d + i, b]
        half_l, inertia = P[4, i], P[8, i]
        for b in range(L):
            out[2 + i, b] = x[4 + d + i, b]
            torque = S[4 * d + i, b] - half_l * (S[i, b] * S[18 * d + i, b]
                                                 - S[d + i, b] * S[17 * d + i, b])
            out[4 + d + i, b] = torque / inertia


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rk4_block(x, u, P, mu, total_mass, dt, substeps, out, K, S, L):
    """One step for the first ``L`` columns of ``x (n, _BLOCK)``: ``substeps`` RK4 steps of
    length ``dt``; K: (6, n, _BLOCK) (rows 0-3 the stages, 4 the stage argument, 5 the state
    between substeps). One function, not a step calling a substep: every compiled level links
    and emits its callees' code again, so each level costs compile time (docs/testing.md)."""
    n = x.shape[0]
    k1, k2, k3, k4, xt, xs = K[0], K[1], K[2], K[3], K[4], K[5]
    for k in range(substeps):
        xk = x if k == 0 else xs  # the paper's setting (one substep) reads x, without copies
        _f_block(xk, u, P, mu, total_mass, k1, S, L)
        for i in range(n):
            for b in range(L):
                xt[i, b] = xk[i, b] + 0.5 * dt * k1[i, b]
        _f_block(xt, u, P, mu, total_mass, k2, S, L)
        for i in range(n):
            for b in range(L):
                xt[i, b] = xk[i, b] + 0.5 * dt * k2[i, b]
        _f_block(xt, u, P, mu, total_mass, k3, S, L)
        for i in range(n):
            for b in range(L):
                xt[i, b] = xk[i, b] + dt * k3[i, b]
        _f_block(xt, u, P, mu, total_mass, k4, S, L)
        for i in range(n):
            for b in range(L):
                out[i, b] = xk[i, b] + (dt / 6.0) * (k1[i, b] + 2.0 * (k2[i, b] + k3[i, b])
                                                     + k4[i, b])
        if k + 1 < substeps:
            for i in range(n):
                for b in range(L):
                    xs[i, b] = out[i, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _nose_offset_block(th, P, mu, R, ox, oy, c0, L):
    """:func:`_nose_offset` for the columns of ``th (d, _BLOCK)``: writes ``ox, oy (_BLOCK,)``
    and ``c0 = [cos θ_1; sin θ_1]`` (2, _BLOCK). R: scratch (4, _BLOCK)."""
    d = th.shape[0]
    rx, ry, cp, sp = R[0], R[1], R[2], R[3]
    for b in range(L):
        s, c = sincos(th[0, b])
        c0[0, b] = c
        c0[1, b] = s
        cp[b] = c
        sp[b] = s
        rx[b] = 0.0
        ry[b] = 0.0
        ox[b] = 0.0
        oy[b] = 0.0
    for i in range(1, d):
        a0 = 0.5 * P[0, i - 1]
        a1 = 0.5 * P[0, i]
        w = mu[i]
        for b in range(L):
            si, ci = sincos(th[i, b])
            rx[b] += a0 * cp[b] + a1 * ci
            ry[b] += a0 * sp[b] + a1 * si
            ox[b] += w * rx[b]
            oy[b] += w * ry[b]
            cp[b] = ci
            sp[b] = si
    h = P[4, 0]
    for b in range(L):
        ox[b] = -ox[b] - h * c0[0, b]
        oy[b] = -oy[b] - h * c0[1, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _internal_block(zb, ub, P, mu, total_mass, dt, substeps, zo, xa, xo, K, S, R, c0, ox, oy, L):
    """:func:`_internal_step_one` for the first ``L`` columns of ``zb (nz, _BLOCK)`` into
    ``zo``: place each state at the nose-origin pose, blocked RK4, map back. xa, xo: scratch
    (n, _BLOCK) absolute states; R (4, _BLOCK), c0 (2, _BLOCK), ox, oy (_BLOCK,)."""
    d = P.shape[1]
    # from_internal with θ_1 = 0 and the nose at the origin
    for b in range(L):
        xa[2, b] = 0.0
    for i in range(1, d):
        for b in range(L):
            xa[2 + i, b] = xa[1 + i, b] + zb[1 + i, b]
    _nose_offset_block(xa[2 : 2 + d], P, mu, R, ox, oy, c0, L)
    for b in range(L):
        xa[0, b] = -ox[b]
        xa[1, b] = -oy[b]
        xa[2 + d, b] = zb[d + 1, b]
        xa[3 + d, b] = -zb[d + 2, b]
    for i in range(d):
        for b in range(L):
            xa[4 + d + i, b] = zb[d + 3 + i, b]
    _rk4_block(xa, ub, P, mu, total_mass, dt, substeps, xo, K, S, L)
    # to_internal, relative to the target (z_0, −z_1) of the nose-origin frame
    _nose_offset_block(xo[2 : 2 + d], P, mu, R, ox, oy, c0, L)
    for b in range(L):
        c, s = c0[0, b], c0[1, b]
        px = zb[0, b] - (xo[0, b] + ox[b])
        py = -zb[1, b] - (xo[1, b] + oy[b])
        zo[0, b] = px * c + py * s
        zo[1, b] = px * s - py * c
        vx, vy = xo[2 + d, b], xo[3 + d, b]
        zo[d + 1, b] = vx * c + vy * s
        zo[d + 2, b] = vx * s - vy * c
    for i in range(d - 1):
        for b in range(L):
            zo[2 + i, b] = xo[3 + i, b] - xo[2 + i, b]
    for i in range(d):
        for b in range(L):
            zo[d + 3 + i, b] = xo[4 + d + i, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _block_work(like, d):
    """Scratch of one blocked step for ``d`` links, of ``like``'s dtype: absolute states
    ``xa, xo (n, _BLOCK)``, RK4 stages ``K``, dynamics scratch ``S``, and the placement
    scratch ``R, c0, ox, oy`` of the internal-coordinate step."""
    na = 4 + 2 * d
    t = like.dtype
    return (np.empty((na, _BLOCK), dtype=t), np.empty((na, _BLOCK), dtype=t),
            np.empty((6, na, _BLOCK), dtype=t), np.empty((_N_SCRATCH * d, _BLOCK), dtype=t),
            np.empty((4, _BLOCK), dtype=t), np.empty((2, _BLOCK), dtype=t),
            np.empty(_BLOCK, dtype=t), np.empty(_BLOCK, dtype=t))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _block_buffers(like, n, m, d):
    """One block's columns ``xb (n, _BLOCK)``, ``ub (m, _BLOCK)`` (zeroed: padding columns
    start as finite numbers), its output ``ob`` and the step's scratch, of ``like``'s dtype."""
    t = like.dtype
    return (np.zeros((n, _BLOCK), dtype=t), np.zeros((m, _BLOCK), dtype=t),
            np.empty((n, _BLOCK), dtype=t), _block_work(like, d))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _step_block(xb, ub, P, mu, total_mass, dt, substeps, ob, work, internal, L):
    """One step of the first ``L`` columns of ``xb`` into ``ob``: RK4 (:func:`_rk4_block`)
    or, ``internal``, the internal-coordinate step (:func:`_internal_block`). Inlined into its
    callers (numba IR), which then link the two steps themselves: a compiled level of its own
    would emit their code once more (:func:`_rk4_block`)."""
    xa, xo, K, S, R, c0, ox, oy = work
    if internal:
        _internal_block(xb, ub, P, mu, total_mass, dt, substeps, ob, xa, xo, K, S, R, c0, ox, oy, L)
    else:
        _rk4_block(xb, ub, P, mu, total_mass, dt, substeps, ob, K, S, L)


@numba.njit(cache=True, nogil=True, inline="always")
def _padded(L):
    """Columns to compute for ``L`` samples: ``L`` rounded up to a multiple of 16, at most
    ``_BLOCK``. LLVM vectorizes the sample loops 4 wide and interleaved 4 times, so a loop of
    fewer than 16 iterations runs as scalar code: computing the padding columns (zeros or an
    earlier block's samples, whose results are discarded) is cheaper."""
    return min(_BLOCK, (L + 15) // 16 * 16)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _blocked_range(X, U, P, mu, total_mass, dt, substeps, out, internal, blk0, blk1):
    """Steps (:func:`_step_block`) of the sample blocks ``blk0 <= k < blk1`` of ``X (B, n)``,
    ``U (B, m)``."""
    B, n = X.shape
    m = U.shape[1]
    xb, ub, ob, work = _block_buffers(X, n, m, P.shape[1])
    for blk in range(blk0, blk1):
        b0 = blk * _BLOCK
        L = min(_BLOCK, B - b0)
        for b in range(L):
            for i in range(n):
                xb[i, b] = X[b0 + b, i]
            for i in range(m):
                ub[i, b] = U[b0 + b, i]
        _step_block(xb, ub, P, mu, total_mass, dt, substeps, ob, work, internal, _padded(L))
        for b in range(L):
            for i in range(n):
                out[b0 + b, i] = ob[i, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _jac_blocked_range(X, U, P, mu, total_mass, dt, substeps, h, Fxu, Xnext, internal, c0_, c1_):
    """Complex-step Jacobians in SIMD blocks: the columns ``c0_ <= c < c1_`` of the B (n+m)
    perturbed copies (sample ``c // (n+m)``, direction ``c % (n+m)``), ``_BLOCK`` per block, through
    the blocked kernels in complex128. Writes ``Fxu (B, n, n+m)`` and ``Xnext (B, n)``."""
    n = X.shape[1]
    m = U.shape[1]
    D = n + m
    xb, ub, ob, work = _block_buffers(np.empty(1, dtype=np.complex128), n, m, P.shape[1])
    for g0 in range(c0_, c1_, _BLOCK):
        L = min(_BLOCK, c1_ - g0)
        for j in range(L):
            b = (g0 + j) // D
            k = (g0 + j) % D
            for i in range(n):
                xb[i, j] = X[b, i]
            for i in range(m):
                ub[i, j] = U[b, i]
            if k < n:
                xb[k, j] = X[b, k] + 1j * h
            else:
                ub[k - n, j] = U[b, k - n] + 1j * h
        _step_block(xb, ub, P, mu, total_mass, dt, substeps, ob, work, internal, _padded(L))
        for j in range(L):
            b = (g0 + j) // D
            k = (g0 + j) % D
            for i in range(n):
                Fxu[b, i, k] = ob[i, j].imag / h
            if k == 0:
                for i in range(n):
                    Xnext[b, i] = ob[i, j].real


# ---------------------------------------------------------------------------------------
# Closed-loop rollouts (the DDP line search) in compiled code: every sample of a block follows
# its own policy u_t = u_ff[s, t] + K[b, t] (x_t - X[b, t]) (b = owner[s], the problem whose
# nominal X and gains K it uses), one blocked step per time step.
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _policy_rollout_range(x0, Xn, Uff, K, owner, P, mu, total_mass, dt, substeps, internal,
                          Xout, Uout, s0, s1):
    """Rollouts of the samples ``s0 <= s < s1``: ``x0 (S, n)``, nominal ``Xn (B, N+1, n)``,
    ``Uff (S, N, m)``, gains ``K (B, N, m, n)``, ``owner (S,)`` -> ``Xout (S, N+1, n)``,
    ``Uout (S, N, m)``."""
    N, m = Uff.shape[1], Uff.shape[2]
    n = x0.shape[1]
    xb, ub, ob, work = _block_buffers(x0, n, m, P.shape[1])
    dx = np.empty(n, dtype=x0.dtype)
    for g0 in range(s0, s1, _BLOCK):
        L = min(_BLOCK, s1 - g0)
        for j in range(L):
            for i in range(n):
                xb[i, j] = x0[g0 + j, i]
                Xout[g0 + j, 0, i] = x0[g0 + j, i]
        for t in range(N):
            for j in range(L):
                s = g0 + j
                b = owner[s]
                for i in range(n):
                    dx[i] = xb[i, j] - Xn[b, t, i]
                for i in range(m):
                    acc = 0.0
                    for c in range(n):
                        acc += K[b, t, i, c] * dx[c]
                    ub[i, j] = Uff[s, t, i] + acc
                    Uout[s, t, i] = ub[i, j]
            _step_block(xb, ub, P, mu, total_mass, dt, substeps, ob, work, internal, _padded(L))
            for j in range(L):
                for i in range(n):
                    xb[i, j] = ob[i, j]
                    Xout[g0 + j, t + 1, i] = ob[i, j]


# ---------------------------------------------------------------------------------------
# Collocation clouds: the samples (x_k + dx_i, u_k + du_i) of every time step, stepped in
# blocks, written straight into the homogeneous residuals [1, F - x_{k+1}] the Q-model fits.
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cloud_range(X, U, offs, P, mu, total_mass, dt, substeps, internal, dY, CS, s0, s1):
    """Cloud samples ``s0 <= s < s1`` of ``X (B, N+1, n)``, ``U (B, N, m)``, offsets
    ``offs (p, n+m)``: sample ``s`` is point ``s % p`` of step ``s // p`` (problem-major).
    Writes ``dY (B N p, 1+n)`` and, when ``CS`` has rows, ``CS[s] = (cos, sin)`` of the
    rotation that maps a change of the sample's target entries ``z[:2]`` to the change of its
    next state's (:func:`_cloud_expand`): the nose link's new angle for internal states, the
    identity ``(1, 0)`` for absolute ones (their positions translate)."""
    N, n = X.shape[1] - 1, X.shape[2]
    m = U.shape[2]
    p = offs.shape[0]
    xb, ub, ob, work = _block_buffers(X, n, m, P.shape[1])
    for g0 in range(s0, s1, _BLOCK):
        L = min(_BLOCK, s1 - g0)
        for j in range(L):
            s = g0 + j
            bk = s // p
            i = s - bk * p
            b = bk // N
            k = bk - b * N
            for c in range(n):
                xb[c, j] = X[b, k, c] + offs[i, c]
            for c in range(m):
                ub[c, j] = U[b, k, c] + offs[i, n + c]
        _step_block(xb, ub, P, mu, total_mass, dt, substeps, ob, work, internal, _padded(L))
        for j in range(L):
            s = g0 + j
            bk = s // p
            b = bk // N
            k = bk - b * N
            dY[s, 0] = 1.0
            for c in range(n):
                dY[s, 1 + c] = ob[c, j] - X[b, k + 1, c]
        if CS.shape[0] > 0:
            c0 = work[5]
            for j in range(L):
                CS[g0 + j, 0] = c0[0, j] if internal else 1.0
                CS[g0 + j, 1] = c0[1, j] if internal else 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cloud_expand(dYc, CS, source, shift, dY):
    """The full cloud from its computed points (docs/design.md §4, "Target-affine samples").

    ``dYc (G pc, 1+n)``, ``CS (G pc, 2)``: the computed points of ``G`` steps (pc each);
    ``source (p,)``: the computed point each point of the cloud is taken from, ``shift (p, 2)``:
    its target entries minus that point's (zero for the computed points themselves). The next
    state's target entries are affine in the state's, ``z'[:2] = R(z'_rest) z[:2] + c``, with
    ``R = [[c, −s], [s, c]]`` from ``CS``; every other entry does not depend on them. Writes
    ``dY (G p, 1+n)``."""
    p = source.shape[0]
    G = dY.shape[0] // p
    pc = CS.shape[0] // G if G > 0 else 0
    width = dY.shape[1]
    for g in range(G):
        for i in range(p):
            r = g * pc + source[i]
            o = g * p + i
            for c in range(width):
                dY[o, c] = dYc[r, c]
            d0 = shift[i, 0]
            d1 = shift[i, 1]
            if d0 != 0.0 or d1 != 0.0:
                cs, sn = CS[r, 0], CS[r, 1]
                dY[o, 1] += cs * d0 - sn * d1
                dY[o, 2] += sn * d0 + cs * d1
