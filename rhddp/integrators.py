"""Integrators: turn continuous dynamics ``f(x, u)`` and a step ``dt`` into a discrete step.

The action is held constant over the step (zero-order hold). Shapes follow the package
convention: ``x: (..., n)``, ``u: (..., m)``, leading batch dimensions broadcast.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

Dynamics = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def rk4_step(f: Dynamics, x: torch.Tensor, u: torch.Tensor, dt: float) -> torch.Tensor:
    """One classical 4th-order Runge–Kutta step of ``xdot = f(x, u)``, ``u`` held constant."""
    k1 = f(x, u)
    k2 = f(x + (0.5 * dt) * k1, u)
    k3 = f(x + (0.5 * dt) * k2, u)
    k4 = f(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def euler_step(f: Dynamics, x: torch.Tensor, u: torch.Tensor, dt: float) -> torch.Tensor:
    """One explicit Euler step (first order; used in tests as a contrast to RK4)."""
    return x + dt * f(x, u)


def rk4(f: Dynamics, dt: float) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    """Return the discrete map ``F(x, u)``: one RK4 step of length ``dt``."""
    return lambda x, u: rk4_step(f, x, u, dt)


def euler(f: Dynamics, dt: float) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    """Return the discrete map ``F(x, u)``: one explicit Euler step of length ``dt``."""
    return lambda x, u: euler_step(f, x, u, dt)
