"""The derivative Q-model, eq. (4) (docs/design.md §4; the module docstring of
:mod:`rhddp.ddp.qmodel` describes both models)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

from rhddp.ddp.model_base import (
    _Batched,
    _finite_steps,
    _homogeneous,
    _jacobian,
    value_grad_hessian,
)
from rhddp.ddp.problem import (
    RewardDerivatives,
    SecondOrderSweep,
    SecondOrderTerms,
    StepJacobians,
    capability,
    take_problems,
)
from rhddp.ddp.settings import DDPSettings

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rhddp.ddp.problem import Problem
    from rhddp.ddp.step_kernels import StepKernels



class DerivativeModel(_Batched):
    """Eq. (4) from derivatives of F and r at the nominal (X, U).

    X: (B, N+1, n) nominal states, U: (B, N, m) nominal actions. ``second_order`` adds the
    ``V'_x . F_zz`` contraction (full DDP); otherwise Gauss-Newton (iLQR). A problem with
    :class:`~rhddp.ddp.problem.SecondOrderTerms` gives ``F_z`` and the contraction at each
    sweep's ``V'_x`` (:meth:`q_tilde`), the model keeping only the nominal ``Xk, Uk``.
    """

    _batched = ("r", "r_tilde", "F_tilde", "F_tilde_T", "F_zz", "Xk", "Uk", "finite_t")
    _timed = _batched
    Xk: Tensor | None = None
    Uk: Tensor | None = None
    second: SecondOrderTerms | None = None
    compiled: bool = False  # built with the step kernels: the sweep is compiled too

    @classmethod
    def context(cls, n: int, m: int, settings: DDPSettings, dtype, device) -> None:
        """What every model of one solve shares: nothing."""
        return None

    @classmethod
    def build(cls, problem: Problem, X: Tensor, U: Tensor, settings: DDPSettings,
              context: None, kernels: StepKernels | None = None) -> DerivativeModel:
        return cls(problem, X, U, second_order=settings.second_order, kernels=kernels)

    def __init__(self, problem: Problem, X: Tensor, U: Tensor, *, second_order: bool = False,
                 kernels: StepKernels | None = None):
        Xk = X[:, :-1]
        n = X.shape[-1]
        analytic = capability(problem, RewardDerivatives)
        if analytic is not None:
            r, g, H = analytic.reward_derivatives(Xk, U)
        else:
            r, g, H = value_grad_hessian(problem.reward, Xk, U)
        self.second = capability(problem, SecondOrderTerms) if second_order else None
        if self.second is not None:  # F_z and V'_x . F_zz come at each sweep's V'_x (q_tilde)
            self.r, self.r_tilde, self.Xk, self.Uk = r, _homogeneous(r, g, H), Xk, U
            self.F_tilde = self.F_tilde_T = self.F_zz = None
            # finite (x, u) <=> finite F_z, as step_jacobians' NaN rows
            self.finite_t = (_finite_steps(self.r_tilde) & _finite_steps(Xk)
                             & _finite_steps(U))
            return
        jacobians = capability(problem, StepJacobians)
        if jacobians is not None:  # e.g. a compiled kernel
            _, F_x, F_u = jacobians.step_jacobians(Xk, U)
            F_z = torch.cat([F_x, F_u], -1).to(X.dtype)
        elif kernels is not None and not second_order:  # the solver's compiled step
            _, F_x, F_u = kernels.jacobians(Xk, U)
            F_z = torch.cat([F_x, F_u], -1)
        else:
            F_z = _jacobian(problem.step, Xk, U)[1]  # (B, N, n, n+m)
        self.r = r  # (B, N)
        # r_tilde: (B, N, 1+n+m, 1+n+m); F_tilde = [[1, 0], [0, F_z]]: (B, N, 1+n, 1+n+m)
        self.r_tilde = _homogeneous(r, g, H)
        F_tilde = F_z.new_zeros(*F_z.shape[:-2], 1 + n, 1 + F_z.shape[-1])
        F_tilde[..., 0, 0] = 1.0
        F_tilde[..., 1:, 1:] = F_z
        self.F_tilde = F_tilde
        self.F_tilde_T = F_tilde.transpose(-1, -2)
        self.F_zz = None
        # the compiled sweep goes with the compiled step: a problem with its own hooks, or
        # none that the step kernels serve, keeps the torch sweep and its numbers
        self.compiled = kernels is not None and jacobians is None and not second_order
        if second_order:
            # F_zz: (B, N, n, n+m, n+m) by forward-over-forward on (n+m)^2 directions.
            _, dJ = _jacobian(lambda x, u: _jacobian(problem.step, x, u)[1].flatten(-2), Xk, U)
            self.F_zz = dJ.unflatten(-2, (n, -1))
        self.finite_t = _finite_steps(self.r_tilde) & _finite_steps(F_tilde)
        if self.F_zz is not None:
            self.finite_t &= _finite_steps(self.F_zz)

    def sweep_data(self) -> tuple | None:
        """For the solver's compiled rule 2 (:func:`rhddp.ddp.backward_kernel.
        regularized_sweep`): ("derivatives", (r_tilde, F_tilde), m) as numpy, or None."""
        if not self.compiled or self.F_zz is not None:
            return None
        np_ = lambda t: t.detach().contiguous().numpy()  # noqa: E731
        m = self.r_tilde.shape[-1] - self.F_tilde.shape[-2]
        return "derivatives", (np_(self.r_tilde), np_(self.F_tilde)), m

    def fused_sweep(self, Vt_N: Tensor, mu: Tensor):
        """The Gauss-Newton backward sweep in one compiled loop
        (:func:`rhddp.ddp.backward_kernel.derivative_sweep`) for a model built with the step
        kernels (CPU float64), else None. Returns tensors (W, Vt_all, y0, info). Full DDP
        whose problem runs its own sweep (:class:`~rhddp.ddp.problem.SecondOrderSweep`): that
        sweep, or None where it declines."""
        if self.second is not None:
            hook = capability(self.second, SecondOrderSweep)
            if hook is None or Vt_N.requires_grad:
                return None
            return hook.second_order_sweep(self.Xk, self.Uk, self.r_tilde, Vt_N, mu)
        data = None if Vt_N.requires_grad else self.sweep_data()
        if data is None:
            return None
        from rhddp.ddp.backward_kernel import derivative_sweep

        np_ = lambda t: t.detach().contiguous().numpy()  # noqa: E731
        out = derivative_sweep(*data[1], np_(Vt_N), np_(mu))
        return tuple(torch.from_numpy(a) for a in out)

    def q_tilde(self, k: int, Vt: Tensor) -> Tensor:
        """Qt (B, 1+n+m, 1+n+m) at step k from the value model Vt (B, 1+n, 1+n) at k+1."""
        if self.second is not None:
            return self._q_tilde_second_order(k, Vt)
        Qt = torch.baddbmm(self.r_tilde[:, k], self.F_tilde_T[:, k], Vt @ self.F_tilde[:, k])
        if self.F_zz is not None:
            Qt[:, 1:, 1:] += torch.einsum("bi,bijk->bjk", Vt[:, 1:, 0], self.F_zz[:, k])
        return Qt

    def _q_tilde_second_order(self, k: int, Vt: Tensor) -> Tensor:
        """Eq. (4) at step k with the problem's ``F_z`` and ``V'_x . F_zz``, ``V'_x = Vt[:, 1:,
        0]`` (:class:`~rhddp.ddp.problem.SecondOrderTerms`)."""
        _, F_x, F_u, VF_zz = self.second.step_second_order(self.Xk[:, k], self.Uk[:, k],
                                                           Vt[:, 1:, 0])
        n = F_x.shape[-1]
        F_t = F_x.new_zeros(F_x.shape[0], 1 + n, 1 + n + F_u.shape[-1])
        F_t[:, 0, 0] = 1.0
        F_t[:, 1:, 1:1 + n] = F_x
        F_t[:, 1:, 1 + n:] = F_u
        Qt = torch.baddbmm(self.r_tilde[:, k], F_t.transpose(-1, -2), Vt @ F_t)
        Qt[:, 1:, 1:] += VF_zz
        return Qt

    def take(self, idx: Tensor) -> DerivativeModel:
        """The model restricted to the problems idx: (b,), and its problem's hook too."""
        out = super().take(idx)
        if self.second is not None:
            out.second = capability(take_problems(self.second, idx), SecondOrderTerms) \
                or self.second
        return out
