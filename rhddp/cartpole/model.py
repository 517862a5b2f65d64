"""The cart-pole: a cart on a rail with a pole hinged on it, swung up by a horizontal force.

A second system for the method (docs/design.md §1: the solver, the receding horizon and the
library are written against :class:`rhddp.ddp.problem.Problem`; the swimmer is one example).

Notation: ``n = 4`` states, ``m = 1`` action, batch dimensions leading. The state is

    x = [p, theta, pdot, thetadot]     (..., 4)

with ``p`` the cart's position on the rail and ``theta`` the pole's angle from the upright,
counter-clockwise: ``theta = 0`` is the pole up (an unstable equilibrium), ``theta = pi``
hanging down (a stable one). The pole is a massless rod of length ``l`` with a point mass
``m_p`` at its tip (at ``(p - l sin theta, l cos theta)``); the cart has mass ``m_c``. The
action ``u = [F]`` is the force on the cart along the rail. Optional viscous friction acts
on the cart (``b_c pdot``) and at the hinge (``b_p thetadot``).

Lagrangian ``L = T - V`` with

    T = 1/2 (m_c + m_p) pdot^2 - m_p l pdot thetadot cos(theta) + 1/2 m_p l^2 thetadot^2,
    V = m_p g l cos(theta),

gives the equations of motion (:func:`cartpole_dynamics`)

    (m_c + m_p) pddot - m_p l cos(theta) thetaddot = F - b_c pdot - m_p l sin(theta) thetadot^2
    -m_p l cos(theta) pddot + m_p l^2 thetaddot    = m_p g l sin(theta) - b_p thetadot,

whose 2x2 mass matrix has determinant ``m_p l^2 (m_c + m_p sin^2 theta) > 0``. Without force
and friction the energy ``T + V`` (:func:`cartpole_energy`) is conserved.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

#: Named slices of the state.
POS, ANG, VEL, ANG_VEL = 0, 1, 2, 3


@dataclass(frozen=True, kw_only=True)
class CartPoleParams:
    """Physical constants (SI units).

    m_c: cart mass; m_p: pole-tip mass; l: pole length; g: gravity; b_c: viscous friction of
    the cart on the rail; b_p: viscous friction at the hinge.
    """

    m_c: float = 1.0
    m_p: float = 0.3
    l: float = 0.5  # noqa: E741 - the pole length's usual symbol
    g: float = 9.81
    b_c: float = 0.0
    b_p: float = 0.0

    def __post_init__(self) -> None:
        if not (self.m_c > 0 and self.m_p > 0 and self.l > 0):
            raise ValueError(f"masses and length must be > 0, got {self}")
        if self.b_c < 0 or self.b_p < 0:
            raise ValueError(f"friction coefficients must be >= 0, got {self}")


def cartpole_dynamics(params: CartPoleParams, x: Tensor, u: Tensor) -> Tensor:
    """Continuous dynamics ``xdot = f(x, u)`` (module docstring's equations solved for the
    accelerations by Cramer's rule). x: (..., 4), u: (..., 1) -> xdot (..., 4)."""
    P = params
    theta, pdot, thetadot = x[..., ANG], x[..., VEL], x[..., ANG_VEL]
    s, c = torch.sin(theta), torch.cos(theta)
    a = P.m_p * P.l
    # right-hand sides of the two equations of motion
    f1 = u[..., 0] - P.b_c * pdot - a * s * thetadot**2
    f2 = a * P.g * s - P.b_p * thetadot
    den = P.m_c + P.m_p * s**2  # det / (m_p l^2)
    pddot = (f1 + c * f2 / P.l) / den
    thetaddot = (c * f1 / P.l + (P.m_c + P.m_p) * f2 / (a * P.l)) / den
    return torch.stack([pdot, thetadot, pddot, thetaddot], -1)


def cartpole_energy(params: CartPoleParams, x: Tensor) -> Tensor:
    """Total energy ``T + V``. x: (..., 4) -> (...)."""
    P = params
    theta, pdot, thetadot = x[..., ANG], x[..., VEL], x[..., ANG_VEL]
    T = (0.5 * (P.m_c + P.m_p) * pdot**2 - P.m_p * P.l * pdot * thetadot * torch.cos(theta)
         + 0.5 * P.m_p * P.l**2 * thetadot**2)
    return T + P.m_p * P.g * P.l * torch.cos(theta)
