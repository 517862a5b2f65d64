"""An independent symbolic derivation of the swimmer's ``q̈`` (STYLE §11-12), with sympy.

Written from docs/design.md §2 alone, sharing no code with ``rhddp.swimmer`` (Newton–Euler
with joint
forces, block Thomas) nor with ``tests/lagrangian_reference.py`` (autograd Lagrangian):

- generalized coordinates ``q = [x_cm, y_cm, θ_1..θ_d]``, velocities ``q̇`` (plain symbols);
- centres relative to the CoM ``x̄_i(θ)`` from the joint rule
  ``x_{i+1} − x_i = ½ l_{i+1} t̂_{i+1} + ½ l_i t̂_i`` minus their mass-weighted mean;
- ``L = ½ M |ẋ_cm|² + ½ Σ m_i |d/dt x̄_i|² + ½ Σ I_i θ̇_i²`` (docs/design.md §2's form, König split);
- ``D = −½ kn Σ [l_i (ẋ_i·n̂_i)² + l_i³ θ̇_i²/12] − ½ kt Σ l_i (ẋ_i·t̂_i)²`` with
  ``ẋ_i = ẋ_cm + d/dt x̄_i``;
- Euler–Lagrange ``d/dt ∂L/∂q̇ − ∂L/∂q = ∂D/∂q̇ + Q``, ``Q = [0, 0, τ_i − τ_{i−1}]``, i.e.
  ``M(q) q̈ = ∂L/∂q − (∂²L/∂q̇∂q) q̇ + ∂D/∂q̇ + Q``.

Link lengths, masses and the drag coefficients stay symbols, so one derivation per ``d``
serves any parameters. ``M`` and the right-hand side are lambdified (numpy, common
subexpressions eliminated) and solved numerically in float64.
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp


@functools.cache
def _lambdified(d: int):
    q = sp.symbols(f"q0:{2 + d}", real=True)
    qd = sp.symbols(f"qd0:{2 + d}", real=True)
    ls = sp.symbols(f"l0:{d}", positive=True)
    ms = sp.symbols(f"m0:{d}", positive=True)
    kn, kt = sp.symbols("kn kt", positive=True)
    tau = sp.symbols(f"tau0:{d - 1}", real=True)

    th = q[2:]
    t_hat = [sp.Matrix([sp.cos(a), sp.sin(a)]) for a in th]
    n_hat = [sp.Matrix([sp.sin(a), -sp.cos(a)]) for a in th]
    # centres relative to link 1's centre, then relative to the CoM
    rel = [sp.zeros(2, 1)]
    for i in range(1, d):
        rel.append(rel[-1] + ls[i] * t_hat[i] / 2 + ls[i - 1] * t_hat[i - 1] / 2)
    total = sum(ms)
    mean = sum((m * r for m, r in zip(ms, rel, strict=True)), sp.zeros(2, 1)) / total
    xbar = [r - mean for r in rel]

    def ddt(expr: sp.Matrix) -> sp.Matrix:  # time derivative along q̇ (expr depends on q)
        return sum((sp.diff(expr, qk) * vk for qk, vk in zip(q, qd, strict=True)),
                   sp.zeros(*expr.shape))

    vbar = [ddt(xb) for xb in xbar]
    vcm = sp.Matrix([qd[0], qd[1]])
    inertia = [m * ln**2 / 12 for m, ln in zip(ms, ls, strict=True)]
    w = qd[2:]
    L = (total * vcm.dot(vcm) / 2
         + sum(m * vb.dot(vb) for m, vb in zip(ms, vbar, strict=True)) / 2
         + sum(ii * wi**2 for ii, wi in zip(inertia, w, strict=True)) / 2)
    v_abs = [vcm + vb for vb in vbar]
    D = (-kn / 2 * sum(ln * v.dot(nh) ** 2 + ln**3 * wi**2 / 12
                       for ln, v, nh, wi in zip(ls, v_abs, n_hat, w, strict=True))
         - kt / 2 * sum(ln * v.dot(th_) ** 2 for ln, v, th_ in zip(ls, v_abs, t_hat, strict=True)))

    taus = (0, *tau, 0)
    Q = [0, 0] + [taus[i + 1] - taus[i] for i in range(d)]
    p = [sp.diff(L, v) for v in qd]  # ∂L/∂q̇
    M = sp.Matrix([[sp.diff(pi, v) for v in qd] for pi in p])
    rhs = sp.Matrix([
        sp.diff(L, qi) - sum(sp.diff(p[r], qk) * vk for qk, vk in zip(q, qd, strict=True))
        + sp.diff(D, qd[r]) + Q[r]
        for r, qi in enumerate(q)
    ])
    args = (q, qd, tau, ls, ms, kn, kt)
    return sp.lambdify(args, [M, rhs], modules="numpy", cse=True)


def qdd_sympy(x, u, lengths, masses, kn: float, kt: float) -> np.ndarray:
    """``q̈ (2+d,)`` for one state ``x (4+2d,)`` and torques ``u (d−1,)``, float64 numpy."""
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    masses = np.asarray(masses, dtype=np.float64)
    d = lengths.shape[0]
    fn = _lambdified(d)
    M, rhs = fn(x[: 2 + d], x[2 + d :], u, lengths, masses, float(kn), float(kt))
    M = np.asarray(M, dtype=np.float64)
    rhs = np.asarray(rhs, dtype=np.float64).reshape(-1)
    return np.linalg.solve(M, rhs)


def mass_matrix_sympy(x, lengths, masses) -> np.ndarray:
    """The generalized mass matrix ``∂²L/∂q̇² (2+d, 2+d)`` at ``x``."""
    x = np.asarray(x, dtype=np.float64)
    d = len(lengths)
    M, _ = _lambdified(d)(x[: 2 + d], x[2 + d :], np.zeros(d - 1), np.asarray(lengths, float),
                          np.asarray(masses, float), 1.0, 0.5)
    return np.asarray(M, dtype=np.float64)
