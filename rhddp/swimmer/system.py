"""The swimmer as the method's :class:`rhddp.system.System` (docs/design.md §3, §5).

Its stored coordinates are the internal coordinates (:mod:`rhddp.swimmer.coordinates`,
dimension ``2d + 3``): the target offset in the nose frame first, so that the distance to the
target is ``|z[:2]|``; the relative angles ``REL_ANG`` are 2π-periodic; the rate limit acts on
the joints' relative angular velocities. The problem posed in them is
:class:`rhddp.swimmer.task.SwimmerTask` with ``coordinates="internal"``.

:func:`rhddp.system.as_system` makes a :class:`SwimmerSystem` of a
:class:`rhddp.swimmer.Swimmer` (the adapter :mod:`rhddp.swimmer` registers), so the method's
functions take the swimmer itself: ``receding_horizon(swimmer, x0, targets, settings)``.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from rhddp.controller import apply_limits as _apply_limits
from rhddp.library import angle_period, swimmer_rates
from rhddp.settings import Limits
from rhddp.swimmer.coordinates import internal_dim, to_internal
from rhddp.swimmer.divergence import check_divergence
from rhddp.swimmer.params import DivergenceBounds
from rhddp.swimmer.reward import swimmer_reward


def swimmer_metadata(swimmer, *, cx: float, cu: float) -> dict[str, Any]:
    """The parameters a library depends on: swimmer geometry, drag, dt, reward weights."""
    return {
        "n_links": swimmer.n_links,
        "link_length": [float(v) for v in swimmer.link_length],
        "link_mass": [float(v) for v in swimmer.link_mass],
        "kn": swimmer.kn,
        "kt": swimmer.kt,
        "dt": swimmer.dt,
        "substeps": swimmer.substeps,
        "cx": float(cx),
        "cu": float(cu),
    }


def apply_limits(u: Tensor, z: Tensor, limits: Limits | None, n_links: int) -> Tensor:
    """:class:`Limits` on torques ``u (..., d−1)`` at internal states ``z (..., 2d+3)`` of a
    ``n_links``-link swimmer (:func:`rhddp.controller.apply_limits` with its joint rates)."""
    return _apply_limits(u, z, limits, swimmer_rates(n_links))


class SwimmerCoordinates:
    """The swimmer's internal coordinates as :class:`rhddp.system.StoredCoordinates`."""

    target_dim = 2

    def __init__(self, swimmer) -> None:
        self.swimmer = swimmer
        self.stored_dim = internal_dim(swimmer.n_links)
        self.period = angle_period(swimmer.n_links, swimmer.dtype)
        self.rates = swimmer_rates(swimmer.n_links)

    def to_stored(self, x: Tensor, target: Tensor) -> Tensor:
        return to_internal(self.swimmer, x, target, check=False)

    def distance(self, z: Tensor) -> Tensor:
        """Nose-to-target distances ``(...,)`` of internal states ``z (..., nz)``."""
        return torch.linalg.vector_norm(z[..., :2], dim=-1)

    def problem(self, settings):
        from rhddp.swimmer.task import SwimmerTask

        return SwimmerTask(self.swimmer, cx=settings.cx, cu=settings.cu,
                           coordinates="internal", reward=settings.reward_form)

    def metadata(self, settings) -> dict[str, Any]:
        return swimmer_metadata(self.swimmer, cx=settings.cx, cu=settings.cu)


class SwimmerSystem:
    """A :class:`rhddp.swimmer.Swimmer` as a :class:`rhddp.system.System` (module docstring).

    ``swimmer``: the plant; steps and checks are the swimmer's own, without re-validation.
    """

    def __init__(self, swimmer) -> None:
        self.swimmer = swimmer
        self.state_dim = swimmer.state_dim
        self.action_dim = swimmer.action_dim
        self.dtype = swimmer.dtype
        self.dt = swimmer.dt
        self.coordinates = SwimmerCoordinates(swimmer)

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        return self.swimmer.step(x, u, check=False)

    def check_state(self, x: Tensor, name: str = "x") -> Tensor:
        return self.swimmer.check_state(x, name)

    def reward(self, x: Tensor, u: Tensor, target: Tensor, cx: float, cu: float) -> Tensor:
        return swimmer_reward(self.swimmer, x, u, target, cx, cu)

    def marker(self, x: Tensor) -> Tensor:
        return self.swimmer.nose(x)

    def speed(self, x: Tensor) -> Tensor:
        """The centre of mass's speed ``(...,)`` of ``x (..., n)``."""
        return torch.linalg.vector_norm(x[..., self.swimmer.VEL], dim=-1)

    def divergence(self, u: Tensor, x_next: Tensor | None = None,
                   bounds: DivergenceBounds | None = None) -> Tensor:
        return check_divergence(self.swimmer, u, x_next, bounds)

    def apply_limits(self, u: Tensor, z: Tensor, limits: Limits | None) -> Tensor:
        return _apply_limits(u, z, limits, self.coordinates.rates)
