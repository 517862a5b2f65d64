"""Forward sweeps: the nominal rollout and the batched line search (paper eq. 7).

For every problem ``b`` and every step size ``alpha_a`` at once (one rollout of shape
``(B, A, ...)``):

    x^[0] = x[0],   u^[k] = u[k] + alpha k[k] + K[k] (x^[k] - x[k]),   x^[k+1] = F(x^[k], u^[k]).
"""

from __future__ import annotations

import torch
from torch import Tensor

from rhddp.ddp.problem import OpenLoopRollout, Problem, capability
from rhddp.ddp.step_kernels import StepKernels


def total_reward(problem: Problem, X: Tensor, U: Tensor,
                 kernels: StepKernels | None = None) -> Tensor:
    """J = sum_k r(x_k, u_k) + r_f(x_N). X: (..., N+1, n), U: (..., N, m) -> (...); through
    ``kernels``' compiled rewards where they have them."""
    if kernels is not None and kernels.rewards:
        return kernels.reward(X[..., :-1, :], U).sum(-1) + kernels.final_reward(X[..., -1, :])
    return problem.reward(X[..., :-1, :], U).sum(-1) + problem.final_reward(X[..., -1, :])


def _finite(X: Tensor, U: Tensor, J: Tensor) -> Tensor:
    """(...,) True where the whole trajectory and its reward are finite (tested on sums: NaN
    and inf propagate, and a sum that overflows means a blow-up too)."""
    return (torch.isfinite(X.sum((-1, -2))) & torch.isfinite(U.sum((-1, -2)))
            & torch.isfinite(J))


def rollout(problem: Problem, x0: Tensor, U: Tensor, kernels: StepKernels | None = None
            ) -> tuple[Tensor, Tensor, Tensor]:
    """Open-loop rollout. x0: (B, n), U: (B, N, m) -> X (B, N+1, n), J (B,), finite (B,).
    Through the problem's ``open_loop_rollout`` hook where it offers one (the same states),
    else through ``kernels``, the solver's compiled loop over the problem's step, where given
    (:mod:`rhddp.ddp.step_kernels`)."""
    hook = capability(problem, OpenLoopRollout)
    X = None if hook is None else hook.open_loop_rollout(x0, U)
    if X is None and kernels is not None:
        X = kernels.open_loop(x0, U)
    if X is None:
        xs = [x0]
        for t in range(U.shape[1]):
            xs.append(problem.step(xs[-1], U[:, t]))
        X = torch.stack(xs, 1)
    J = total_reward(problem, X, U, kernels)
    return X, J, _finite(X, U, J)


def line_search(
    problem: Problem, X: Tensor, U: Tensor, k: Tensor, K: Tensor, alphas: Tensor,
    kernels: StepKernels | None = None,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Closed-loop rollouts for all step sizes in one batch.

    X: (B, N+1, n), U: (B, N, m) nominal; k: (B, N, m), K: (B, N, m, n); alphas: (A,).
    Through the problem's ``policy_rollout`` hook, else ``kernels`` (as :func:`rollout`).
    Returns X^ (B, A, N+1, n), U^ (B, A, N, m), J (B, A), finite (B, A).
    """
    B, N, m = U.shape
    A = alphas.shape[0]
    U_ff = U.unsqueeze(1) + alphas[None, :, None, None] * k.unsqueeze(1)  # (B, A, N, m)
    hook = getattr(problem, "policy_rollout", None)
    fused = None if hook is None else hook(X, U_ff, K)
    if fused is None and kernels is not None:  # the solver's compiled loop over its step
        fused = kernels.policy(X, U_ff, K)
    if fused is not None:  # the problem's own (compiled) rollouts
        Xh, Uh = fused
    else:
        K_T = K.transpose(-1, -2)  # (B, N, n, m)
        x = X[:, :1].expand(B, A, X.shape[-1])
        xs, us = [x], []
        for t in range(N):
            u = torch.baddbmm(U_ff[:, :, t], x - X[:, t : t + 1], K_T[:, t])
            x = problem.step(x, u)
            xs.append(x)
            us.append(u)
        Xh = torch.stack(xs, 2)
        Uh = torch.stack(us, 2)
    J = total_reward(problem, Xh, Uh, kernels)
    return Xh, Uh, J, _finite(Xh, Uh, J)
