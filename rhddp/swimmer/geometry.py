"""The swimmer's kinematics and energies as functions of the absolute state (docs/design.md §2).

Shapes: ``x: (..., 4+2d)`` absolute states, ``u: (..., d−1)`` torques; points ``(..., 2)``.
"""

from __future__ import annotations

from typing import Any

import torch


class SwimmerGeometry:
    """Link centres, chain points, nose, velocities, energy and power of a swimmer, and its
    straight start state: the part of :class:`rhddp.swimmer.Swimmer` that reads the state's
    geometry. It uses the named state slices, the link constants (``constants``, a
    :class:`rhddp.swimmer.constants.SwimmerConstants`, and its ``link_length``, ``link_mass``,
    ``inertia``, ``total_mass``) and ``_check_geometry`` that ``Swimmer.__init__`` sets up.
    """

    def link_centres(self, x: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """Link centres ``x_i``: ``(..., d, 2)``."""
        if check:
            self._check_geometry(x)
        th = x[..., self.ANG]
        lc, ls = self.link_length * torch.cos(th), self.link_length * torch.sin(th)
        cm = x[..., self.POS]
        Bt = self.constants.Bt
        return torch.stack((lc @ Bt, ls @ Bt), dim=-1) + cm[..., None, :]

    def joints(self, x: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """The ``d+1`` chain points, nose first, then each link's ``+`` end: ``(..., d+1, 2)``."""
        if check:
            self._check_geometry(x)
        centres = self.link_centres(x, check=False)
        th = x[..., self.ANG]
        t_hat = torch.stack((torch.cos(th), torch.sin(th)), dim=-1)
        half = self.constants.half_l[..., :, None] * t_hat
        return torch.cat((centres[..., :1, :] - half[..., :1, :], centres + half), dim=-2)

    def nose(self, x: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """The nose, the free end of link 1, ``x_1 − ½ l_1 t̂_1``: ``(..., 2)``."""
        if check:
            self._check_geometry(x)
        # x_1 − ½ l_1 t̂_1 = x_cm + Σ_j (B_1j l_j − ½ l_1 δ_1j) t̂_j: one row of B, not all centres
        # an elementwise product and a row sum: each row's bits do not depend on the batch's
        # size, unlike a BLAS (B, d) @ (d,) product's (docs/design.md §5 "Task seeds")
        th = x[..., self.ANG]
        a = self.constants.nose_row
        return x[..., self.POS] + torch.stack(((torch.cos(th) * a).sum(-1),
                                               (torch.sin(th) * a).sum(-1)), dim=-1)

    def link_velocities(self, x: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """Velocities of the link centres ``ẋ_i``: ``(..., d, 2)``."""
        if check:
            self._check_geometry(x)
        th, w = x[..., self.ANG], x[..., self.ANGVEL]
        lw = self.link_length * w
        Bt = self.constants.Bt
        vrel = torch.stack((-(lw * torch.sin(th)) @ Bt, (lw * torch.cos(th)) @ Bt), -1)
        return vrel + x[..., None, self.VEL]

    def kinetic_energy(self, x: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """``½ M |v_cm|² + ½ Σ m_i |d/dt x̄_i|² + ½ Σ I_i θ̇_i²``: ``(...,)``."""
        if check:
            self._check_geometry(x)
        vrel = self.link_velocities(x, check=False) - x[..., None, self.VEL]
        w = x[..., self.ANGVEL]
        return 0.5 * (
            self.total_mass * (x[..., self.VEL] ** 2).sum(-1)
            + (self.link_mass * (vrel**2).sum(-1)).sum(-1)
            + (self.inertia * w**2).sum(-1)
        )

    def drag_power(self, x: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """Power of the drag forces and torques, ``2 D ≤ 0`` (docs/design.md §2): ``(...,)``."""
        if check:
            self._check_geometry(x)
        v = self.link_velocities(x, check=False)
        th, w = x[..., self.ANG], x[..., self.ANGVEL]
        c, s = torch.cos(th), torch.sin(th)
        vn = v[..., 0] * s - v[..., 1] * c
        vt = v[..., 0] * c + v[..., 1] * s
        k = self.constants
        per_link = k.kn_l * vn**2 + k.kt_l * vt**2 + k.rot_drag * w**2
        return -per_link.sum(-1)

    def joint_power(self, x: torch.Tensor, u: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """Power of the joint torques, ``Σ_i (τ_i − τ_{i−1}) θ̇_i = Σ_j τ_j (θ̇_j − θ̇_{j+1})``."""
        if check:
            self._check_geometry(x)
            self._check_geometry(u, "u", self.action_dim, "joint torques")
        w = x[..., self.ANGVEL]
        return (u * (w[..., :-1] - w[..., 1:])).sum(-1)

    def straight_state(
        self,
        position: Any = (0.0, 0.0),
        heading: Any = 0.0,
        batch_shape: tuple[int, ...] = (),
    ) -> torch.Tensor:
        """A straight swimmer at rest, all ``θ_i = heading``, CoM at ``position``: ``(*batch, n)``.

        The nose (free end of link 1) then points along ``−t̂ = −(cos heading, sin heading)``.
        """
        x = torch.zeros(*batch_shape, self.state_dim, dtype=self.dtype)
        x[..., self.POS] = torch.as_tensor(position, dtype=self.dtype)
        x[..., self.ANG] = torch.as_tensor(heading, dtype=self.dtype)[..., None]
        return x
