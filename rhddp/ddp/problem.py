"""The problem protocol the DDP solver accepts, its optional capabilities, and a linear-quadratic
problem (docs/design.md §1, §4).

Notation (shared by :mod:`rhddp.ddp`): ``n`` state dimension, ``m`` action dimension, ``N``
horizon, ``B`` number of independent problems solved together. Tensors carry the problem
index first, then any further batch dimensions, then state/action: ``x: (B, ..., n)``,
``u: (B, ..., m)``, rewards ``(B, ...)``. The objective of one problem is

    J = sum_{k<N} reward(x_k, u_k) + final_reward(x_N),

and it is **maximized** (the paper's sign convention).

The solver calls the problem with extra batch dimensions after the first one (line-search
step sizes, time steps, collocation points, differentiation directions), so
``step``/``reward``/``final_reward`` must act row-wise on all leading dimensions, and any
per-problem parameter (e.g. a target of shape ``(B, 2)``) must align with the *first* one.

**Capabilities.** A problem may offer more than :class:`Problem`'s three methods; each extra
is one small protocol below, and the solver asks for it by type (:func:`capability`), never
by name. None of them changes the answer, only how it is computed:

=========================== ============================================== ==================
protocol                    method                                         used by
=========================== ============================================== ==================
:class:`StepJacobians`      ``step_jacobians(x, u) -> (F, F_x, F_u)``      derivative Q-model
:class:`RewardDerivatives`  ``reward_derivatives(x, u) -> (r, r_z, r_zz)`` derivative Q-model
:class:`FinalRewardDerivatives` ``final_reward_derivatives(x) -> (r, r_x, r_xx)`` final value
:class:`Restrictable`       ``take(idx) -> problem of the rows idx``       partial rebuilds
:class:`OpenLoopRollout`    ``open_loop_rollout(x0, U) -> X|None``          initial rollout
:class:`PolicyRollout`      ``policy_rollout(X, U_ff, K) -> (X^, U^)|None`` line search
:class:`CloudSamples`       ``cloud_samples(X, U, offsets) -> (dY, r)|None`` collocation model
:class:`MovableTarget`      ``moved_target(aux, delta) -> shift``           carried models
:class:`SecondOrderTerms`   ``step_second_order(x, u, lam) -> (F, F_x, F_u, lam.F_zz)`` full DDP
:class:`SecondOrderSweep`   ``second_order_sweep(X, U, r_tilde, Vt_N, mu) -> sweep|None`` full DDP
=========================== ============================================== ==================

A hook that returns None declines for that call (e.g. a dtype its compiled code does not
handle) and the solver's own torch code runs instead.
"""

from __future__ import annotations

from typing import Protocol, TypeVar, runtime_checkable

from torch import Tensor


@runtime_checkable
class Problem(Protocol):
    """A batched discrete-time optimal-control problem (reward maximized)."""

    state_dim: int
    action_dim: int

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        """x: (B, ..., n), u: (B, ..., m) -> next state (B, ..., n)."""
        ...

    def reward(self, x: Tensor, u: Tensor) -> Tensor:
        """x: (B, ..., n), u: (B, ..., m) -> per-step reward (B, ...)."""
        ...

    def final_reward(self, x: Tensor) -> Tensor:
        """x: (B, ..., n) -> terminal reward (B, ...)."""
        ...


@runtime_checkable
class StepJacobians(Protocol):
    """The step and its Jacobians, computed by the problem (e.g. a compiled kernel) instead of
    by forward-mode autodiff of :meth:`Problem.step`."""

    def step_jacobians(self, x: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """x: (..., n), u: (..., m) -> F (..., n), F_x (..., n, n), F_u (..., n, m)."""
        ...


@runtime_checkable
class RewardDerivatives(Protocol):
    """The reward with its gradient and Hessian in ``z = [x, u]``, instead of autograd."""

    def reward_derivatives(self, x: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """x: (..., n), u: (..., m) -> r (...), r_z (..., n+m), r_zz (..., n+m, n+m)."""
        ...


@runtime_checkable
class FinalRewardDerivatives(Protocol):
    """The final reward with its gradient and Hessian, instead of autograd."""

    def final_reward_derivatives(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """x: (..., n) -> r (...), r_x (..., n), r_xx (..., n, n)."""
        ...


@runtime_checkable
class Restrictable(Protocol):
    """The problem restricted to some of its batch rows, so that the solver can rebuild the
    Q-model of only the problems whose nominal moved (without it the batch is rebuilt)."""

    def take(self, idx: Tensor) -> Problem:
        """idx: (b,) row indices -> the problem of those b rows (a problem without
        per-problem parameters may return itself)."""
        ...


@runtime_checkable
class OpenLoopRollout(Protocol):
    """The solver's initial open-loop rollout done by the problem itself (compiled code)."""

    def open_loop_rollout(self, x0: Tensor, U: Tensor) -> Tensor | None:
        """x0: (B, n), U: (B, N, m) -> X (B, N+1, n), the states ``step`` gives one step at a
        time; None declines (the solver's loop runs)."""
        ...


@runtime_checkable
class PolicyRollout(Protocol):
    """The line search's closed-loop rollouts done by the problem itself (compiled code)."""

    def policy_rollout(self, X: Tensor, U_ff: Tensor, K: Tensor) -> tuple[Tensor, Tensor] | None:
        """``u_t = U_ff[:, a, t] + K_t (x_t - X_t)`` from ``X[:, 0]`` for every step size ``a``.

        X: (B, N+1, n) nominal states, U_ff: (B, A, N, m), K: (B, N, m, n) ->
        X^ (B, A, N+1, n), U^ (B, A, N, m); None declines (the solver's loop runs)."""
        ...


@runtime_checkable
class CloudSamples(Protocol):
    """The collocation Q-model's cloud samples computed by the problem itself."""

    def cloud_samples(self, X: Tensor, U: Tensor, offsets: Tensor) -> tuple[Tensor, ...] | None:
        """X: (B, N+1, n), U: (B, N, m), offsets: (p, n+m) ->
        ``dY = [1, step(x_k + dx_i, u_k + du_i) - x_{k+1}]`` (B, N, p, 1+n) and
        ``r = reward(x_k + dx_i, u_k + du_i)`` (B, N, p); None declines.

        Optionally a third element ``aux (B, N, p, a)``, the points' data of a
        :class:`MovableTarget` problem (the swimmer's rotations ``(c, s)``): with it
        :class:`~rhddp.ddp.ModelCache` carries a model across a move of the target
        (docs/design.md §5).
        """
        ...


@runtime_checkable
class MovableTarget(Protocol):
    """A problem whose state entries ``target_slice`` are a *target* that enters a step
    affinely: ``step(x + δ, u) = step(x, u) + shift(δ)`` for a move ``δ`` of those entries
    alone, where ``shift`` moves only the next state's target entries and depends on the
    point through the data ``aux`` that :meth:`CloudSamples.cloud_samples` returns as its
    third element (the swimmer's internal coordinates: ``shift(δ) = R δ`` with ``R`` the
    rotation ``[[c, −s], [s, c]]``, ``aux = (c, s)``). A collocation model built before the
    target moved is then moved with it exactly, up to rounding
    (:meth:`~rhddp.ddp.qmodel.CollocationModel.target_moved`), instead of rebuilt."""

    target_slice: slice

    def moved_target(self, aux: Tensor, delta: Tensor) -> Tensor:
        """aux: (B, s, p, a) the points' data, delta: (B, s, k) each step's move of the
        target -> (B, s, p, k) the move of each point's next target entries."""
        ...

    def cloud_rewards(self, X: Tensor, U: Tensor, offsets: Tensor) -> Tensor:
        """The rewards ``(B, N, p)`` at the cloud points, the second element of
        :meth:`CloudSamples.cloud_samples` alone."""
        ...


@runtime_checkable
class SecondOrderTerms(Protocol):
    """Full DDP's step terms computed by the problem (e.g. a compiled adjoint): the step, its
    Jacobians and the contraction ``λᵀ F_zz = Σ_i λ_i ∂²F_i/∂z²`` with a given ``λ``, never
    the tensor ``F_zz`` (docs/design.md §4). The derivative Q-model with ``second_order``
    calls it once per step of every backward sweep, with ``λ = V'_x`` of that sweep (it is
    known only there); it never declines (None is not an answer)."""

    def step_second_order(self, x: Tensor, u: Tensor, lam: Tensor
                          ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """x: (..., n), u: (..., m), lam: (..., n) -> F (..., n), F_x (..., n, n),
        F_u (..., n, m), ``λᵀ F_zz`` (..., n+m, n+m) (symmetric), ``z = [x, u]``."""
        ...


@runtime_checkable
class SecondOrderSweep(Protocol):
    """Full DDP's whole backward sweep run by the problem (compiled code): the equations of the
    torch sweep over :class:`SecondOrderTerms` (docs/design.md §4), with ``V'_x`` of each step
    at hand inside the problem's own loop."""

    def second_order_sweep(self, X: Tensor, U: Tensor, r_tilde: Tensor, Vt_N: Tensor,
                           mu: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor] | None:
        """X: (B, N, n), U: (B, N, m) the nominal steps, r_tilde: (B, N, 1+n+m, 1+n+m) the
        reward's homogeneous model, Vt_N: (B, 1+n, 1+n), mu: (B,) -> W (B, N, m, 1+n),
        Vt_all (B, N+1, 1+n, 1+n), y0 (B, N, m), info (B,) as
        :class:`rhddp.ddp.backward.FusedSweep`; None declines (the torch sweep runs)."""
        ...


P = TypeVar("P")


def capability(problem: object, kind: type[P]) -> P | None:
    """``problem`` as the capability protocol ``kind`` if it offers it, else None.

    >>> capability(object(), Restrictable) is None
    True
    """
    return problem if isinstance(problem, kind) else None  # type: ignore[return-value]


def take_problems(problem: Problem, idx: Tensor) -> Problem | None:
    """The problem restricted to the batch rows ``idx`` (:class:`Restrictable`), or None if it
    cannot be restricted."""
    sub = capability(problem, Restrictable)
    return None if sub is None else sub.take(idx)


def _quad(x: Tensor, M: Tensor) -> Tensor:
    """0.5 x^T M x over the last dimension. x: (..., n), M: (n, n) -> (...)."""
    return 0.5 * ((x @ M) * x).sum(-1)


class LinearQuadraticProblem:
    """x' = A x + B u + c; reward = -(1/2 x^T Q x + q^T x + 1/2 u^T R u + u^T S x + s^T u).

    Final reward -(1/2 x^T Qf x + qf^T x). All matrices are shared by the batch.

    A: (n, n), B: (n, m), c: (n,), Q: (n, n), q: (n,), R: (m, m), S: (m, n), s: (m,),
    Qf: (n, n), qf: (n,). Omitted terms are zero (Qf defaults to Q).
    """

    def __init__(
        self,
        A: Tensor,
        B: Tensor,
        Q: Tensor,
        R: Tensor,
        *,
        c: Tensor | None = None,
        q: Tensor | None = None,
        S: Tensor | None = None,
        s: Tensor | None = None,
        Qf: Tensor | None = None,
        qf: Tensor | None = None,
    ) -> None:
        n, m = B.shape
        zeros = A.new_zeros
        self.state_dim, self.action_dim = n, m
        self.A, self.B, self.Q, self.R = A, B, Q, R
        self.c = zeros(n) if c is None else c
        self.q = zeros(n) if q is None else q
        self.S = zeros(m, n) if S is None else S
        self.s = zeros(m) if s is None else s
        self.Qf = Q if Qf is None else Qf
        self.qf = zeros(n) if qf is None else qf

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        return x @ self.A.T + u @ self.B.T + self.c

    def reward(self, x: Tensor, u: Tensor) -> Tensor:
        cost = _quad(x, self.Q) + x @ self.q + _quad(u, self.R)
        cost = cost + ((u @ self.S) * x).sum(-1) + u @ self.s
        return -cost

    def final_reward(self, x: Tensor) -> Tensor:
        return -(_quad(x, self.Qf) + x @ self.qf)

    def take(self, idx: Tensor) -> LinearQuadraticProblem:
        """The batch rows ``idx``: the matrices are shared, so the same problem."""
        return self
