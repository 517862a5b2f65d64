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


def rk4_substeps(f: Dynamics, x: torch.Tensor, u: torch.Tensor, dt: float,
                 substeps: int = 1) -> torch.Tensor:
    """A step of length ``dt`` as ``substeps`` classical RK4 steps of ``dt / substeps`` each,
    ``u`` held constant over all of them; ``substeps = 1`` is :func:`rk4_step` exactly."""
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
    h = dt / substeps
    for _ in range(substeps):
        x = rk4_step(f, x, u, h)
    return x


def euler_step(f: Dynamics, x: torch.Tensor, u: torch.Tensor, dt: float) -> torch.Tensor:
    """One explicit Euler step (first order; used in tests as a contrast to RK4)."""
    return x + dt * f(x, u)


def rk4(f: Dynamics, dt: float, substeps: int = 1
        ) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    """Return the discrete map ``F(x, u)``: a step of length ``dt`` in ``substeps`` RK4 steps
    (:func:`rk4_substeps`; one RK4 step by default)."""
    if substeps == 1:
        return lambda x, u: rk4_step(f, x, u, dt)
    return lambda x, u: rk4_substeps(f, x, u, dt, substeps)


def euler(f: Dynamics, dt: float) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    """Return the discrete map ``F(x, u)``: one explicit Euler step of length ``dt``."""
    return lambda x, u: euler_step(f, x, u, dt)
