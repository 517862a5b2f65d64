"""The swimmer's derived constants, one explicit object (docs/design.md §2).

:class:`SwimmerConstants` is computed once from the link lengths, masses and drag
coefficients; it is all that the torch dynamics
(:func:`rhddp.swimmer.dynamics.links_first_dynamics`), the geometry
(:class:`rhddp.swimmer.geometry.SwimmerGeometry`), the compiled kernels
(:meth:`rhddp.swimmer.kernel.Kernel.of`) and the environments read of a swimmer's build.

The centre-of-mass matrix ``B`` (``d × d``): the link centres relative to the centre of mass
are ``x̄_i = Σ_j B_ij l_j t̂_j``, with ``B = A − 1 μᵀA``, ``μ = m / M`` and ``A`` the chain
from link 1: ``x_i − x_1 = ½ l_1 t̂_1 + l_2 t̂_2 + … + ½ l_i t̂_i``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch


class LinkColumns(NamedTuple):
    """Per-link constants as ``(d, 1)`` columns, for the links-first layout ``(n, B)`` of the
    dynamics (:mod:`rhddp.swimmer.dynamics`)."""

    length: torch.Tensor
    inv_m: torch.Tensor
    beta: torch.Tensor
    h: torch.Tensor
    half_l: torch.Tensor
    kn_l: torch.Tensor
    kt_l: torch.Tensor
    rot_drag: torch.Tensor
    inertia: torch.Tensor


@dataclass(frozen=True, eq=False)
class SwimmerConstants:
    """The constants a d-link swimmer's equations use, in the swimmer's dtype (``(d,)`` per
    link, ``(d, d)`` matrices) unless said otherwise.

    link_length ``l``, link_mass ``m``, inertia ``I = m l² / 12``; total_mass ``M`` (a float);
    B, Bt: the centre-of-mass matrix (module docstring) and its transpose; nose_row: the nose
    as ``x_cm + Σ_j a_j t̂_j``, ``a = B_1 l − ½ l_1 δ_1``; inv_m ``1/m``; beta ``l² / (4 I)``
    and h ``l / (2 I)`` (``κ g gᵀ = β e eᵀ`` and ``κ g = h e`` with ``g = ½ l e``, ``κ = 1/I``);
    half_l ``½ l``; rot_drag ``kn l³ / 12``; kn_l ``kn l``; kt_l ``kt l``; G ``Pᵀ diag(m) P``,
    ``P_ik = B_ik l_k`` (the ``equations="rlpy"`` variant's extra force, docs/design.md §2);
    columns: the per-link constants as ``(d, 1)`` columns (:class:`LinkColumns`).

    The compiled kernels' float64 numpy arrays (:mod:`rhddp.swimmer.kernel`, whatever the
    swimmer's dtype): kernel_params ``(9, d)``, rows ``length, inv_m, beta, h, half_l, kn_l,
    kt_l, rot_drag, inertia``; mass_fraction ``μ = m / M``, ``(d,)``.
    """

    n_links: int
    link_length: torch.Tensor
    link_mass: torch.Tensor
    inertia: torch.Tensor
    total_mass: float
    B: torch.Tensor
    Bt: torch.Tensor
    nose_row: torch.Tensor
    inv_m: torch.Tensor
    beta: torch.Tensor
    h: torch.Tensor
    half_l: torch.Tensor
    rot_drag: torch.Tensor
    kn_l: torch.Tensor
    kt_l: torch.Tensor
    G: torch.Tensor
    columns: LinkColumns
    kernel_params: np.ndarray
    mass_fraction: np.ndarray

    @classmethod
    def build(cls, link_length: torch.Tensor, link_mass: torch.Tensor, kn: float, kt: float,
              dtype: torch.dtype) -> SwimmerConstants:
        """The constants of links ``link_length (d,)``, ``link_mass (d,)`` (validated, positive,
        float64) with drag ``kn``, ``kt``, in ``dtype`` (computed in float64, then cast)."""
        l64, m64 = link_length, link_mass
        d = l64.shape[0]
        inertia64 = m64 * l64**2 / 12.0
        idx = torch.arange(d)
        i, j = idx[:, None], idx[None, :]
        A = 0.5 * ((j <= i - 1).double() + ((j >= 1) & (j <= i)).double())
        mu = m64 / m64.sum()
        B = A - (mu @ A)[None, :]
        nose_row = B[0] * l64
        nose_row[0] -= 0.5 * l64[0]
        P64 = B * l64[None, :]

        def c(t: torch.Tensor) -> torch.Tensor:
            return t.to(dtype).contiguous()

        # float64, in LinkColumns' order: the kernels' rows as they are, the rest cast
        per_link64 = dict(
            length=l64, inv_m=1.0 / m64, beta=l64**2 / (4.0 * inertia64),
            h=l64 / (2.0 * inertia64), half_l=0.5 * l64, kn_l=kn * l64, kt_l=kt * l64,
            rot_drag=kn * l64**3 / 12.0, inertia=inertia64)
        per_link = {k: c(v) for k, v in per_link64.items()}
        return cls(
            n_links=d, link_length=per_link["length"], link_mass=c(m64),
            inertia=per_link["inertia"], total_mass=float(m64.sum()), B=c(B), Bt=c(B.T),
            nose_row=c(nose_row), inv_m=per_link["inv_m"], beta=per_link["beta"],
            h=per_link["h"], half_l=per_link["half_l"], rot_drag=per_link["rot_drag"],
            kn_l=per_link["kn_l"], kt_l=per_link["kt_l"], G=c(P64.T @ (m64[:, None] * P64)),
            columns=LinkColumns(**{k: v[:, None] for k, v in per_link.items()}),
            kernel_params=torch.stack(tuple(per_link64.values())).numpy(),
            mass_fraction=mu.numpy())
