"""What the method needs from a plant: the :class:`System` protocol (docs/design.md §1, §5).

The DDP solver needs only a :class:`rhddp.ddp.problem.Problem`. The floors above it, receding
horizon (:mod:`rhddp.receding`, :mod:`rhddp.mpc`), the trajectory library
(:mod:`rhddp.library`), its controller (:mod:`rhddp.controller`) and the closed-loop runner
(:mod:`rhddp.simulate`), need a little more: a plant to step in absolute states, and the
*stored coordinates* in which the problems are posed and the library keeps its points (for
the swimmer, its internal coordinates, docs/design.md §3). Those are :class:`StoredCoordinates`:
how an absolute state and a target map to a stored state ``z``, which stored dimensions are
periodic and with what period, how far ``z`` is from its target, and the DDP problem posed in
``z``. Nothing here imports a particular system; the swimmer provides its own
(:mod:`rhddp.swimmer.system`), and so does the cart-pole (:mod:`rhddp.cartpole.system`).

Shapes: ``x (..., n)`` absolute states, ``u (..., m)`` actions, ``target (..., k)`` targets,
``z (..., nz)`` stored states; rewards are maximized.

A plant that is not itself a :class:`System` (:class:`rhddp.swimmer.Swimmer`) is turned into
one by the adapter its package registers (:func:`register_adapter`, :func:`as_system`), so that
``receding_horizon(swimmer, ...)`` keeps taking the swimmer itself.
"""

from __future__ import annotations

import enum
import importlib
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:  # no torch import here: rhddp.swimmer's package registers its adapter
    import torch
    from torch import Tensor

    from rhddp.ddp.problem import Problem


class Divergence(enum.IntEnum):
    """Why a simulated plant was stopped (0: it was not); the codes of
    :meth:`System.divergence`."""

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

#: Per action ``j`` the stored columns ``(a_j, b_j)`` of the rate it drives,
#: ``w_j = z[a_j] − z[b_j]``, signed so that action ``j`` does work ``−u_j w_j`` (the swimmer:
#: joint ``j``'s relative angular velocity ``θ̇_{j+1} − θ̇_j``). The rate limit
#: (:attr:`rhddp.settings.Limits.angular_velocity`) zeroes an action that would speed up a
#: rate already beyond the limit (:func:`rhddp.controller.apply_limits`).
Rates = tuple[tuple[int, int], ...]


@runtime_checkable
class StoredCoordinates(Protocol):
    """The coordinates the method works in: problems are posed and libraries store points in
    them (docs/design.md §5).

    stored_dim: ``nz``; target_dim: ``k``, the size of one target; period: ``(nz,)`` period
    of each stored dimension, 0 where it is not periodic; rates: :data:`Rates` for the rate
    limit, or None where the system has none.
    """

    stored_dim: int
    target_dim: int
    period: Tensor
    rates: Rates | None

    def to_stored(self, x: Tensor, target: Tensor) -> Tensor:
        """``x (..., n)`` and ``target (..., k)`` -> ``z (..., nz)`` (no validation)."""
        ...

    def distance(self, z: Tensor) -> Tensor:
        """``z (..., nz)`` -> ``(...,)`` distance to the target (the stationary-plan rule of
        :func:`rhddp.receding.stationary`)."""
        ...

    def problem(self, settings: Any) -> Problem:
        """The DDP problem in stored coordinates for :class:`rhddp.settings.RecedingSettings`
        ``settings`` (its state is ``z``, which already holds the target)."""
        ...

    def metadata(self, settings: Any) -> dict[str, Any]:
        """What a library built with ``settings`` depends on (JSON-ready; for another system
        than the swimmer it must hold ``period`` and may hold ``rates``,
        :mod:`rhddp.library`)."""
        ...


@runtime_checkable
class System(Protocol):
    """A plant the method controls (module docstring).

    state_dim ``n``, action_dim ``m``, dtype, dt: the control period (s); coordinates: its
    :class:`StoredCoordinates`.
    """

    state_dim: int
    action_dim: int
    dtype: torch.dtype
    dt: float
    coordinates: StoredCoordinates

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        """One control period of the plant: ``x (B, n)``, ``u (B, m)`` -> ``(B, n)``."""
        ...

    def check_state(self, x: Tensor, name: str = "x") -> Tensor:
        """Raise TypeError / ValueError, naming ``name``, unless ``x (..., n)`` is a finite
        state of this system's dtype; return it."""
        ...

    def reward(self, x: Tensor, u: Tensor, target: Tensor, cx: float, cu: float) -> Tensor:
        """Per-step reward ``(B,)`` of ``x (B, n)``, ``u (B, m)`` toward ``target (B, k)``
        (the closed loop's record; ``cx, cu`` the reward weights)."""
        ...

    def marker(self, x: Tensor) -> Tensor:
        """``x (..., n)`` -> ``(..., k)`` the point brought to the target (the swimmer's nose,
        the cart's position)."""
        ...

    def divergence(self, u: Tensor, x_next: Tensor | None = None,
                   bounds: Any = None) -> Tensor:
        """:class:`Divergence` codes ``(...,)`` int64 (0: none) of steps with actions
        ``u (..., m)`` to ``x_next (..., n)`` (None: only whether the step may be taken);
        ``bounds``: the system's (None: its defaults)."""
        ...

    def apply_limits(self, u: Tensor, z: Tensor, limits: Any) -> Tensor:
        """:class:`rhddp.settings.Limits` applied to ``u (..., m)`` at ``z (..., nz)``."""
        ...


@runtime_checkable
class Speed(Protocol):
    """Optional: the plant's speed, the closed loop's ``final_speed`` metric."""

    def speed(self, x: Tensor) -> Tensor:
        """``x (..., n)`` -> ``(...,)`` speed (the swimmer's centre of mass's, m/s)."""
        ...


#: "module.QualName" of a plant class -> "module:callable" making its System.
_ADAPTERS: dict[str, str] = {}


def register_adapter(plant_class: str, adapter: str) -> None:
    """Make :func:`as_system` turn instances of the class ``plant_class`` (``"module.Name"``)
    into a :class:`System` by ``adapter`` (``"module:callable"``, imported on first use)."""
    _ADAPTERS[plant_class] = adapter


def as_system(plant: Any) -> System:
    """``plant`` itself if it is a :class:`System`, else the System its registered adapter
    makes (:func:`register_adapter`); TypeError when there is none."""
    if isinstance(plant, System):
        return plant
    for cls in type(plant).__mro__:
        adapter = _ADAPTERS.get(f"{cls.__module__}.{cls.__qualname__}")
        if adapter is not None:
            module, name = adapter.split(":")
            make = importlib.import_module(module)
            for part in name.split("."):
                make = getattr(make, part)
            return make(plant)
    raise TypeError(f"{type(plant).__name__} is not a rhddp.system.System (no state_dim, "
                    f"action_dim, dtype, dt, coordinates, step, ...) and has no registered "
                    f"adapter")
