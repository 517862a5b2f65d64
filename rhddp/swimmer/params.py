"""The swimmer side's defaults, each in one place (docs/design.md §2, §3).

Plain dataclasses of the standard library, no torch: ``experiments/config.py`` builds its Hydra
structured configs from them, and :class:`rhddp.swimmer.Swimmer`, the reward functions and the
divergence check take their defaults from here.
"""

from __future__ import annotations

from dataclasses import dataclass

# the reward weights' home is the method's settings, which carry them (RecedingSettings)
from rhddp.settings import CU, CX, RewardWeights  # noqa: F401 (re-exported)


@dataclass(kw_only=True)
class SwimmerParams:
    """The physical parameters of a d-link swimmer (docs/design.md §2, paper §3.1).

    n_links: number of links ``d >= 2``; link_length ``l_i`` and link_mass ``m_i``: a scalar or
    one value per link; kn, kt: normal and tangential drag coefficients, ``kn > kt > 0``;
    dt: control period (s); substeps: RK4 steps of ``dt / substeps`` per control period
    (``>= 1``; 1 is the paper's setting, more keep fast swimmers stable, docs/design.md §2).
    """

    n_links: int = 3
    link_length: float | list[float] = 1.0
    link_mass: float | list[float] = 1.0
    kn: float = 7.5
    kt: float = 0.3
    dt: float = 0.05
    substeps: int = 1


@dataclass(kw_only=True)
class DivergenceBounds:
    """A swimmer has diverged when any bound is exceeded (or a value is non-finite)."""

    max_torque: float = 100.0
    max_angular_velocity: float = 30.0
    max_energy: float = 1e3
