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
and ``Bt (d, d)``: its ``_nose_row`` and ``_Bt`` (:mod:`rhddp.swimmer.geometry`).

The sines and cosines, the nose's two dot products and the reward's square root and torque
sum are the exceptions: torch's (SLEEF) trigonometry and square root and libm's differ in the
last bit for a fraction of a percent of arguments, and torch's dot products and sums round in
an order that depends on their length, so :class:`Workspace` still calls torch for them, writing
in place into buffers the compiled loops read: seven operations per step for all swimmers.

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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def prepare(u, z, lim, max_torque, U, reason, q):
    """Steps 1-3 of the step rules (:mod:`rhddp.envs.core`) but for torch's parts: clip the
    finite torques ``u`` into ``U`` (a row with a non-finite torque gets ``lim`` on every
    joint), the torque codes (:func:`rhddp.swimmer.divergence.torque_code`) into ``reason``,
    and ``q (3, B)``: ``|p|²``, ``|p|² + 1`` of eq. (8) at ``z`` and, in row 2, nothing (the
    torque cost's slot)."""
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def angles(x, ang):
    """``ang (B, 2d−1)``: ``θ_1 … θ_d`` of ``x``, then ``θ_{j+1} − θ_j``."""
    d = (x.shape[1] - 4) // 2
    for b in range(x.shape[0]):
        for i in range(d):
            ang[b, i] = x[b, 2 + i]
        for j in range(d - 1):
            ang[b, d + j] = x[b, 3 + j] - x[b, 2 + j]


class Workspace:
    """Buffers for ``B`` swimmers that numpy (the compiled loops) and torch (the operations
    kept in torch, module docstring) share, so that torch writes its results in place.

    ``ang (B, 2d−1)`` (:func:`angles`); ``c``, ``s``: their cosines and sines; ``nose (2, B)``:
    the nose's offset from the centre of mass (:meth:`trig`); ``U (B, m)`` clipped torques,
    ``sq (B, m)`` their squares, ``q (3, B)``: ``|p|²``, ``sqrt(|p|² + 1)``, ``|u|²``
    (:func:`prepare`, :meth:`reward_terms`).
    """

    def __init__(self, B: int, d: int, nose_row: torch.Tensor) -> None:
        m = d - 1
        self.B = B
        self.ang, self.c, self.s = (np.empty((B, 2 * d - 1)) for _ in range(3))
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

    def trig(self) -> None:
        """``c``, ``s`` of ``ang`` and ``nose = (cos θ · a, sin θ · a)`` with ``a`` the swimmer's
        ``_nose_row`` (``SwimmerGeometry.nose``), torch's functions (module docstring)."""
        torch.cos(self._ang, out=self._c)
        torch.sin(self._ang, out=self._s)
        torch.mv(self._c_abs, self._a, out=self._nose_c)
        torch.mv(self._s_abs, self._a, out=self._nose_s)

    def reward_terms(self) -> None:
        """After :func:`prepare`: ``q[1] = sqrt(|p|² + 1)`` and ``q[2] = (U U).sum(-1)``
        (``target_reward`` and ``action_cost``), torch's functions."""
        torch.sqrt(self._root, out=self._root)
        torch.mul(self._U, self._U, out=self._sq)
        torch.sum(self._sq, -1, out=self._cost)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def finish(x_next, energy, angvel, max_angular_velocity, max_energy, reason, q, cx, cu, reward):
    """Step 4's checks of the next state (:func:`rhddp.swimmer.divergence.state_codes`) and
    step 3's reward of :meth:`Workspace.reward_terms`, as ``target_reward − action_cost``."""
    state_codes(x_next, energy, angvel, max_angular_velocity, max_energy, reason)
    for b in range(reward.shape[0]):
        reward[b] = -cx * q[0, b] / q[1, b] - cu * q[2, b]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def describe(x, target, c, s, nose, G, Bt, total_mass, mode, z, obs, measures):
    """The internal state ``z`` (``to_internal``), the observation ``obs (B, obs_dim)``
    (``EnvTask.observation``, ``mode`` of :data:`ANGLE_CODES`) and ``measures (B, 3)``: the
    nose-to-target distance, the CoM speed and the kinetic energy
    (``SwimmerGeometry.kinetic_energy``), from :meth:`Workspace.trig` of :func:`angles`."""
    B, n = x.shape
    d = (n - 4) // 2
    work = np.empty(4 * d)  # _kinetic_energy's scratch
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
        _observation(z[b], c[b, d:], s[b, d:], d, mode, obs[b])
        measures[b, 0] = _norm2(z[b, 0], z[b, 1])
        measures[b, 1] = _norm2(z[b, d + 1], z[b, d + 2])
        measures[b, 2] = _kinetic_energy(x[b], c[b], s[b], G, Bt, total_mass, d, work)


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
def _observation(z, c_rel, s_rel, d, mode, obs):
    """``EnvTask.observation`` of one row: wrapped as ``wrapped_difference(θ̂, 0, 2π)``."""
    nz = z.shape[0]
    if mode == 2:  # sincos: [p, cos θ̂, sin θ̂, v, θ̇]
        obs[0], obs[1] = z[0], z[1]
        for j in range(d - 1):
            obs[2 + j] = c_rel[j]
            obs[d + 1 + j] = s_rel[j]
        for i in range(d + 1, nz):
            obs[d - 1 + i] = z[i]
        return
    for i in range(nz):
        obs[i] = z[i]
    if mode == 0:
        for j in range(2, d + 1):
            obs[j] = _wrap(z[j])


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap(v):
    """``wrapped_difference(v, 0, 2π)``: ``half − remainder(half − v, p)``, folded into
    ``(−half, half]``."""
    a = _PI - (v - 0.0)
    mod = np.fmod(a, _TWO_PI)
    if mod != 0.0 and mod < 0.0:  # torch.remainder takes the divisor's sign (p > 0)
        mod += _TWO_PI
    w = _PI - mod
    if w <= -_PI:
        w += _TWO_PI
    return w


@numba.njit(cache=True, nogil=True, inline="always")
def _kinetic_energy(x, c, s, G, Bt, total_mass, d, work):
    """``SwimmerGeometry.kinetic_energy`` of one row, the torch expression's order kept:
    ``vrel = (−(l θ̇ sin θ) Bᵀ, (l θ̇ cos θ) Bᵀ) + v − v``, the products ``· Bᵀ`` accumulated
    with fused multiply-adds as torch's ``(1, d) @ (d, d)`` does. ``work (4d,)``: scratch."""
    v0, v1 = x[2 + d], x[3 + d]
    for k in range(d):  # the factors of the products, formed once (the same roundings)
        lw = G[0, k] * x[4 + d + k]
        work[k] = -(lw * s[k])
        work[d + k] = lw * c[k]
    # each sum over k in order, as torch's; k outermost so that the d sums of a row are
    # independent chains (a sum's fused multiply-adds wait on each other)
    for i in range(2 * d, 4 * d):
        work[i] = 0.0
    for k in range(d):
        w0, w1 = work[k], work[d + k]
        for i in range(d):
            work[2 * d + i] = _fma(w0, Bt[k, i], work[2 * d + i])
            work[3 * d + i] = _fma(w1, Bt[k, i], work[3 * d + i])
    links = 0.0
    spins = 0.0
    for i in range(d):
        r0 = (work[2 * d + i] + v0) - v0
        r1 = (work[3 * d + i] + v1) - v1
        links += G[1, i] * (r0 * r0 + r1 * r1)
        w = x[4 + d + i]
        spins += G[2, i] * (w * w)
    return 0.5 * (total_mass * (v0 * v0 + v1 * v1) + links + spins)
