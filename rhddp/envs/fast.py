"""The environments' step without per-call torch overhead: compiled (numba) loops over the ``B``
swimmers for everything :meth:`rhddp.envs.core.EnvTask.transition` does around the RK4 step.

Why: a one-swimmer step of the torch code is ~60 small tensor operations, each costing more
than the compiled RK4 step itself. These functions compute the same quantities with the same
floating-point operations in the same order as the torch expressions they replace (named at
each function), so the results are bit for bit those of one torch row (``B = 1``, the single
environment; tests/test_env_fast_path.py keeps the torch code as the oracle). For ``B > 1`` torch
vectorizes some reductions across rows (FMA), so its rows can differ from its own ``B = 1``
result in the last bit; here every row is computed as a one-swimmer batch.

Shapes as in :mod:`rhddp.envs.core`: ``x (B, n)``, ``z (B, nz)``, ``u (B, m)``, ``target (B, 2)``;
``G (3, d)``: the swimmer's ``link_length``, ``link_mass`` and ``inertia`` rows; ``nose_row (d,)``
and ``Bt (d, d)``: its constants' ``nose_row`` and ``Bt`` (:mod:`rhddp.swimmer.constants`).

The sines, cosines and the reward's square root are the exceptions: torch's (MKL VML)
functions and libm's differ in the last bit for a fraction of a percent of arguments, so
:class:`Workspace` still calls torch for them, writing in place into buffers the compiled loops
read: three operations per step for all swimmers. Torch's sums round in an order that depends
on their length and on its CPU (vector width); the compiled loops follow torch's order for a
row, checked against torch once per swimmer (:func:`one_row_dot_matches`,
:func:`one_row_sum_matches`), so that each row of a batch is bit for bit the single
environment's; where the check fails, torch's operations are kept. (The nose is an elementwise
product and a row sum, not a BLAS ``(B, d) @ (d,)`` product, whose last bits change with ``B``:
docs/design.md §5 "Task seeds".)

The divergence rules are not here: :func:`prepare` and :func:`finish` call the compiled checks of
:mod:`rhddp.swimmer.divergence`, the ones every other caller uses.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch
from numba.core import types
from numba.extending import intrinsic

from rhddp.swimmer.divergence import NON_FINITE, state_codes, torque_code

#: ``TaskConfig.angles`` as the compiled code's integer: wrapped, raw, sincos.
ANGLE_CODES = {"wrapped": 0, "raw": 1, "sincos": 2}

_TWO_PI = 2 * math.pi
_PI = _TWO_PI / 2  # as wrapped_difference's ``half = p / 2``
_INV_TWO_PI = 1 / _TWO_PI


@numba.njit(cache=True, nogil=True, error_model="numpy")
def prepare(u, z, lim, max_torque, U, reason, q, own_sum):
    """Steps 1-3 of the step rules (:mod:`rhddp.envs.core`) but for torch's parts: clip the
    finite torques ``u`` into ``U`` (a row with a non-finite torque gets ``lim`` on every
    joint), the torque codes (:func:`rhddp.swimmer.divergence.torque_code`) into ``reason``,
    and ``q (3, B)``: ``|p|²``, ``|p|² + 1`` of eq. (8) at ``z`` and, with ``own_sum``,
    ``(U U).sum(-1)`` (:func:`_sum_squares`; else row 2 is left to
    :meth:`Workspace.reward_terms`)."""
    B, m = u.shape
    for b in range(B):
        for j in range(m):
            v = u[b, j]
            U[b, j] = min(max(v, -lim), lim) if math.isfinite(v) else v
        reason[b] = torque_code(U[b], max_torque)
        if reason[b] == NON_FINITE:
            for j in range(m):
                U[b, j] = lim
        p2 = z[b, 0] * z[b, 0] + z[b, 1] * z[b, 1]  # (p * p).sum(-1) of two entries
        q[0, b] = p2
        q[1, b] = p2 + 1.0
        if own_sum:
            q[2, b] = _sum_squares(U, b, m)


@numba.njit(cache=True, nogil=True, inline="always")
def _sum_squares(U, b, m):
    """``(U[b] * U[b]).sum()`` in the order of torch's sum over a contiguous row of
    ``m < 16`` (its ``vectorized_inner_sum`` with four-lane vectors, checked by
    :func:`one_row_sum_matches`): :func:`_dot_row` of the row with itself."""
    return _dot_row(U[b], U[b], m)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def angles(x, ang):
    """``ang (B, d)``: ``θ_1 … θ_d`` of ``x``; with ``2d−1`` columns (the sincos observation),
    then ``θ_{j+1} − θ_j``."""
    d = (x.shape[1] - 4) // 2
    relative = ang.shape[1] > d
    for b in range(x.shape[0]):
        for i in range(d):
            ang[b, i] = x[b, 2 + i]
        if relative:
            for j in range(d - 1):
                ang[b, d + j] = x[b, 3 + j] - x[b, 2 + j]


@numba.njit(cache=True, nogil=True, inline="always")
def _dot_row(c, a, d):
    """``(c[:d] * a).sum()`` in the order of torch's elementwise product and sum over a
    contiguous row of ``d < 16`` (its ``vectorized_inner_sum`` with four-lane vectors;
    ``SwimmerGeometry.nose`` and, with ``a = c``, :func:`_sum_squares`; checked by
    :func:`one_row_dot_matches`): the products rounded, lane ``j`` summing products
    ``j, j + 4, …`` of the whole four-lane vectors, the tail summed first, then lanes 0-3."""
    nvec = d // 4
    p0 = p1 = p2 = p3 = 0.0
    for i in range(nvec):
        k = 4 * i
        p0 += c[k] * a[k]
        p1 += c[k + 1] * a[k + 1]
        p2 += c[k + 2] * a[k + 2]
        p3 += c[k + 3] * a[k + 3]
    f = 0.0
    for k in range(4 * nvec, d):
        f += c[k] * a[k]
    if nvec > 0:  # row_sum's partial sums 1-3 (empty) added to partial 0
        p0, p1, p2, p3 = p0 + 0.0, p1 + 0.0, p2 + 0.0, p3 + 0.0
        p0, p1, p2, p3 = p0 + 0.0, p1 + 0.0, p2 + 0.0, p3 + 0.0
        p0, p1, p2, p3 = p0 + 0.0, p1 + 0.0, p2 + 0.0, p3 + 0.0
    return (((f + p0) + p1) + p2) + p3


@numba.njit(cache=True, nogil=True, error_model="numpy")
def nose_rows(c, s, a, nose):
    """``nose (2, B)``: ``cos θ · a`` and ``sin θ · a`` of each row (:func:`_dot_row`), ``θ``
    the first ``d = len(a)`` columns of ``c``, ``s (B, ≥ d)``."""
    d = a.shape[0]
    for b in range(c.shape[0]):
        nose[0, b] = _dot_row(c[b], a, d)
        nose[1, b] = _dot_row(s[b], a, d)


_DOT_CHECKED: dict[tuple, bool] = {}


def one_row_dot_matches(a: torch.Tensor, probes: int = 64) -> bool:
    """Whether :func:`_dot_row` equals torch's ``(c * a).sum(-1)`` of one row ``(1, d)``
    (``SwimmerGeometry.nose``) bit for bit on ``probes`` rows of cosines of random angles
    (seeded), once per ``a``: torch's summation order is its kernel's (vector width by CPU, a
    cascade for long rows); where it differs, :class:`Workspace` keeps torch's operations
    (whose rows are the one-row results too: the product is elementwise, the sum row by
    row)."""
    key = (a.data_ptr(), a.numpy().tobytes())
    if key not in _DOT_CHECKED:
        d = a.shape[0]
        ok = d < 16
        if ok:
            th = torch.from_numpy(np.random.default_rng(0).uniform(-4.0, 4.0, (probes, 1, d)))
            c = torch.cos(th)
            ref = torch.stack([(row * a).sum(-1)[0] for row in c]).numpy()
            mine = np.array([_dot_row(row[0].numpy(), a.numpy(), d) for row in c])
            ok = bool(np.array_equal(ref, mine))
        _DOT_CHECKED[key] = ok
    return _DOT_CHECKED[key]


_SUM_CHECKED: dict[int, bool] = {}


def one_row_sum_matches(m: int, probes: int = 64) -> bool:
    """Whether :func:`_sum_squares` equals torch's ``(u * u).sum(-1)`` of one row ``(1, m)``
    bit for bit on ``probes`` random rows (seeded), once per ``m``: torch's summation order
    is its kernel's (vector width by CPU, a cascade for long rows); where it differs,
    :class:`Workspace` keeps torch's sum."""
    if m not in _SUM_CHECKED:
        ok = m < 16
        if ok:
            u = torch.from_numpy(np.random.default_rng(0).uniform(-10.0, 10.0, (probes, 1, m)))
            ref = torch.stack([(row * row).sum(-1)[0] for row in u]).numpy()
            mine = np.array([_sum_squares(row.numpy(), 0, m) for row in u])
            ok = bool(np.array_equal(ref, mine))
        _SUM_CHECKED[m] = ok
    return _SUM_CHECKED[m]


class Workspace:
    """Buffers for ``B`` swimmers that numpy (the compiled loops) and torch (the operations
    kept in torch, module docstring) share, so that torch writes its results in place.

    ``ang (B, d)`` or, with ``relative``, ``(B, 2d−1)`` (:func:`angles`: only the sincos
    observation needs the relative angles' cosines and sines; the torch trigonometry is the
    step's largest cost after the RK4 step); ``c``, ``s``: their cosines and sines; ``nose (2, B)``:
    the nose's offset from the centre of mass (:meth:`trig`); ``U (B, m)`` clipped torques,
    ``sq (B, m)`` their squares, ``q (3, B)``: ``|p|²``, ``sqrt(|p|² + 1)``, ``|u|²``
    (:func:`prepare`, :meth:`reward_terms`).
    """

    def __init__(self, B: int, d: int, nose_row: torch.Tensor, relative: bool = True) -> None:
        m = d - 1
        self.B = B
        self.ang, self.c, self.s = (np.empty((B, 2 * d - 1 if relative else d)) for _ in range(3))
        self.nose, self.q = np.empty((2, B)), np.empty((3, B))
        self.U, self.sq = np.empty((B, m)), np.empty((B, m))
        t = torch.from_numpy
        self._ang, self._c, self._s = t(self.ang), t(self.c), t(self.s)
        self._c_abs, self._s_abs = self._c[:, :d], self._s[:, :d]
        nose = t(self.nose)
        self._nose_c, self._nose_s = nose[0], nose[1]
        q = t(self.q)
        self._root, self._cost = q[1], q[2]
        self._U, self._sq = t(self.U), t(self.sq)
        self._a = nose_row
        self._a_np = nose_row.numpy()
        self._own_dot = one_row_dot_matches(nose_row)
        self._prod = None if self._own_dot else torch.empty(B, d, dtype=nose_row.dtype)
        self.own_sum = one_row_sum_matches(m)

    def trig(self) -> None:
        """``c``, ``s`` of ``ang`` and ``nose = (cos θ · a, sin θ · a)`` with ``a`` the swimmer's
        ``constants.nose_row`` (``SwimmerGeometry.nose``), torch's functions (module
        docstring); the two products and sums row by row in torch's order (:func:`nose_rows`)
        where :func:`one_row_dot_matches`, else torch's elementwise product and row sum."""
        torch.cos(self._ang, out=self._c)
        torch.sin(self._ang, out=self._s)
        if self._own_dot:
            nose_rows(self.c, self.s, self._a_np, self.nose)
        else:
            torch.mul(self._c_abs, self._a, out=self._prod)
            torch.sum(self._prod, -1, out=self._nose_c)
            torch.mul(self._s_abs, self._a, out=self._prod)
            torch.sum(self._prod, -1, out=self._nose_s)

    def reward_terms(self) -> None:
        """After :func:`prepare`: ``q[1] = sqrt(|p|² + 1)`` and, unless :func:`prepare` did it
        (``own_sum``), ``q[2] = (U U).sum(-1)`` (``target_reward`` and ``action_cost``),
        torch's functions."""
        torch.sqrt(self._root, out=self._root)
        if not self.own_sum:
            torch.mul(self._U, self._U, out=self._sq)
            torch.sum(self._sq, -1, out=self._cost)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def finish(x_next, energy, angvel, max_angular_velocity, max_energy, reason, q, cx, cu, reward,
           terminated):
    """Step 4's checks of the next state (:func:`rhddp.swimmer.divergence.state_codes`),
    ``terminated = reason != 0`` and step 3's reward of :meth:`Workspace.reward_terms`, as
    ``target_reward − action_cost``. Returns the number of terminated rows."""
    state_codes(x_next, energy, angvel, max_angular_velocity, max_energy, reason)
    ended = 0
    for b in range(reward.shape[0]):
        reward[b] = -cx * q[0, b] / q[1, b] - cu * q[2, b]
        terminated[b] = reason[b] != 0
        ended += terminated[b]
    return ended


@numba.njit(cache=True, nogil=True, error_model="numpy")
def describe(x, target, c, s, nose, G, Bt, total_mass, mode, z, obs, measures):
    """The internal state ``z`` (``to_internal``), the observation ``obs (B, obs_dim)``
    (``EnvTask.observation``, ``mode`` of :data:`ANGLE_CODES`; wrapped as
    ``wrapped_difference(θ̂, 0, 2π)``) and ``measures (B, 3)``: the nose-to-target distance,
    the CoM speed and the kinetic energy (``SwimmerGeometry.kinetic_energy``), from
    :meth:`Workspace.trig` of :func:`angles`. (Plain indices, no row views: a view per row
    costs more than the row's arithmetic.)"""
    B, n = x.shape
    d = (n - 4) // 2
    nz = 2 * d + 3
    for b in range(B):
        p0 = target[b, 0] - (x[b, 0] + nose[0, b])
        p1 = target[b, 1] - (x[b, 1] + nose[1, b])
        c1, s1 = c[b, 0], s[b, 0]  # t̂_1 = (c1, s1), n̂_1 = (s1, −c1)
        v0, v1 = x[b, 2 + d], x[b, 3 + d]
        z[b, 0] = p0 * c1 + p1 * s1
        z[b, 1] = p0 * s1 + p1 * -c1
        for j in range(d - 1):
            z[b, 2 + j] = x[b, 3 + j] - x[b, 2 + j]
        z[b, d + 1] = v0 * c1 + v1 * s1
        z[b, d + 2] = v0 * s1 + v1 * -c1
        for i in range(d):
            z[b, d + 3 + i] = x[b, 4 + d + i]
        if mode == 2:  # sincos: [p, cos θ̂, sin θ̂, v, θ̇]
            obs[b, 0], obs[b, 1] = z[b, 0], z[b, 1]
            for j in range(d - 1):
                obs[b, 2 + j] = c[b, d + j]
                obs[b, d + 1 + j] = s[b, d + j]
            for i in range(d + 1, nz):
                obs[b, d - 1 + i] = z[b, i]
        else:
            for i in range(nz):
                obs[b, i] = z[b, i]
        measures[b, 0] = _norm2(z[b, 0], z[b, 1])
        measures[b, 1] = _norm2(z[b, d + 1], z[b, d + 2])
    if mode == 0:
        _wrap_columns(obs, 2, d + 1, np.empty(B * (d - 1)))
    _kinetic_energies(x, c, s, G, Bt, total_mass, measures[:, 2])


@intrinsic
def _fma(typingctx, a, b, c):
    """``a b + c`` rounded once (LLVM's ``fma``)."""
    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return types.float64(types.float64, types.float64, types.float64), codegen


@numba.njit(cache=True, nogil=True, inline="always")
def _norm2(a, b):
    """``torch.linalg.vector_norm`` of ``(a, b)``: its CPU kernel accumulates with one fused
    multiply-add."""
    return math.sqrt(_fma(b, b, a * a))


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap(v):
    """``wrapped_difference(v, 0, 2π)``: ``half − remainder(half − v, p)``, folded into
    ``(−half, half]``, with libm's ``fmod`` (any ``v``; :func:`_wrap_columns` runs it for
    non-finite and huge ``v`` only)."""
    a = _PI - (v - 0.0)
    mod = np.fmod(a, _TWO_PI)
    if mod != 0.0 and mod < 0.0:  # torch.remainder takes the divisor's sign (p > 0)
        mod += _TWO_PI
    w = _PI - mod
    if w <= -_PI:
        w += _TWO_PI
    return w


#: ``|v| < WRAP_FAST`` takes :func:`_wrap_fast`: its quotient by ``2π`` is well below ``2⁵²``.
WRAP_FAST = 1e15


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap_fast(v):
    """:func:`_wrap` of a finite ``|v| < WRAP_FAST``, bit for bit, with no call and no branch
    (so that the loop over all swimmers' angles vectorizes; libm's ``fmod`` was the wrap's
    cost). ``fmod(a, 2π)`` is exact, so with the right integer ``q``, ``|a| − q 2π`` is
    representable and one fused multiply-add gives it exactly; ``q = ⌊|a| · (1/2π)⌋`` is off
    by at most one, which the remainder's sign or size shows (``q = 0`` gives ``|a|``)."""
    a = _PI - (v - 0.0)
    aa = abs(a)
    q = np.floor(aa * _INV_TWO_PI)
    r = _fma(-q, _TWO_PI, aa)
    q = q - 1.0 if r < 0.0 else (q + 1.0 if r >= _TWO_PI else q)
    mod = math.copysign(_fma(-q, _TWO_PI, aa), a)  # fmod(a, 2π), a's sign
    mod = mod + _TWO_PI if mod < 0.0 else mod  # torch.remainder takes the divisor's sign
    w = _PI - mod
    return w + _TWO_PI if w <= -_PI else w


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _wrap_columns(obs, j0, j1, flat):
    """``obs[:, j0:j1] = _wrap(obs[:, j0:j1])`` through the flat buffer ``flat (B (j1 − j0),)``:
    one loop over all entries, which vectorizes, then :func:`_wrap` for any outside
    :func:`_wrap_fast`'s range."""
    B, k = obs.shape[0], j1 - j0
    for b in range(B):
        for j in range(k):
            flat[b * k + j] = obs[b, j0 + j]
    usual = True
    for i in range(B * k):
        v = flat[i]
        usual &= abs(v) < WRAP_FAST
        flat[i] = _wrap_fast(v)
    for b in range(B):
        for j in range(k):
            v = obs[b, j0 + j]
            obs[b, j0 + j] = flat[b * k + j] if usual or abs(v) < WRAP_FAST else _wrap(v)


#: Swimmers per block of :func:`_kinetic_energies`: its inner loops run over a block's rows,
#: long enough for LLVM's vector body (8 lanes, unrolled 4 times) to be taken.
LANES = 32


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _kinetic_energies(x, c, s, G, Bt, total_mass, out):
    """``SwimmerGeometry.kinetic_energy`` of each row into ``out (B,)``, the torch expression's
    order kept: ``vrel = (−(l θ̇ sin θ) Bᵀ, (l θ̇ cos θ) Bᵀ) + v − v``, the products ``· Bᵀ``
    accumulated in ``k`` order with fused multiply-adds as torch's ``(1, d) @ (d, d)`` does.

    Each row's operations are those of a one-row product; the rows of a block of
    :data:`LANES` are the lanes of the vectorized loops (no operation mixes rows, so each
    lane rounds as the scalar loop would)."""
    B = x.shape[0]
    d = (x.shape[1] - 4) // 2
    L = LANES
    W = np.zeros((d, L))  # θ̇
    W0, W1 = np.zeros((d, L)), np.zeros((d, L))  # −l θ̇ sin θ, l θ̇ cos θ
    A0, A1 = np.empty((d, L)), np.empty((d, L))  # their products with Bᵀ
    V0, V1 = np.zeros(L), np.zeros(L)
    links, spins = np.empty(L), np.empty(L)
    for blk in range(0, B, L):
        nl = min(L, B - blk)  # lanes past the batch keep zeros and are never stored
        for l in range(nl):
            b = blk + l
            V0[l], V1[l] = x[b, 2 + d], x[b, 3 + d]
            for k in range(d):
                w = x[b, 4 + d + k]
                lw = G[0, k] * w
                W[k, l] = w
                W0[k, l] = -(lw * s[b, k])
                W1[k, l] = lw * c[b, k]
        A0[:] = 0.0
        A1[:] = 0.0
        for k in range(d):
            w0, w1 = W0[k], W1[k]
            for i in range(d):
                bt = Bt[k, i]
                a0, a1 = A0[i], A1[i]
                for l in range(L):
                    a0[l] = _fma(w0[l], bt, a0[l])
                    a1[l] = _fma(w1[l], bt, a1[l])
        links[:] = 0.0
        spins[:] = 0.0
        for i in range(d):
            a0, a1, wi = A0[i], A1[i], W[i]
            g1, g2 = G[1, i], G[2, i]
            for l in range(L):
                r0 = (a0[l] + V0[l]) - V0[l]
                r1 = (a1[l] + V1[l]) - V1[l]
                links[l] += g1 * (r0 * r0 + r1 * r1)
                spins[l] += g2 * (wi[l] * wi[l])
        for l in range(nl):
            v0, v1 = V0[l], V1[l]
            out[blk + l] = 0.5 * (total_mass * (v0 * v0 + v1 * v1) + links[l] + spins[l])
