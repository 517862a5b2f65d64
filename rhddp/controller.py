"""Controllers on internal states: the library's nearest-neighbour controller, limits
(docs/design.md §5).

A controller maps a batch of internal states ``z: (B, nz)`` to a :class:`Control` with the
torques ``u: (B, m)`` and, for library controllers, the index of the nearest stored point.
The online receding-horizon controller (MPC) lives in :mod:`rhddp.receding`
(:class:`rhddp.receding.MPCController`) and has the same interface.

The library controller searches with the relative angles wrapped to ``(−π, π]`` and, by
default (``metric="folded"``), feeds the policy each wrapped angle difference folded back to 0
at half a turn (continuous in the state; the same as the wrapped one within
``FOLD_FROM · π``); ``"wrapped"``: the wrapped difference itself in the policy too; ``"raw"``:
the paper's plain differences everywhere (:mod:`rhddp.library`, docs/design.md §5).

Limits (paper §3.4's footnote: bounded torques make viscous dissipation a Lyapunov function;
limiting angular velocities guarantees non-divergence):

- ``torque``: every ``|τ_j|`` is clipped to the limit.
- ``angular_velocity``: at a joint whose relative angular velocity ``θ̂̇_j = θ̇_{j+1} − θ̇_j``
  exceeds the limit in magnitude, a torque that would speed it up further is set to zero.
  Joint ``j``'s torque does work ``−τ_j θ̂̇_j``, so beyond the limit the torques can only take
  energy out of the shape motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

from rhddp.library import DEFAULT_METRIC, TrajectoryLibrary, check_metric
from rhddp.settings import Limits
from rhddp.swimmer.coordinates import internal_slices


@dataclass
class Control:
    """A controller's output: ``u (B, m)`` and the nearest library index ``(B,)`` (−1 if none)."""

    u: torch.Tensor
    index: torch.Tensor


class Controller(Protocol):
    def __call__(self, z: torch.Tensor) -> Control: ...


def apply_limits(u: torch.Tensor, z: torch.Tensor, limits: Limits | None, n_links: int):
    """Apply :class:`Limits` to torques ``u (..., m)`` at internal states ``z (..., 2d+3)``."""
    if limits is None or not limits.active:
        return u
    if limits.angular_velocity is not None:
        w = z[..., internal_slices(n_links)["ANGVEL"]]
        rel = w[..., 1:] - w[..., :-1]
        pumping = (rel.abs() > limits.angular_velocity) & (u * rel < 0)
        u = torch.where(pumping, torch.zeros_like(u), u)
    if limits.torque is not None:
        u = u.clamp(-limits.torque, limits.torque)
    return u


class LibraryController:
    """``u = u_j + K_j (z − z_j)`` for the nearest stored point ``j``, batched over swimmers.

    Args:
        library: the trajectory library.
        limits: optional torque / angular-velocity limits.
        method: nearest-neighbour search, see :meth:`TrajectoryLibrary.nearest`.
        metric: ``"folded"`` (default: the search of ``"wrapped"``, ``z − z_j`` folded at
            half a turn), ``"wrapped"`` (relative angles modulo 2π in the search and in
            ``z − z_j``) or ``"raw"`` (the paper's plain differences), see
            :mod:`rhddp.library`; the library's ``scale`` weights each.
        k: 1, the nearest point; ``k > 1``: the point of highest predicted value among the
            ``k`` nearest (:meth:`TrajectoryLibrary.nearest`).
    """

    def __init__(
        self, library: TrajectoryLibrary, limits: Limits | None = None, method: str = "auto",
        *, metric: str = DEFAULT_METRIC, k: int = 1,
    ) -> None:
        check_metric(metric, k)
        self.library = library
        self.limits = limits
        self.method = method
        self.metric = metric
        self.k = int(k)

    def __call__(self, z: torch.Tensor) -> Control:
        lib = self.library
        z = z.to(lib.z.dtype)
        j = lib.nearest(z, method=self.method, metric=self.metric, k=self.k)
        dz = lib.difference(z, j, self.metric)
        u = lib.u[j] + (lib.K[j] @ dz[..., None])[..., 0]
        return Control(u=apply_limits(u, z, self.limits, lib.n_links), index=j)
