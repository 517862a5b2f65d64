"""What :func:`rhddp.ddp.solve` returns: the solution, a status per problem and the history."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import torch
from torch import Tensor


class DDPStatus(enum.Enum):
    """Why a problem stopped. The values are messages."""

    CONVERGED = "converged: the expected improvement and the policy update are negligible"
    MAX_ITERATIONS = "stopped at the maximum number of iterations"
    REGULARIZATION_LIMIT = "stopped: regularization mu exceeded mu_max without an improving step"
    NON_FINITE = "stopped: non-finite dynamics, reward or derivatives (last finite iterate kept)"


@dataclass
class DDPHistory:
    """Per-iteration record, tensors of shape (I, B) for I iterations run.

    reward: J after the iteration; expected / actual: improvement predicted by the model for
    the chosen step (for alpha = 1 if none was accepted) and obtained; mu: regularization
    the sweep used; alpha: accepted step size (0 if none); accepted: a step was taken;
    running: the problem was still iterating.
    """

    reward: Tensor
    expected: Tensor
    actual: Tensor
    mu: Tensor
    alpha: Tensor
    accepted: Tensor
    running: Tensor


@dataclass
class DDPResult:
    """Solution of B problems.

    X: (B, N+1, n) states; U: (B, N, m) actions; k: (B, N, m) open-loop terms;
    K: (B, N, m, n) gains; V0: (B, N+1), Vx: (B, N+1, n), Vxx: (B, N+1, n, n) value model;
    total_reward: (B,) J; iterations: (B,) iterations run; status: one DDPStatus per
    problem; mu: (B,) final regularization; expected_improvement: (B,) of a full step
    under the final model; initial_reward: (B,) J of U0; history: per iteration.
    ``k, K, V*`` come from the last successful backward sweep, at the final (X, U) unless the
    problem stopped with NON_FINITE or REGULARIZATION_LIMIT during that sweep.
    """

    X: Tensor
    U: Tensor
    k: Tensor
    K: Tensor
    V0: Tensor
    Vx: Tensor
    Vxx: Tensor
    total_reward: Tensor
    iterations: Tensor
    status: list[DDPStatus]
    mu: Tensor
    expected_improvement: Tensor
    initial_reward: Tensor
    history: DDPHistory = field(repr=False)

    @property
    def converged(self) -> Tensor:
        """(B,) bool."""
        return torch.tensor([s is DDPStatus.CONVERGED for s in self.status])
