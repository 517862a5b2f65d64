"""When a simulated swimmer has diverged, and why: the one check that the closed-loop runner
(:func:`rhddp.simulate.simulate`), the environments (:mod:`rhddp.envs.core`) and the
interaction app (:func:`rhddp.interact.check_step`) share (docs/design.md §5).

Shapes: torques ``u (..., m)``, next states ``x_next (..., n)`` (absolute) -> codes ``(...,)``.
"""

from __future__ import annotations

import enum

import numpy as np
import torch

from rhddp.swimmer.params import DivergenceBounds


class Divergence(enum.IntEnum):
    """Why a swimmer was stopped (0: it was not)."""

    NONE = 0
    NON_FINITE = 1
    TORQUE = 2
    ANGULAR_VELOCITY = 3
    ENERGY = 4

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    Divergence.NONE: "",
    Divergence.NON_FINITE: "non-finite state or torque",
    Divergence.TORQUE: "torque beyond the divergence bound",
    Divergence.ANGULAR_VELOCITY: "angular velocity beyond the divergence bound",
    Divergence.ENERGY: "kinetic energy beyond the divergence bound",
}


def check_divergence(
    swimmer,
    u: torch.Tensor,
    x_next: torch.Tensor | None = None,
    bounds: DivergenceBounds | None = None,
) -> torch.Tensor:
    """:class:`Divergence` codes ``(...,)`` (int64) of steps with torques ``u (..., m)`` to the
    states ``x_next (..., n)``.

    The checks, in order of precedence (a step's code is the first that applies):

    1. ``NON_FINITE``: a torque is NaN or infinite;
    2. ``TORQUE``: some ``|τ_j| > bounds.max_torque``;
    3. ``NON_FINITE``: the next state is not finite;
    4. ``ANGULAR_VELOCITY``: some ``|θ̇_i| > bounds.max_angular_velocity`` in the next state;
    5. ``ENERGY``: the next state's kinetic energy exceeds ``bounds.max_energy``.

    With ``x_next`` None only checks 1-2 run: whether the step may be taken at all.

    Args:
        swimmer: the plant (:class:`rhddp.swimmer.Swimmer`).
        bounds: default :class:`DivergenceBounds`.
    """
    bounds = DivergenceBounds() if bounds is None else bounds
    # numpy, not torch: for the environments' one-swimmer steps a dozen tiny torch operations
    # would cost more than the RK4 step itself
    u_ = _numpy(u)
    checks = [
        (~np.isfinite(u_).all(-1), Divergence.NON_FINITE),
        (np.abs(u_).max(-1) > bounds.max_torque, Divergence.TORQUE),
    ]
    if x_next is not None:
        x_ = _numpy(x_next)
        energy = _numpy(swimmer.kinetic_energy(x_next))
        checks += [
            (~np.isfinite(x_).all(-1), Divergence.NON_FINITE),
            (np.abs(x_[..., swimmer.ANGVEL]).max(-1) > bounds.max_angular_velocity,
             Divergence.ANGULAR_VELOCITY),
            (energy > bounds.max_energy, Divergence.ENERGY),
        ]
    reason = np.zeros(np.broadcast_shapes(*(f.shape for f, _ in checks)), dtype=np.int64)
    for failed, why in reversed(checks):  # the first check that fails wins
        reason = np.where(failed, int(why), reason)
    return torch.from_numpy(reason)


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy()
