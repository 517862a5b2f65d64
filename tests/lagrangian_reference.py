"""A slow, plainly written reference for the swimmer's ``q̈`` (STYLE §12).

Independent of ``rhddp.swimmer``'s Newton–Euler/block-Thomas formulation: it writes the
Lagrangian ``L(q, q̇)`` and the dissipation function ``D(q, q̇)`` of docs/design.md §2
literally, for one
unbatched state, and solves the Euler–Lagrange equations
``M(q) q̈ = ∂L/∂q − (∂²L/∂q̇∂q) q̇ + ∂D/∂q̇ + u`` with autograd second derivatives and a dense solve.
"""

from __future__ import annotations

import torch


def centres(q: torch.Tensor, lengths: torch.Tensor, masses: torch.Tensor) -> torch.Tensor:
    """Link centres (d, 2) from q = [x_cm, y_cm, θ_1..θ_d], written from the joint rule."""
    d = lengths.shape[0]
    th = q[2:]
    t = torch.stack((torch.cos(th), torch.sin(th)), dim=-1)
    pts = [torch.zeros(2, dtype=q.dtype)]
    for i in range(1, d):  # x_{i+1} − x_i = ½ l_{i+1} t̂_{i+1} + ½ l_i t̂_i
        pts.append(pts[-1] + 0.5 * lengths[i] * t[i] + 0.5 * lengths[i - 1] * t[i - 1])
    rel = torch.stack(pts)
    cm = (masses[:, None] * rel).sum(0) / masses.sum()
    return rel - cm + q[:2]


def lagrangian(q, qd, lengths, masses):
    d = lengths.shape[0]
    inertia = masses * lengths**2 / 12
    _, jvp = torch.func.jvp(lambda qq: centres(qq, lengths, masses), (q,), (qd,))
    return 0.5 * (masses * (jvp**2).sum(-1)).sum() + 0.5 * (inertia * qd[2 : 2 + d] ** 2).sum()


def dissipation(q, qd, lengths, masses, kn, kt):
    th = q[2:]
    t = torch.stack((torch.cos(th), torch.sin(th)), dim=-1)
    n = torch.stack((torch.sin(th), -torch.cos(th)), dim=-1)
    _, v = torch.func.jvp(lambda qq: centres(qq, lengths, masses), (q,), (qd,))
    vn, vt = (v * n).sum(-1), (v * t).sum(-1)
    w = qd[2:]
    return -0.5 * kn * (lengths * vn**2 + lengths**3 * w**2 / 12).sum() - 0.5 * kt * (
        lengths * vt**2
    ).sum()


def qdd_reference(x, u, lengths, masses, kn, kt):
    """q̈ for one state ``x (4+2d,)`` and torques ``u (d-1,)``, float64."""
    d = lengths.shape[0]
    q, qd = x[: 2 + d], x[2 + d :]
    L = lambda q_, qd_: lagrangian(q_, qd_, lengths, masses)  # noqa: E731
    M = torch.func.hessian(L, argnums=1)(q, qd)
    dL_dq = torch.func.grad(L, argnums=0)(q, qd)
    mixed = torch.func.jacfwd(torch.func.grad(L, argnums=1), argnums=0)(q, qd)  # ∂²L/∂q̇∂q
    dD = torch.func.grad(lambda qd_: dissipation(q, qd_, lengths, masses, kn, kt))(qd)
    tau = torch.cat((torch.zeros(1, dtype=x.dtype), u, torch.zeros(1, dtype=x.dtype)))
    gen = torch.cat((torch.zeros(2, dtype=x.dtype), tau[1:] - tau[:-1]))
    rhs = dL_dq - mixed @ qd + dD + gen
    return torch.linalg.solve(M, rhs)
