"""Controllers on stored states: the library's nearest-neighbour controller, limits
(docs/design.md §5).

A controller maps a batch of stored states ``z: (B, nz)`` (the swimmer's internal
coordinates, :mod:`rhddp.system`) to a :class:`Control` with the actions ``u: (B, m)`` and,
for library controllers, the index of the nearest stored point. The online receding-horizon
controller (MPC) lives in :mod:`rhddp.mpc` (:class:`rhddp.mpc.MPCController`) and has the
same interface.

The library controller searches with the periodic coordinates (the swimmer's relative
angles) wrapped to half a period and, by default (``metric="folded"``), feeds the policy each
wrapped difference folded back to 0 at half a period (continuous in the state; the same as
the wrapped one within ``FOLD_FROM`` of a half period); ``"wrapped"``: the wrapped difference
itself in the policy too; ``"raw"``: the paper's plain differences everywhere
(:mod:`rhddp.library`, docs/design.md §5).

Limits (paper §3.4's footnote: bounded torques make viscous dissipation a Lyapunov function;
limiting angular velocities guarantees non-divergence):

- ``torque``: every ``|u_j|`` is clipped to the limit.
- ``angular_velocity``: where the rate ``w_j`` that action ``j`` drives (:data:`rhddp.system.
  Rates`; the swimmer's relative angular velocity ``θ̂̇_j = θ̇_{j+1} − θ̇_j``) exceeds the limit
  in magnitude, an action that would speed it up further is set to zero. Action ``j`` does
  work ``−u_j w_j``, so beyond the limit the actions can only take energy out of that motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

from rhddp.library import (
    DEFAULT_METRIC,
    FOLD_FROM,
    FOLDS,
    GAIN_CAP,
    TrajectoryLibrary,
    check_fold,
    check_gain_cap,
    check_metric,
)
from rhddp.settings import Limits
from rhddp.system import Rates


@dataclass
class Control:
    """A controller's output: ``u (B, m)`` and the nearest library index ``(B,)`` (−1 if none)."""

    u: torch.Tensor
    index: torch.Tensor


class Controller(Protocol):
    def __call__(self, z: torch.Tensor) -> Control: ...


def apply_limits(u: torch.Tensor, z: torch.Tensor, limits: Limits | None,
                 rates: Rates | None):
    """Apply :class:`Limits` to actions ``u (..., m)`` at stored states ``z (..., nz)``;
    ``rates``: the :data:`rhddp.system.Rates` of the rate limit (None: a system without one,
    where ``limits.angular_velocity`` is a ValueError)."""
    if limits is None or not limits.active:
        return u
    if limits.angular_velocity is not None:
        if rates is None:
            raise ValueError("an angular-velocity limit needs the system's rates "
                             "(rhddp.system.Rates); this one has none")
        a = [r[0] for r in rates]
        b = [r[1] for r in rates]
        rel = z[..., a] - z[..., b]
        pumping = (rel.abs() > limits.angular_velocity) & (u * rel < 0)
        u = torch.where(pumping, torch.zeros_like(u), u)
    if limits.torque is not None:
        u = u.clamp(-limits.torque, limits.torque)
    return u


class LibraryController:
    """``u = u_j + c_j K_j (z − z_j)`` for the nearest stored point ``j``, batched over plants;
    ``c_j = min(1, gain_cap · median_i |K_i|₂ / |K_j|₂)`` (1 at all but a few points).

    Args:
        library: the trajectory library.
        limits: optional torque / angular-velocity limits (the latter with the library's
            :attr:`TrajectoryLibrary.rates`).
        method: nearest-neighbour search, see :meth:`TrajectoryLibrary.nearest`.
        metric: ``"folded"`` (default: the search of ``"wrapped"``, ``z − z_j`` folded at
            half a turn), ``"wrapped"`` (relative angles modulo 2π in the search and in
            ``z − z_j``) or ``"raw"`` (the paper's plain differences), see
            :mod:`rhddp.library`; the library's ``scale`` weights each.
        k: 1, the nearest point; ``k > 1``: the point of highest predicted value among the
            ``k`` nearest (:meth:`TrajectoryLibrary.nearest`).
        fold_from, fold: the ``"folded"`` metric's fold (:func:`rhddp.library.folded_difference`;
            defaults :data:`rhddp.library.FOLD_FROM` and ``"fold"``).
        gain_cap: no point's gain acts with a spectral norm above ``gain_cap`` times the
            library's median (:meth:`TrajectoryLibrary.gain_factors`; default
            :data:`rhddp.library.GAIN_CAP`, None: the stored gains as they are). A receding
            solve now and then ends with a gain 10-1000 times its neighbours' on the same
            trajectory; used as far from its point as the nearest neighbour is, it commands
            torques beyond the divergence bound (docs/design.md §5, "Gain cap").
    """

    def __init__(
        self, library: TrajectoryLibrary, limits: Limits | None = None, method: str = "auto",
        *, metric: str = DEFAULT_METRIC, k: int = 1, fold_from: float = FOLD_FROM,
        fold: str = FOLDS[0], gain_cap: float | None = GAIN_CAP,
    ) -> None:
        check_metric(metric, k)
        check_fold(fold_from, fold)
        check_gain_cap(gain_cap)
        self.library = library
        self.limits = limits
        self.method = method
        self.metric = metric
        self.k = int(k)
        self.fold_from, self.fold = float(fold_from), fold
        self.gain_cap = None if gain_cap is None else float(gain_cap)
        self._factor = library.gain_factors(self.gain_cap)
        self._capped = bool((self._factor < 1).any())

    def __call__(self, z: torch.Tensor) -> Control:
        lib = self.library
        z = z.to(lib.z.dtype)
        j = lib.nearest(z, method=self.method, metric=self.metric, k=self.k,
                        fold_from=self.fold_from, fold=self.fold)
        return Control(u=apply_limits(self.action(z, j), z, self.limits, lib.rates), index=j)

    def action(self, z: torch.Tensor, j: torch.Tensor,
               dz: torch.Tensor | None = None) -> torch.Tensor:
        """The action before the limits at states ``z (..., nz)`` with chosen points ``j``:
        ``u_j + c_j K_j dz``, ``dz`` the controller's difference ``z − z_j`` (computed when
        not given)."""
        lib = self.library
        if dz is None:
            dz = lib.difference(z, j, self.metric, fold_from=self.fold_from, fold=self.fold)
        fb = (lib.K[j] @ dz[..., None])[..., 0]
        if self._capped:
            fb = fb * self._factor[j][..., None]
        return lib.u[j] + fb
