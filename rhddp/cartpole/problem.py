"""The cart-pole swing-up as a :class:`rhddp.ddp.problem.Problem` (reward maximized).

State ``x = [p, theta, pdot, thetadot]`` (:mod:`rhddp.cartpole.model`: ``theta = 0`` upright,
``pi`` hanging), action ``u = [F]``. The per-step reward is

    r(x, u) = -(w_p (p - p*)^2 + w_theta (1 - cos theta) + w_v pdot^2 + w_omega thetadot^2)
              - c_u F^2,

largest (zero) with the pole upright and at rest over the cart target ``p*``; ``1 - cos`` is
periodic in ``theta``, so either way up counts. The final reward is the same state terms
times ``final_weight`` (no action). The step is ``substeps`` classical RK4 steps of the
continuous dynamics over ``dt`` (:func:`rhddp.integrators.rk4`), the force held constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from rhddp.cartpole.model import (
    ANG,
    ANG_VEL,
    POS,
    VEL,
    CartPoleParams,
    cartpole_dynamics,
)
from rhddp.integrators import rk4

#: The hanging rest state at the origin, the swing-up's start.
HANGING = (0.0, math.pi, 0.0, 0.0)


@dataclass(frozen=True, kw_only=True)
class SwingUpWeights:
    """Weights of the swing-up reward (module docstring): w_p cart position, w_theta angle,
    w_v cart velocity, w_omega angular velocity, c_u force; ``final_weight`` multiplies the
    state terms in the final reward."""

    w_p: float = 0.5
    w_theta: float = 2.0
    w_v: float = 0.05
    w_omega: float = 0.02
    c_u: float = 0.005
    final_weight: float = 20.0


class CartPoleSwingUp:
    """B cart-pole swing-up problems with shared physics and per-problem cart targets.

    params: the physics; weights: the reward; dt: step length (s); substeps: RK4 steps per
    step; target: None (the origin for all) or ``(B,)`` cart targets ``p*``, one per problem,
    aligned with the first batch dimension of the solver's tensors.
    """

    state_dim = 4
    action_dim = 1

    def __init__(
        self,
        params: CartPoleParams | None = None,
        weights: SwingUpWeights | None = None,
        *,
        dt: float = 0.05,
        substeps: int = 1,
        target: Tensor | None = None,
    ) -> None:
        if dt <= 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.params = CartPoleParams() if params is None else params
        self.weights = SwingUpWeights() if weights is None else weights
        self.dt, self.substeps = float(dt), int(substeps)
        if target is not None and target.dim() != 1:
            raise ValueError(f"target must be (B,), got shape {tuple(target.shape)}")
        self.target = target
        self._step = rk4(self.dynamics, self.dt, self.substeps)

    def dynamics(self, x: Tensor, u: Tensor) -> Tensor:
        """xdot = f(x, u). x: (..., 4), u: (..., 1) -> (..., 4)."""
        return cartpole_dynamics(self.params, x, u)

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        """x: (B, ..., 4), u: (B, ..., 1) -> next state (B, ..., 4)."""
        return self._step(x, u)

    def _offset(self, p: Tensor) -> Tensor:
        """p - p*. p: (B, ...) cart positions -> (B, ...)."""
        if self.target is None:
            return p
        t = self.target.to(dtype=p.dtype, device=p.device)
        return p - t.view(-1, *([1] * (p.dim() - 1)))

    def state_cost(self, x: Tensor) -> Tensor:
        """The state terms of the cost. x: (B, ..., 4) -> (B, ...)."""
        w = self.weights
        return (w.w_p * self._offset(x[..., POS])**2 + w.w_theta * (1.0 - torch.cos(x[..., ANG]))
                + w.w_v * x[..., VEL]**2 + w.w_omega * x[..., ANG_VEL]**2)

    def reward(self, x: Tensor, u: Tensor) -> Tensor:
        """x: (B, ..., 4), u: (B, ..., 1) -> per-step reward (B, ...)."""
        return -(self.state_cost(x) + self.weights.c_u * u[..., 0]**2)

    def final_reward(self, x: Tensor) -> Tensor:
        """x: (B, ..., 4) -> terminal reward (B, ...)."""
        return -self.weights.final_weight * self.state_cost(x)

    def take(self, idx: Tensor) -> CartPoleSwingUp:
        """The problems of the batch rows idx: (b,) (:class:`rhddp.ddp.problem.Restrictable`)."""
        if self.target is None:
            return self
        return CartPoleSwingUp(self.params, self.weights, dt=self.dt, substeps=self.substeps,
                               target=self.target[idx])


def hanging(B: int, *, dtype: torch.dtype = torch.float64, device=None) -> Tensor:
    """(B, 4) the hanging rest state at the origin."""
    return torch.tensor(HANGING, dtype=dtype, device=device).expand(B, 4).clone()


def angle_error(theta: Tensor) -> Tensor:
    """|theta| wrapped to [0, pi]: the angle from the upright. theta: (...) -> (...)."""
    return torch.remainder(theta + math.pi, 2.0 * math.pi).sub(math.pi).abs()
