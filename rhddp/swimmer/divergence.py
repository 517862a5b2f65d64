"""When a simulated swimmer has diverged, and why: the one check that the closed-loop runner
(:func:`rhddp.simulate.simulate`), the environments (:mod:`rhddp.envs.core`) and the
interaction app (:func:`rhddp.interact.check_step`) share (docs/design.md §5).

Shapes: torques ``u (..., m)``, next states ``x_next (..., n)`` (absolute) -> codes ``(...,)``.

The rules are written once, as compiled (numba) loops over rows (:func:`torque_code`,
:func:`torque_codes`, :func:`state_codes`); :func:`check_divergence` is their torch-facing
entry, and the environments' compiled step calls the same functions on its numpy arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch

from rhddp.swimmer.params import DivergenceBounds
from rhddp.system import Divergence  # noqa: F401 (re-exported: its home is the method's side)

# the codes as plain ints, for the compiled functions
NONE, NON_FINITE, TORQUE = int(Divergence.NONE), int(Divergence.NON_FINITE), int(Divergence.TORQUE)
ANGULAR_VELOCITY, ENERGY = int(Divergence.ANGULAR_VELOCITY), int(Divergence.ENERGY)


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

    With ``x_next`` None only checks 1-2 run: whether the step may be taken at all. Checks 1-2
    are :func:`torque_codes`, checks 3-5 :func:`state_codes`; values are compared in float64.

    Args:
        swimmer: the plant (:class:`rhddp.swimmer.Swimmer`).
        bounds: default :class:`DivergenceBounds`.
    """
    bounds = DivergenceBounds() if bounds is None else bounds
    # numpy and compiled loops, not torch: for the one-swimmer steps of the interaction app a
    # dozen tiny torch operations would cost more than the RK4 step itself
    u_ = _numpy(u)
    batch = u_.shape[:-1]
    if x_next is not None:
        x_ = _numpy(x_next)
        energy = _numpy(swimmer.kinetic_energy(x_next))
        batch = np.broadcast_shapes(batch, x_.shape[:-1], energy.shape)
    reason = np.empty(math.prod(batch), dtype=np.int64)
    torque_codes(_rows(u_, batch), float(bounds.max_torque), reason)
    if x_next is not None:
        state_codes(_rows(x_, batch), _rows(energy[..., None], batch)[:, 0],
                    swimmer.ANGVEL.start, float(bounds.max_angular_velocity),
                    float(bounds.max_energy), reason)
    return torch.from_numpy(reason.reshape(batch))


@numba.njit(cache=True, nogil=True, inline="always")
def torque_code(u, max_torque):
    """Checks 1-2 of :func:`check_divergence` for one row of torques ``u (m,)``: its code."""
    big = False
    for v in u:
        if not math.isfinite(v):
            return NON_FINITE
        big |= abs(v) > max_torque
    return TORQUE if big else NONE


@numba.njit(cache=True, nogil=True)
def torque_codes(u, max_torque, reason):
    """:func:`torque_code` of each row of ``u (B, m)`` into ``reason (B,)``."""
    for b in range(u.shape[0]):
        reason[b] = torque_code(u[b], max_torque)


@numba.njit(cache=True, nogil=True)
def state_codes(x_next, energy, angvel, max_angular_velocity, max_energy, reason):
    """Checks 3-5 of :func:`check_divergence` for the rows of ``reason (B,)`` still 0 (checks
    1-2 outrank them): next states ``x_next (B, n)`` with their angular velocities from column
    ``angvel`` on, kinetic energies ``energy (B,)``."""
    for b in range(x_next.shape[0]):
        if reason[b] != NONE:
            continue
        finite = True
        w_max = 0.0
        for i in range(x_next.shape[1]):
            v = x_next[b, i]
            finite &= math.isfinite(v)
            if i >= angvel:
                w_max = max(w_max, abs(v))
        if not finite:
            reason[b] = NON_FINITE
        elif w_max > max_angular_velocity:
            reason[b] = ANGULAR_VELOCITY
        elif energy[b] > max_energy:
            reason[b] = ENERGY


def _rows(a: np.ndarray, batch: tuple[int, ...]) -> np.ndarray:
    """``a (..., k)`` broadcast to ``(*batch, k)`` as float64 rows ``(prod(batch), k)``."""
    a = np.broadcast_to(a, (*batch, a.shape[-1]))
    return np.ascontiguousarray(a.reshape(-1, a.shape[-1]), dtype=np.float64)


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy()

