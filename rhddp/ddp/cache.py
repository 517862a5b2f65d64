"""Carrying a Q-model from one solve to the next (receding-horizon re-solves,
docs/design.md §5)."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from rhddp.ddp.problem import CloudSamples, MovableTarget, Problem, capability
from rhddp.ddp.qmodel import build_model
from rhddp.ddp.settings import DDPSettings


class _Entry(NamedTuple):
    key: tuple
    problem: Problem
    X: Tensor
    U: Tensor
    model: object
    valid: Tensor | None


class ModelCache:
    """Carries the Q-model from one :func:`solve` into the next (receding-horizon re-solves).

    Pass the same cache to successive ``solve(problem, x0, U0, settings, cache=cache)`` calls
    on the same ``problem`` object, unchanged between them (the cache recognises the problem by
    identity: after changing its parameters, e.g. an absolute task's target, call
    :meth:`clear`). After a solve it holds the final nominal ``(X, U)`` and the
    Q-model there. Problem by problem, when the next solve's initial rollout repeats that
    nominal one step later (receding horizon with ``U0 = shift(U)`` and ``x0 = X[:, 1]``:
    ``X'_k = X_{k+1}`` for ``k < N`` to a relative ``rtol``, ``U'_k = U_{k+1}`` for
    ``k < N-1``), the model's steps ``1..N-1`` become the new steps ``0..N-2`` and only the new
    last step is evaluated: a step's raw data (cloud values or derivatives) depend only on
    ``(x_k, u_k, x_{k+1})``, not on the value function. The problems whose nominal does not
    repeat (a limited plant that left its plan) are flagged in :attr:`stale`, ``(B,)`` bool,
    for the solver to build in full; so whether a problem's model is shifted depends on that
    problem alone, never on the others of its batch (docs/design.md §5 "Task seeds"). When no
    problem's nominal repeats, :meth:`shifted_model` returns None. A mismatch in ``rtol``
    changes the model by ``O(rtol)``, far below the collocation fit's own ``O(s)`` error; the
    tolerance used is ``max(rtol, 100 eps)`` of the states' dtype (float32 plant and model
    states differ by rounding of ~1e-7). ``hits`` / ``misses`` count the calls that returned a
    model and those that did not, ``rebuilt`` the problems flagged stale in the hits.

    A moved target: when a problem's new nominal repeats the old one except in the problem's
    target entries (the swimmer's internal coordinates' target, moved by the user or a jump)
    and the problem is a :class:`~rhddp.ddp.problem.MovableTarget` (a collocation model with
    its points' data ``rot``, :class:`~rhddp.ddp.problem.CloudSamples`), its shifted model is
    carried over with those entries moved
    (:meth:`~rhddp.ddp.qmodel.CollocationModel.target_moved`, exact up to rounding) instead of
    rebuilt; ``retargets`` counts the calls with such problems.
    """

    def __init__(self, rtol: float = 1e-9) -> None:
        self.rtol = float(rtol)
        self.hits = 0
        self.misses = 0
        self.retargets = 0
        self.rebuilt = 0
        self.stale: Tensor | None = None
        self.clear()

    def clear(self) -> None:
        """Forget the stored model (the next solve builds its own)."""
        self._entry: _Entry | None = None

    def _key(self, problem: Problem, st: DDPSettings) -> tuple:
        scale = st.collocation_scale
        scale = tuple(torch.as_tensor(scale).flatten().tolist())
        pattern = st.collocation_pattern
        pattern = pattern if isinstance(pattern, str) else id(pattern)
        return (id(problem), st.q_model, st.second_order, scale, pattern)

    def store(self, problem: Problem, st: DDPSettings, X: Tensor, U: Tensor, model,
              valid: Tensor | None = None) -> None:
        """Keep ``model``, the Q-model at ``(X, U)`` (copies of ``X`` and ``U``: a caller may
        change its result's tensors in place, as a restart of a stationary plan does);
        ``valid (B,)`` bool: the problems whose rows are that (the solver's: all but a stopped
        problem's rows it flagged stale and never built); None: all."""
        self._entry = _Entry(self._key(problem, st), problem, X.clone(), U.clone(), model,
                             valid)

    def shifted_model(self, problem: Problem, st: DDPSettings, X: Tensor, U: Tensor, cloud):
        """The model at ``(X, U)`` from the stored one, or None when it applies to no problem
        (:attr:`stale` then says which problems' rows the caller must build in full)."""
        self.stale = None
        if self._entry is None:
            return None
        key, stored_problem, Xp, Up, model, valid = self._entry
        if (key != self._key(problem, st) or stored_problem is not problem
                or Xp.shape != X.shape or Up.shape != U.shape or Xp.dtype != X.dtype
                or U.shape[1] < 2):
            self.misses += 1
            return None
        tol = max(self.rtol, 100.0 * torch.finfo(X.dtype).eps)
        same_x = (X[:, :-1] - Xp[:, 1:]).abs() <= tol * (1.0 + Xp[:, 1:].abs())
        same_u = (U[:, :-1] == Up[:, 1:]).flatten(1).all(1)  # (B,)
        hit = same_x.flatten(1).all(1) & same_u  # (B,): the problem's nominal repeats
        if valid is not None:
            hit = hit & valid
            same_u = same_u & valid
        moved = torch.zeros_like(hit)
        movable = capability(problem, MovableTarget)
        if (not bool(hit.all()) and getattr(model, "rot", None) is not None
                and capability(problem, CloudSamples) is not None and movable is not None):
            moved = ~hit & same_u & _same_but_target(same_x, movable.target_slice)
        shifted = hit | moved
        if not bool(shifted.any()):
            self.misses += 1
            return None
        self.hits += 1
        N = U.shape[1]
        out = model.shifted(build_model(problem, X[:, N - 1 :], U[:, N - 1 :], st, cloud))
        if bool(moved.any()):  # those problems' first N-1 steps were built at Xp[:, 1:]
            self.retargets += 1
            kept = out
            out = out.target_moved(problem, X, U, Xp[:, 1:], N - 1)
            if bool(hit.any()):  # the problems whose nominal repeats keep the shifted rows
                idx = hit.nonzero().squeeze(1)
                out.assign(idx, kept.take(idx))
        self.stale = ~shifted
        self.rebuilt += int(self.stale.sum())
        return out


def _same_but_target(same_x: Tensor, target: slice) -> Tensor:
    """(B,) bool: whether ``same_x (B, N, n)`` holds everywhere but in the entries ``target``
    (and there are entries besides them), problem by problem."""
    other = torch.ones(same_x.shape[-1], dtype=torch.bool)
    other[target] = False
    if not bool(other.any()):
        return torch.zeros(same_x.shape[0], dtype=torch.bool)
    return same_x[..., other].flatten(1).all(1)
