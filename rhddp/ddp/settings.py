"""Settings of the DDP solver (docs/design.md §4).

Imports neither torch nor the rest of the library, so that configuration code (the Hydra
pipeline's schemas) can build and validate settings before any heavy import.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - typing only
    from torch import Tensor


class QModel(enum.StrEnum):
    """How DDP models the Q-function around the nominal (paper §2.2). A ``str`` enum, so a
    member equals its name: ``QModel.collocation == "collocation"``. The classes that build
    each model are registered in :data:`rhddp.ddp.qmodel.Q_MODELS`."""

    derivatives = "derivatives"
    """eq. (4) from derivatives of the step and the reward (Gauss-Newton unless
    ``second_order``)."""
    collocation = "collocation"
    """§2.2.2: a least-squares fit of rewards and values at a cloud of state-action points."""


@dataclass(kw_only=True)
class DDPSettings:
    """Settings of :func:`solve` (the horizon comes from ``U0``).

    q_model: a :class:`QModel` or its name: ``"derivatives"`` (eq. 4) or
        ``"collocation"`` (paper §2.2.2).
    max_iterations: most iterations (backward sweep + line search) per problem.
    second_order: derivative model only: add ``V'_x . F_zz`` (full DDP) instead of
        Gauss-Newton (iLQR).
    collocation_scale: cloud radius, a float or one per dimension of ``[x, u]`` (n+m,).
    collocation_pattern: ``"minimal"``, ``"symmetric"`` or a (p, n+m) tensor of offsets in
        units of the scale (see :mod:`rhddp.ddp.qmodel`).
    mu_init, mu_min, mu_max, mu_growth, mu_shrink: Levenberg-Marquardt schedule on ``Q_uu``
        (Tassa et al. 2012): on failure ``delta = max(growth, delta*growth)``,
        ``mu = max(mu_min, mu*delta)``; on success ``delta = min(shrink, delta*shrink)``,
        ``mu = mu*delta``, set to 0 once below ``mu_min``.
    line_search_steps, alpha_min: step sizes ``alpha``, log-spaced from 1 to ``alpha_min``,
        all tried in one batched rollout.
    accept_ratio: accept ``alpha`` when actual / expected improvement >= this.
    tol_expected: converged when the full step's expected improvement is at most
        ``tol_expected * (1 + |J|)`` ...
    tol_control: ... and ``max |k| <= tol_control * (1 + max |U|)`` (with ``mu <= mu_min``).
    """

    q_model: QModel | str = QModel.derivatives
    max_iterations: int = 200
    second_order: bool = False
    collocation_scale: float | tuple[float, ...] | Tensor = 1e-3
    collocation_pattern: str | Tensor = "minimal"
    mu_init: float = 0.0
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_growth: float = 2.0
    mu_shrink: float = 0.5
    line_search_steps: int = 11
    alpha_min: float = 1e-3
    accept_ratio: float = 0.1
    tol_expected: float = 1e-10
    tol_control: float = 1e-6

    def __post_init__(self) -> None:
        try:
            self.q_model = QModel(self.q_model)
        except ValueError:
            names = ", ".join(repr(q.value) for q in QModel)
            raise ValueError(f"q_model must be one of {names}, got {self.q_model!r}") from None
        if self.max_iterations < 0:
            raise ValueError("max_iterations must be >= 0")
        if not (0.0 < self.mu_shrink < 1.0 < self.mu_growth):
            raise ValueError("need 0 < mu_shrink < 1 < mu_growth")
