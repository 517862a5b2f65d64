"""Online receding-horizon DDP as a controller (paper §2.3, docs/design.md §5).

:class:`MPCController` has the library controller's interface (:mod:`rhddp.controller`):
stored states ``z (B, nz)`` in, a :class:`rhddp.controller.Control` out. Each call solves the
``N``-step problem of :func:`rhddp.receding.receding_horizon` from ``z`` and returns its first
action; the next call warm-starts from the shifted controls.
"""

from __future__ import annotations

import dataclasses

import torch

from rhddp.controller import Control
from rhddp.ddp import ModelCache, solve
from rhddp.receding import _cold_solve, _cold_start, shift, warm_mu
from rhddp.settings import Limits, RecedingSettings
from rhddp.system import as_system


class MPCController:
    """Online receding-horizon DDP as a controller (same interface as the library's).

    Each call solves the ``N``-step problem from the given stored states, warm-started by
    the previous call's shifted controls (cold start on the first call or when the batch
    size changes), and returns the first control.

    Args:
        swimmer: the plant, a :class:`rhddp.system.System` or a plant with a registered
            adapter (:class:`rhddp.swimmer.Swimmer`); kept as given (``self.system`` is its
            System).
        settings: :class:`RecedingSettings`.
        limits: optional :class:`Limits` on the returned action (``system.apply_limits``).
    """

    def __init__(
        self, swimmer, settings: RecedingSettings | None = None, limits: Limits | None = None
    ) -> None:
        self.swimmer = swimmer
        self.system = as_system(swimmer)
        self.settings = RecedingSettings() if settings is None else settings
        self.limits = limits
        self.task = self.system.coordinates.problem(self.settings)
        self.U: torch.Tensor | None = None
        self.last_sweeps: torch.Tensor | None = None
        self.cache = ModelCache()
        self.mu_fallback: torch.Tensor | None = None

    def reset(self) -> None:
        self.U = None
        self.mu_fallback = None
        self.cache.clear()

    def __call__(self, z: torch.Tensor) -> Control:
        st = self.settings
        system = self.system
        B = z.shape[0]
        cold = self.U is None or self.U.shape[0] != B
        U = _cold_start(system, B, st) if cold else self.U
        its = st.first_iterations if cold else st.warm_iterations
        settings = dataclasses.replace(st.ddp, max_iterations=its)
        z = z.to(system.dtype)
        # a cold plan that never moves is solved again from seeded noise, as the first step
        # of receding_horizon is (_cold_solve)
        res = (_cold_solve(system, self.task, z, U, settings, st, self.cache) if cold
               else solve(self.task, z, U, settings, cache=self.cache,
                          mu_fallback=self.mu_fallback))
        self.U = shift(res.U)
        self.mu_fallback = warm_mu(res, st)
        self.last_sweeps = res.iterations
        u = system.apply_limits(res.U[:, 0], z, self.limits)
        return Control(u=u, index=torch.full((B,), -1, dtype=torch.long))
