"""What both Q-models share (docs/design.md §4): the homogeneous packing of a quadratic,
derivatives by autograd, the final value model and the batch operations of a model
(:class:`_Batched`). The models themselves: :mod:`rhddp.ddp.derivative_model`,
:mod:`rhddp.ddp.collocation`; the registry and the solver's entry points:
:mod:`rhddp.ddp.qmodel`."""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from rhddp.ddp.problem import (
    FinalRewardDerivatives,
    capability,
)
from rhddp.ddp.rows import rows, set_rows

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rhddp.ddp.problem import Problem
    from rhddp.ddp.step_kernels import StepKernels



def _directions(X: Tensor, U: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Replicate X: (..., n), U: (..., m) along a new dim of n+m unit tangents.

    Returns Xe: (..., n+m, n), Ue: (..., n+m, m) and their tangents (rows of the identity).
    """
    n, m = X.shape[-1], U.shape[-1]
    eye = torch.eye(n + m, dtype=X.dtype, device=X.device)
    Xe = X.unsqueeze(-2).expand(*X.shape[:-1], n + m, n).contiguous()
    Ue = U.unsqueeze(-2).expand(*U.shape[:-1], n + m, m).contiguous()
    TX = eye[:, :n].expand_as(Xe).contiguous()
    TU = eye[:, n:].expand_as(Ue).contiguous()
    return Xe, Ue, TX, TU


def value_grad_hessian(fn, *args: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Value (...,), gradient (..., D) and Hessian (..., D, D) of a row-wise scalar fn(*args).

    ``args`` share their leading dims; ``D`` is the sum of their last dims (concatenated in
    order). Rows are independent, so the gradient of the sum is the per-row gradient, and
    the Hessian is reverse-over-reverse with the D unit vectors batched into one backward
    pass (``is_grads_batched``): much cheaper here than forward-over-reverse, whose
    decompositions dominate for small tensors.
    """
    with torch.enable_grad():
        args = tuple(a.detach().requires_grad_() for a in args)
        r = fn(*args)
        gs = torch.autograd.grad(r.sum(), args, create_graph=True, materialize_grads=True)
        g = torch.cat(gs, -1)
        D = g.shape[-1]
        if g.requires_grad:
            eye = torch.eye(D, dtype=g.dtype, device=g.device)
            eye = eye.view(D, *([1] * (g.dim() - 1)), D).expand(D, *g.shape)
            Hs = torch.autograd.grad(g, args, eye, is_grads_batched=True, materialize_grads=True)
            H = torch.cat(Hs, -1).movedim(0, -2)
        else:  # linear in its inputs
            H = g.new_zeros(*g.shape, D)
    return r.detach(), g.detach(), 0.5 * (H + H.transpose(-1, -2)).detach()


def _jacobian(fn, X: Tensor, U: Tensor) -> tuple[Tensor, Tensor]:
    """fn(X, U) -> (..., o) row-wise; returns value (..., o) and d/dz (..., o, n+m)."""
    Xe, Ue, TX, TU = _directions(X, U)
    val, dval = torch.func.jvp(fn, (Xe, Ue), (TX, TU))
    return val[..., 0, :], dval.transpose(-1, -2)


def final_value(problem: Problem, X_N: Tensor, kernels: StepKernels | None = None) -> Tensor:
    """Homogeneous quadratic model of the final reward at X_N: (B, n) -> Vt (B, 1+n, 1+n).

    From the problem's optional ``final_reward_derivatives(x) -> (r, r_x, r_xx)``, else from
    the solver's compiled final reward (``kernels``, :mod:`rhddp.ddp.step_kernels`), else by
    autograd."""
    hook = capability(problem, FinalRewardDerivatives)
    if hook is None and kernels is not None and kernels.final_derivatives:
        hook = kernels
    if hook is not None:
        return _homogeneous(*hook.final_reward_derivatives(X_N))
    return _homogeneous(*value_grad_hessian(problem.final_reward, X_N))


def _finite_steps(a: Tensor) -> Tensor:
    """(B, N) bool: every entry of ``a (B, N, ...)`` at that problem and step is finite.

    Tested on the sum (NaN and ±inf propagate; ``inf - inf`` is NaN), cheaper than an
    element-wise test of the large cloud tensors. A sum can also overflow from finite entries
    of ~1e308, which is a blow-up just the same.
    """
    return torch.isfinite(a.flatten(2).sum(2))


def _homogeneous(c: Tensor, g: Tensor, H: Tensor) -> Tensor:
    """[[2c, g^T], [g, H]] from c: (...,), g: (..., d), H: (..., d, d)."""
    top = torch.cat([2.0 * c.unsqueeze(-1), g], -1).unsqueeze(-2)
    return torch.cat([top, torch.cat([g.unsqueeze(-1), H], -1)], -2)


class _Batched:
    """Q-models hold per-problem tensors (first dim B) named in ``_batched``; those of them
    named in ``_timed`` are per time step too (second dim N), and ``finite_t (B, N)`` says
    which steps' raw data are finite."""

    _batched: tuple[str, ...] = ()
    _timed: tuple[str, ...] = ()
    finite_t: Tensor

    @property
    def finite(self) -> Tensor:
        """(B,) bool: all of the problem's model data are finite."""
        return self.finite_t.all(1)

    def assign(self, idx: Tensor, other) -> None:
        """Overwrite the problems ``idx (b,)`` with ``other`` (a model of those b problems)."""
        for name in self._batched:
            value, new = getattr(self, name), getattr(other, name)
            if value is not None and new is None:  # optional data the rebuild lacks
                setattr(self, name, None)
            elif value is not None:
                set_rows(value, idx, new)

    def shifted(self, tail):
        """The model of the nominal shifted by one step: this model's steps ``1..N-1`` followed
        by ``tail``'s (a model of the same kind built for the new last step only).

        Valid because the raw data of a step (cloud values, derivatives) depend only on
        ``(x_k, u_k, x_{k+1})``, not on the value function.
        """
        out = copy.copy(self)
        for name in self._timed:
            value, end = getattr(self, name), getattr(tail, name)
            if value is not None:  # optional data the tail lacks are dropped
                setattr(out, name, None if end is None else torch.cat((value[:, 1:], end), 1))
        return out

    def take(self, idx: Tensor):
        """The model restricted to the problems idx: (b,)."""
        out = copy.copy(self)
        for name in self._batched:
            value = getattr(self, name)
            if value is not None:
                setattr(out, name, rows(value, idx))
        return out
