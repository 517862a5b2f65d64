"""The swimmer's continuous dynamics in torch: the Newton–Euler chain (docs/design.md §2).

How ``q̈`` is computed. The Euler–Lagrange equations of docs/design.md §2 (Lagrangian ``L``
with the dissipation function ``D``, generalized torques ``τ_i − τ_{i−1}``) are those of a chain
of rigid links joined by pins, each link pushed by its drag force at its centre, its drag torque
``−kn l³ θ̇ / 12`` and the joint torques. Instead of forming the dense ``d × d`` angular mass
matrix, we solve the equivalent Newton–Euler system whose unknowns are the ``d − 1`` planar
joint forces ``f_j``: eliminating the link accelerations leaves a *symmetric block-tridiagonal*
system with 2 × 2 blocks (one per joint), solved by block Thomas elimination in ``O(d)``.
The centre of mass separates: ``M c̈ = Σ_i F_i``. The tests compare this with an independent
symbolic Lagrangian derivation.

``equations="rlpy"`` (a non-default variant, docs/design.md §2) adds the RLPy/GRL ports'
extra generalized force on each ``θ_i`` (:func:`rlpy_extra_force`) to the link torque ``T_i``:
a pure couple on link i does virtual work on ``θ_i`` alone.
"""

from __future__ import annotations

import torch
import torch.nn.functional as tnf

from rhddp.swimmer.constants import SwimmerConstants


def links_first_dynamics(k: SwimmerConstants, x: torch.Tensor, u: torch.Tensor,
                         equations: str = "exact") -> torch.Tensor:
    """``f`` in the links-first layout: ``x: (n, B)``, ``u: (m, B)`` -> ``(n, B)``.

    k: the swimmer's constants, whose per-link ``(d, 1)`` columns broadcast over the batch;
    the chain recursion walks rows. equations: ``"exact"`` or ``"rlpy"`` (module docstring).
    """
    d = k.n_links
    th, v, w = x[2 : 2 + d], x[2 + d : 4 + d], x[4 + d :]
    c, s = torch.cos(th), torch.sin(th)
    col = k.columns
    length, inv_m, beta, h, half_l = col.length, col.inv_m, col.beta, col.h, col.half_l
    # centre velocities ẋ_i = v_cm + Σ_j B_ij l_j θ̇_j e_j, e_j = (−sin θ_j, cos θ_j)
    lw = length * w
    vx = v[:1] - k.B @ (lw * s)
    vy = v[1:] + k.B @ (lw * c)
    # drag at the centre: −kn l (ẋ·n̂) n̂ − kt l (ẋ·t̂) t̂
    an = col.kn_l * (vx * s - vy * c)
    at = col.kt_l * (vx * c + vy * s)
    Fx = -an * s - at * c
    Fy = an * c - at * s
    # torque on link i: drag −kn l³ θ̇/12 plus τ_i − τ_{i−1} (τ_0 = τ_d = 0)
    tau = tnf.pad(u, (0, 0, 1, 1))
    T = tau[1:] - tau[:-1] - col.rot_drag * w
    if equations == "rlpy":
        # A pure couple on link i is a generalized force on θ_i alone: the variant's extra term
        T = T + rlpy_extra_force(k, c, s, w)

    # Link-wise pieces of the joint equations: C_i = β_i e_i e_iᵀ − I/m_i couples the two
    # joints of link i; the diagonal block of joint j is D_j = I/m_j + I/m_{j+1} + β e eᵀ
    # of both links. Joint j: C_j f_{j−1} + D_j f_j + C_{j+1} f_{j+1} = b_j, with
    # b_j = F_j/m_j − F_{j+1}/m_{j+1} + r_j + r_{j+1},  r_i = κ_i g_i T_i − ½ l_i θ̇_i² t̂_i.
    Pxx, Pxy, Pyy = beta * s * s, -beta * s * c, beta * c * c
    hT, lw2 = h * T, half_l * w * w
    rx, ry = -hT * s - lw2 * c, hT * c - lw2 * s
    ax, ay = Fx * inv_m, Fy * inv_m
    bx = ax[:-1] - ax[1:] + rx[:-1] + rx[1:]
    by = ay[:-1] - ay[1:] + ry[:-1] + ry[1:]
    im2 = inv_m[:-1] + inv_m[1:]
    Dxx = im2 + Pxx[:-1] + Pxx[1:]
    Dxy = Pxy[:-1] + Pxy[1:]
    Dyy = im2 + Pyy[:-1] + Pyy[1:]
    fx, fy = _block_thomas(
        Dxx.unbind(0), Dxy.unbind(0), Dyy.unbind(0),
        (Pxx - inv_m).unbind(0), Pxy.unbind(0), (Pyy - inv_m).unbind(0),
        bx.unbind(0), by.unbind(0),
    )
    # α_i = κ_i (T_i − g_i·(f_{i−1} + f_i)), f_0 = f_d = 0
    zero = torch.zeros_like(fx[0])
    fx, fy = torch.stack((zero, *fx, zero)), torch.stack((zero, *fy, zero))
    sx, sy = fx[:-1] + fx[1:], fy[:-1] + fy[1:]
    alpha = (T - half_l * (c * sy - s * sx)) / col.inertia
    acc = torch.stack((Fx.sum(0), Fy.sum(0))) / k.total_mass
    return torch.cat((v, w, acc, alpha), dim=0)


def rlpy_extra_force(k: SwimmerConstants, c: torch.Tensor, s: torch.Tensor,
                     w: torch.Tensor) -> torch.Tensor:
    """The RLPy/GRL variant's extra generalized force on each angle (``equations="rlpy"``,
    docs/design.md §2), links first: ``c, s = cos θ, sin θ`` and ``w = θ̇``, ``(d, B)`` ->
    ``Σ_k G_ik sin(θ_i − θ_k) θ̇_i θ̇_k``, ``(d, B)``, with ``G = Pᵀ diag(m) P``.

    ``sin(θ_i − θ_k) = s_i c_k − c_i s_k``, so the sum is two matrix products.
    """
    G = k.G
    return w * (s * (G @ (c * w)) - c * (G @ (s * w)))


def _block_thomas(Dxx, Dxy, Dyy, Cxx, Cxy, Cyy, bx, by):
    """Solve a symmetric block-tridiagonal system with 2 × 2 blocks.

    Rows ``j = 0..J−1``: ``C_j f_{j−1} + D_j f_j + C_{j+1} f_{j+1} = b_j``, where the sequences
    are tuples of batched tensors: ``D*``, ``b*`` of length ``J`` and ``C*`` of length
    ``J + 1`` (``C_0`` and ``C_J`` are unused). ``D`` and ``C`` are symmetric, given by their
    ``xx, xy, yy`` entries. Block Gaussian elimination without pivoting is stable here: the
    system matrix is symmetric positive definite (it is a Schur complement of the positive
    mass matrix). Returns the tuples ``fx, fy`` of length ``J``.
    """
    J = len(Dxx)
    inv = []  # inverses of the eliminated diagonal blocks D'_j
    px, py = [], []  # eliminated right-hand sides b'_j
    dxx, dxy, dyy, rx, ry = Dxx[0], Dxy[0], Dyy[0], bx[0], by[0]
    for j in range(J):
        if j > 0:
            ixx, ixy, iyy = inv[-1]
            cxx, cxy, cyy = Cxx[j], Cxy[j], Cyy[j]
            # W = C_j D'_{j−1}^{-1};  D'_j = D_j − W C_j;  b'_j = b_j − W b'_{j−1}
            w11, w12 = cxx * ixx + cxy * ixy, cxx * ixy + cxy * iyy
            w21, w22 = cxy * ixx + cyy * ixy, cxy * ixy + cyy * iyy
            dxx = Dxx[j] - (w11 * cxx + w12 * cxy)
            dxy = Dxy[j] - (w11 * cxy + w12 * cyy)
            dyy = Dyy[j] - (w21 * cxy + w22 * cyy)
            rx = bx[j] - (w11 * px[-1] + w12 * py[-1])
            ry = by[j] - (w21 * px[-1] + w22 * py[-1])
        det = dxx * dyy - dxy * dxy
        inv.append((dyy / det, -dxy / det, dxx / det))
        px.append(rx)
        py.append(ry)
    fx, fy = [None] * J, [None] * J
    for j in range(J - 1, -1, -1):
        rx, ry = px[j], py[j]
        if j < J - 1:
            cxx, cxy, cyy = Cxx[j + 1], Cxy[j + 1], Cyy[j + 1]
            rx = rx - (cxx * fx[j + 1] + cxy * fy[j + 1])
            ry = ry - (cxy * fx[j + 1] + cyy * fy[j + 1])
        ixx, ixy, iyy = inv[j]
        fx[j] = ixx * rx + ixy * ry
        fy[j] = ixy * rx + iyy * ry
    return fx, fy
