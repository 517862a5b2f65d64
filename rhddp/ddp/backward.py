"""Regularized backward sweep (docs/design.md §4, paper eqs. 5-6), batched over problems.

With ``Qt`` the homogeneous Q-model of a step (see :mod:`rhddp.ddp.qmodel`) split into the
"state" rows ``s = [1, x]`` and the action rows ``u``:

    Q_us = [Q_u, Q_ux]                            (B, m, 1+n)
    H    = mu I - Q_uu = L L^T    (Cholesky; exists iff Q_uu - mu I is negative definite)
    W    = H^{-1} Q_us = [k, K]                   eq. (5): k = -Q~_uu^{-1} Q_u, K = -Q~_uu^{-1} Q_ux
    Vt   = Qt_ss + W^T Q_uu W + W^T Q_us + Q_us^T W
         = Qt_ss + Y^T Y + mu W^T W,   Y = L^{-1} Q_us                  eq. (6)

``Vt = [[2 V_0, V_x^T], [V_x, V_xx]]``. With ``mu = 0`` this is exactly
``V_0 = Q_0 - 1/2 Q_u^T Q_uu^{-1} Q_u``, ``V_x = Q_x - Q_xu Q_uu^{-1} Q_u``,
``V_xx = Q_xx - Q_xu Q_uu^{-1} Q_ux``; with ``mu > 0`` it is the value of the regularized
policy under the *unregularized* model (Tassa, Erez & Todorov 2012), which keeps the
expected improvement honest. The second form (using ``Q_us = H W``) is symmetric by
construction and costs two triangular solves and two products per step. Expected
improvement of a step ``alpha k``: ``dV(alpha) = alpha dV1 + alpha^2 / 2 dV2`` with
``dV1 = sum_k k^T Q_u = sum_k |y_k|^2`` and ``dV2 = sum_k k^T Q_uu k = sum_k mu |k|^2 - |y_k|^2``
(``y = Y[:, :, 0]``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch
from torch import Tensor

from rhddp.ddp.rows import set_rows


@runtime_checkable
class FusedSweep(Protocol):
    """A Q-model capability: the whole backward sweep below in compiled code (the collocation
    model on CPU, :mod:`rhddp.ddp.backward_kernel`)."""

    def fused_sweep(self, Vt_N: Tensor, mu: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor] | None:
        """Vt_N: (B, 1+n, 1+n), mu: (B,) -> W (B, N, m, 1+n), Vt_all (B, N+1, 1+n, 1+n),
        y0 (B, N, m), info (B,) (0 where every factorization succeeded); None declines."""
        ...


@dataclass
class Sweep:
    """Result of one backward sweep for B problems.

    k: (B, N, m) open-loop terms; K: (B, N, m, n) gains; Vt: (B, N+1, 1+n, 1+n) value models;
    dV1, dV2: (B,) expected-improvement coefficients; ok: (B,) factorization succeeded at
    every step and everything is finite.
    """

    k: Tensor
    K: Tensor
    Vt: Tensor
    dV1: Tensor
    dV2: Tensor
    ok: Tensor

    def expected(self, alpha: Tensor) -> Tensor:
        """dV(alpha) for alpha: (A,) -> (B, A)."""
        return alpha * self.dV1[:, None] + 0.5 * alpha**2 * self.dV2[:, None]

    def assign(self, idx: Tensor, other: Sweep) -> None:
        """Overwrite the problems idx: (b,) with other (a sweep of b problems)."""
        for name in ("k", "K", "Vt", "dV1", "dV2", "ok"):
            set_rows(getattr(self, name), idx, getattr(other, name))


def backward_sweep(model, Vt_N: Tensor, mu: Tensor, n: int, *, fused: bool = True) -> Sweep:
    """One backward sweep.

    model: a Q-model with ``q_tilde(k, Vt)`` and ``r`` (B, N); Vt_N: (B, 1+n, 1+n) final
    value model; mu: (B,) regularization; n: state dimension. ``fused``: let a model that
    has one (:class:`FusedSweep`, the collocation model on CPU) run its compiled sweep of
    the same equations; otherwise the torch loop below.
    """
    if fused and isinstance(model, FusedSweep):
        out = model.fused_sweep(Vt_N, mu)
        if out is not None:
            W, Vt_all, y0, info = out
            return _finish(W, Vt_all, y0, info == 0, mu)
    B, N = model.r.shape
    s, u = slice(0, 1 + n), slice(1 + n, None)
    Vt = Vt_N
    Vts, Ws, Ys, infos = [Vt_N], [], [], []
    mu3 = mu[:, None, None]
    muI = None
    for k in range(N - 1, -1, -1):
        Qt = model.q_tilde(k, Vt)
        Q_uu = Qt[:, u, u]
        Q_us = Qt[:, u, s]
        if muI is None:
            muI = mu3 * torch.eye(Q_uu.shape[-1], dtype=Vt.dtype, device=Vt.device)
        L, info = torch.linalg.cholesky_ex(muI - Q_uu)
        Y = torch.linalg.solve_triangular(L, Q_us, upper=False)
        W = torch.linalg.solve_triangular(L.transpose(-1, -2), Y, upper=True)  # [k, K]
        Vt = torch.baddbmm(Qt[:, s, s], Y.transpose(-1, -2), Y)
        Vt = torch.baddbmm(Vt, (mu3 * W).transpose(-1, -2), W)
        Vts.append(Vt)
        Ws.append(W)
        Ys.append(Y[..., 0])
        infos.append(info)
    W = torch.stack(Ws[::-1], 1)  # (B, N, m, 1+n)
    Vt_all = torch.stack(Vts[::-1], 1)  # (B, N+1, 1+n, 1+n)
    ok = (torch.stack(infos, 1) == 0).all(1)
    return _finish(W, Vt_all, torch.stack(Ys[::-1], 1), ok, mu)


def _finish(W: Tensor, Vt_all: Tensor, y0: Tensor, ok: Tensor, mu: Tensor) -> Sweep:
    """The sweep from W (B, N, m, 1+n), Vt_all (B, N+1, 1+n, 1+n), y0 (B, N, m), ok (B,)."""
    k_ff = W[..., 0]
    y2 = (y0**2).sum((1, 2))
    dV1 = y2
    dV2 = mu * (k_ff**2).sum((1, 2)) - y2
    # finite sums <=> finite entries (NaN and inf propagate; an overflowing sum is a blow-up)
    ok = ok & torch.isfinite(W.flatten(1).sum(1)) & torch.isfinite(Vt_all.flatten(1).sum(1))
    return Sweep(k=k_ff, K=W[..., 1:], Vt=Vt_all, dV1=dV1, dV2=dV2, ok=ok)
