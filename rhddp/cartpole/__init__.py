"""The cart-pole swing-up, a second system for the method (docs/design.md §1).

:mod:`rhddp.cartpole.model` holds the physics (parameters, continuous dynamics, energy),
:mod:`rhddp.cartpole.problem` the swing-up task as a :class:`rhddp.ddp.problem.Problem`,
:mod:`rhddp.cartpole.system` the cart-pole as the method's :class:`rhddp.system.System`
(:class:`~rhddp.cartpole.system.CartPoleSystem`, imported from that module: this package
does not re-export it).
"""

from rhddp.cartpole.model import CartPoleParams, cartpole_dynamics, cartpole_energy
from rhddp.cartpole.problem import CartPoleSwingUp, SwingUpWeights, angle_error, hanging

__all__ = [
    "CartPoleParams",
    "CartPoleSwingUp",
    "SwingUpWeights",
    "angle_error",
    "cartpole_dynamics",
    "cartpole_energy",
    "hanging",
]
