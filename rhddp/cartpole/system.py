"""The cart-pole as the method's :class:`rhddp.system.System` (docs/design.md §5).

What receding horizon, the trajectory library, its controller and the closed loop need of
the cart-pole beyond the swing-up :class:`~rhddp.cartpole.problem.CartPoleSwingUp`:

- the target is the cart's rail position ``p*`` (``k = 1``);
- the stored coordinates are ``z = [p − p*, θ, ṗ, θ̇]`` (``nz = 4``): the dynamics do not
  depend on ``p``, so the problem posed in ``z`` is the swing-up with its target at the
  origin, and a library point serves every target; ``θ`` is stored unwrapped and is
  2π-periodic (``period = [0, 2π, 0, 0]``);
- the distance to the target is ``sqrt((p − p*)² + angle_error(θ)²)``, 0 upright over it;
- divergence: a non-finite force or state, ``|F| > max_force``, ``|θ̇| > max_angular_velocity``
  (:class:`CartPoleBounds`, codes of :class:`rhddp.system.Divergence`); limits: the force
  clamp (:attr:`rhddp.settings.Limits.torque`); the cart-pole has no rate limit.

Shapes: ``x (..., 4)`` absolute, ``z (..., 4)`` stored, ``u (..., 1)``, targets ``(..., 1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from rhddp.cartpole.model import ANG, ANG_VEL, POS, VEL, CartPoleParams
from rhddp.cartpole.problem import CartPoleSwingUp, SwingUpWeights, angle_error
from rhddp.controller import apply_limits
from rhddp.settings import Limits
from rhddp.system import Divergence

#: The stored state's periods: the pole angle θ is 2π-periodic.
PERIOD = (0.0, 2 * math.pi, 0.0, 0.0)


@dataclass(frozen=True, kw_only=True)
class CartPoleBounds:
    """A cart-pole has diverged when its force or pole rate exceeds these (or is not finite)."""

    max_force: float = 100.0
    max_angular_velocity: float = 50.0


class CartPoleCoordinates:
    """The cart-pole's stored coordinates (module docstring) as
    :class:`rhddp.system.StoredCoordinates`."""

    stored_dim = 4
    target_dim = 1
    rates = None

    def __init__(self, system: CartPoleSystem) -> None:
        self.system = system
        self.period = torch.tensor(PERIOD, dtype=system.dtype)

    def to_stored(self, x: Tensor, target: Tensor) -> Tensor:
        """``[p − p*, θ, ṗ, θ̇]`` of ``x (..., 4)``, ``target (..., 1)``."""
        return torch.cat((x[..., POS:POS + 1] - target, x[..., ANG:]), -1)

    def distance(self, z: Tensor) -> Tensor:
        return torch.sqrt(z[..., POS] ** 2 + angle_error(z[..., ANG]) ** 2)

    def problem(self, settings: Any = None) -> CartPoleSwingUp:
        """The swing-up in stored coordinates (its target the origin); the receding settings'
        ``cx, cu`` are the swimmer's and play no part (the weights are the system's)."""
        s = self.system
        return CartPoleSwingUp(s.params, s.weights, dt=s.dt, substeps=s.substeps)

    def metadata(self, settings: Any = None) -> dict[str, Any]:
        s = self.system
        p, w = s.params, s.weights
        return {"system": "cartpole", "period": list(PERIOD), "dt": s.dt,
                "substeps": s.substeps, "m_c": p.m_c, "m_p": p.m_p, "l": p.l, "g": p.g,
                "b_c": p.b_c, "b_p": p.b_p, "w_p": w.w_p, "w_theta": w.w_theta, "w_v": w.w_v,
                "w_omega": w.w_omega, "c_u": w.c_u, "final_weight": w.final_weight}


class CartPoleSystem:
    """A cart-pole plant as a :class:`rhddp.system.System` (module docstring).

    params: the physics; weights: the swing-up reward; dt: control period (s); substeps: RK4
    steps per period; dtype: of states and actions.
    """

    state_dim = 4
    action_dim = 1

    def __init__(self, params: CartPoleParams | None = None,
                 weights: SwingUpWeights | None = None, *, dt: float = 0.05,
                 substeps: int = 1, dtype: torch.dtype = torch.float64) -> None:
        self.params = CartPoleParams() if params is None else params
        self.weights = SwingUpWeights() if weights is None else weights
        self.dt, self.substeps, self.dtype = float(dt), int(substeps), dtype
        self._plant = CartPoleSwingUp(self.params, self.weights, dt=self.dt,
                                      substeps=self.substeps)
        self.coordinates = CartPoleCoordinates(self)

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        return self._plant.step(x, u)

    def check_state(self, x: Tensor, name: str = "x") -> Tensor:
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
        if x.dtype != self.dtype:
            raise TypeError(f"{name} has dtype {x.dtype}, but the cart-pole uses {self.dtype}")
        if x.ndim == 0 or x.shape[-1] != self.state_dim:
            raise ValueError(f"{name} must have shape (..., 4), got {tuple(x.shape)}")
        if not bool(torch.isfinite(x).all()):
            raise ValueError(f"{name} contains NaN or inf values")
        return x

    def reward(self, x: Tensor, u: Tensor, target: Tensor, cx: float = 0.0,
               cu: float = 0.0) -> Tensor:
        """The swing-up reward of ``x (B, 4)``, ``u (B, 1)`` toward ``target (B, 1)`` (the
        weights are the system's; ``cx, cu`` play no part)."""
        return self._plant.reward(self.coordinates.to_stored(x, target), u)

    def marker(self, x: Tensor) -> Tensor:
        """The cart's position ``(..., 1)``."""
        return x[..., POS:POS + 1]

    def speed(self, x: Tensor) -> Tensor:
        """The cart's speed ``(...,)``."""
        return x[..., VEL].abs()

    def divergence(self, u: Tensor, x_next: Tensor | None = None,
                   bounds: CartPoleBounds | None = None) -> Tensor:
        """Codes of :class:`rhddp.system.Divergence` in this order: a non-finite force, a
        force beyond ``max_force``, a non-finite next state, a pole rate beyond
        ``max_angular_velocity``."""
        b = CartPoleBounds() if bounds is None else bounds
        code = torch.zeros(u.shape[:-1], dtype=torch.long)
        code = torch.where((u.abs() > b.max_force).any(-1), int(Divergence.TORQUE), code)
        code = torch.where(~torch.isfinite(u).all(-1), int(Divergence.NON_FINITE), code)
        if x_next is None:
            return code
        late = torch.zeros_like(code)
        late = torch.where(x_next[..., ANG_VEL].abs() > b.max_angular_velocity,
                           int(Divergence.ANGULAR_VELOCITY), late)
        late = torch.where(~torch.isfinite(x_next).all(-1), int(Divergence.NON_FINITE), late)
        return torch.where(code != 0, code, late)

    def apply_limits(self, u: Tensor, z: Tensor, limits: Limits | None) -> Tensor:
        return apply_limits(u, z, limits, None)

