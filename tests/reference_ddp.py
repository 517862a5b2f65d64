"""A slow, unbatched, obviously correct DDP: the oracle for :mod:`rhddp.ddp`.

One problem at a time, plain loops over time steps, step sizes and cloud points, the
Q-terms of docs/design.md §4 written out one by one, derivatives from
``torch.autograd.functional``, and the collocation fit by a dense ``lstsq`` on a design
matrix built monomial by monomial. It follows the same rules (numbered in
``rhddp.ddp.solve``) so that, on small problems, the two must agree to rounding error.

Also a few small test problems (pendulum, unicycle, a dynamics with a NaN region).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor
from torch.autograd.functional import hessian, jacobian

from rhddp.ddp import DDPSettings, DDPStatus
from rhddp.ddp.qmodel import cloud_pattern

# --------------------------------------------------------------------------- problems


def _rk4(f, x: Tensor, u: Tensor, dt: float) -> Tensor:
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


class Pendulum:
    """x = [theta, omega], u = [torque]; bring the angle to theta_star and stop."""

    state_dim, action_dim = 2, 1

    def __init__(self, theta_star: float = 1.0, dt: float = 0.1):
        self.theta_star, self.dt = theta_star, dt

    def _f(self, x: Tensor, u: Tensor) -> Tensor:
        th, w = x[..., 0], x[..., 1]
        return torch.stack([w, -9.81 * torch.sin(th) - 0.1 * w + u[..., 0]], -1)

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        return _rk4(self._f, x, u, self.dt)

    def reward(self, x: Tensor, u: Tensor) -> Tensor:
        e = 1.0 - torch.cos(x[..., 0] - self.theta_star)
        return -(e + 0.01 * x[..., 1] ** 2 + 0.01 * u[..., 0] ** 2)

    def final_reward(self, x: Tensor) -> Tensor:
        e = 1.0 - torch.cos(x[..., 0] - self.theta_star)
        return -(10.0 * e + 0.5 * x[..., 1] ** 2)


class Unicycle:
    """x = [px, py, heading, speed], u = [turn rate, acceleration]; reach a goal and stop.

    ``goal``: (2,) shared or (B, 2) per problem (aligned with the first batch dimension).
    """

    state_dim, action_dim = 4, 2

    def __init__(self, goal: Tensor, dt: float = 0.1):
        self.goal, self.dt = goal, dt

    def _f(self, x: Tensor, u: Tensor) -> Tensor:
        phi, v = x[..., 2], x[..., 3]
        return torch.stack([v * torch.cos(phi), v * torch.sin(phi), u[..., 0], u[..., 1]], -1)

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        return _rk4(self._f, x, u, self.dt)

    def _goal(self, x: Tensor) -> Tensor:
        g = self.goal
        return g if g.dim() == 1 else g.reshape(g.shape[0], *([1] * (x.dim() - 2)), 2)

    def reward(self, x: Tensor, u: Tensor) -> Tensor:
        e = x[..., :2] - self._goal(x)
        return -0.05 * (e**2).sum(-1) - 0.05 * (u**2).sum(-1)

    def final_reward(self, x: Tensor) -> Tensor:
        e = x[..., :2] - self._goal(x)
        return -(e**2).sum(-1) - x[..., 3] ** 2


class Cliff:
    """x' = x + u/2 + sqrt(3 - x) - sqrt(3 - x): NaN for x > 3, infinite slope at x = 3.

    The reward pulls x towards 5, into the NaN region.
    """

    state_dim, action_dim = 1, 1

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        r = torch.sqrt(3.0 - x)
        return x + 0.5 * u + r - r

    def reward(self, x: Tensor, u: Tensor) -> Tensor:
        return -0.1 * ((x[..., 0] - 5.0) ** 2) - 0.1 * (u[..., 0] ** 2)

    def final_reward(self, x: Tensor) -> Tensor:
        return -((x[..., 0] - 5.0) ** 2)


# --------------------------------------------------------------------------- reference DDP

_F = {
    "converged": DDPStatus.CONVERGED,
    "max": DDPStatus.MAX_ITERATIONS,
    "reg": DDPStatus.REGULARIZATION_LIMIT,
    "nan": DDPStatus.NON_FINITE,
}


def _one(fn, *args: Tensor) -> Tensor:
    """Call a batched problem function on single points."""
    return fn(*(a.unsqueeze(0) for a in args))[0]


def reference_rollout(problem, x0: Tensor, U: Tensor) -> tuple[Tensor, float]:
    xs = [x0]
    J = 0.0
    for t in range(U.shape[0]):
        J += float(_one(problem.reward, xs[-1], U[t]))
        xs.append(_one(problem.step, xs[-1], U[t]))
    J += float(_one(problem.final_reward, xs[-1]))
    return torch.stack(xs), J


def _monomials(dz: Tensor) -> Tensor:
    """[1, dz_i, dz_i dz_j (i<j), dz_i^2/2] for one offset dz: (nz,)."""
    nz = dz.shape[0]
    row = [dz.new_ones(())] + list(dz)
    row += [dz[i] * dz[j] for i in range(nz) for j in range(i + 1, nz)]
    row += [0.5 * dz[i] ** 2 for i in range(nz)]
    return torch.stack(row)


def _cloud_samples(problem, x, u, x_next, st: DDPSettings):
    """The cloud around (x, u), point by point: offsets (p, n+m), r_i and F(z_i) - x_next."""
    n, m = x.shape[0], u.shape[0]
    scale = torch.as_tensor(st.collocation_scale, dtype=x.dtype).expand(n + m)
    offsets = cloud_pattern(st.collocation_pattern, n + m, x.dtype) * scale
    rs, dys = [], []
    for dz in offsets:
        xi, ui = x + dz[:n], u + dz[n:]
        rs.append(_one(problem.reward, xi, ui))
        dys.append(_one(problem.step, xi, ui) - x_next)
    return offsets, torch.stack(rs), torch.stack(dys)


def _collocation_q(samples, n: int, V0n, Vxn, Vxxn):
    """Fit q = r + V'(F) by dense least squares: returns Q_x, Q_u, Q_xx, Q_uu, Q_ux."""
    offsets, rs, dys = samples
    nz = offsets.shape[1]
    values = [r + V0n + Vxn @ dy + 0.5 * dy @ Vxxn @ dy for r, dy in zip(rs, dys, strict=True)]
    rows = [_monomials(dz) for dz in offsets]
    theta = torch.linalg.lstsq(torch.stack(rows), torch.stack(values)[:, None]).solution[:, 0]
    g = theta[1 : 1 + nz]
    H = torch.zeros(nz, nz, dtype=offsets.dtype)
    c = 1 + nz
    for i in range(nz):
        for j in range(i + 1, nz):
            H[i, j] = H[j, i] = theta[c]
            c += 1
    for i in range(nz):
        H[i, i] = theta[c]
        c += 1
    return g[:n], g[n:], H[:n, :n], H[n:, n:], H[n:, :n]


def reference_solve(problem, x0: Tensor, U0: Tensor, st: DDPSettings) -> dict:
    """Solve ONE problem. x0: (n,), U0: (N, m).

    Returns a dict with X, U, k, K, Vx, Vxx, J, iterations and status.
    """
    N, m = U0.shape
    n = x0.shape[0]
    alphas = [
        10.0 ** (math.log10(st.alpha_min) * i / (st.line_search_steps - 1))
        for i in range(st.line_search_steps)
    ]
    U = U0.clone()
    X, J = reference_rollout(problem, x0, U)
    out = dict(X=X, U=U, k=torch.zeros(N, m), K=torch.zeros(N, m, n), J=J, iterations=0)
    if not (math.isfinite(J) and bool(torch.isfinite(X).all())):
        return {**out, "status": _F["nan"]}
    mu, delta = st.mu_init, 1.0

    def increase():
        nonlocal mu, delta
        delta = max(st.mu_growth, delta * st.mu_growth)
        mu = max(st.mu_min, mu * delta)

    def decrease():
        nonlocal mu, delta
        delta = min(st.mu_shrink, delta * st.mu_shrink)
        mu = mu * delta if mu * delta > st.mu_min else 0.0

    iterations = 0
    k = torch.zeros(N, m, dtype=x0.dtype)
    K = torch.zeros(N, m, n, dtype=x0.dtype)
    for it in range(st.max_iterations + 1):
        # Rule 1 + 2: derivatives at the nominal, then the backward sweep with retries.
        derivs = []
        for t in range(N):
            x, u = X[t], U[t]
            if st.q_model == "derivatives":
                F_x, F_u = jacobian(lambda a, b: _one(problem.step, a, b), (x, u))
                z = torch.cat([x, u])
                r_z = jacobian(lambda zz: _one(problem.reward, zz[:n], zz[n:]), z)
                r_zz = hessian(lambda zz: _one(problem.reward, zz[:n], zz[n:]), z)
                derivs.append((F_x, F_u, r_z, r_zz))
            else:
                derivs.append(_cloud_samples(problem, x, u, X[t + 1], st))
        xN = X[N]
        V_x_N = jacobian(lambda a: _one(problem.final_reward, a), xN)
        V_xx_N = hessian(lambda a: _one(problem.final_reward, a), xN)
        V0_N = float(_one(problem.final_reward, xN))
        finite = all(bool(torch.isfinite(t).all()) for d in derivs for t in d)
        finite = finite and bool(torch.isfinite(V_x_N).all() & torch.isfinite(V_xx_N).all())
        if not finite:
            return {
                **out,
                "X": X,
                "U": U,
                "k": k,
                "K": K,
                "J": J,
                "iterations": iterations,
                "status": _F["nan"],
            }
        while True:
            ok = True
            V0n, Vxn, Vxxn = V0_N, V_x_N, V_xx_N
            ks, Ks, dV1, dV2 = [None] * N, [None] * N, 0.0, 0.0
            Vxs, Vxxs = [None] * N + [Vxn], [None] * N + [Vxxn]
            for t in range(N - 1, -1, -1):
                x, u = X[t], U[t]
                r = float(_one(problem.reward, x, u))
                if st.q_model == "derivatives":
                    F_x, F_u, r_z, r_zz = derivs[t]
                    r_x, r_u = r_z[:n], r_z[n:]
                    r_xx, r_uu, r_ux = r_zz[:n, :n], r_zz[n:, n:], r_zz[n:, :n]
                    Q_x = r_x + F_x.T @ Vxn  # eq. (4)
                    Q_u = r_u + F_u.T @ Vxn
                    Q_xx = r_xx + F_x.T @ Vxxn @ F_x
                    Q_uu = r_uu + F_u.T @ Vxxn @ F_u
                    Q_ux = r_ux + F_u.T @ Vxxn @ F_x
                    if st.second_order:
                        z = torch.cat([x, u])
                        Hf = hessian(
                            lambda zz, lam=Vxn: lam @ _one(problem.step, zz[:n], zz[n:]), z
                        )
                        Q_xx = Q_xx + Hf[:n, :n]
                        Q_uu = Q_uu + Hf[n:, n:]
                        Q_ux = Q_ux + Hf[n:, :n]
                else:
                    Q_x, Q_u, Q_xx, Q_uu, Q_ux = _collocation_q(derivs[t], n, V0n, Vxn, Vxxn)
                Q_uu = 0.5 * (Q_uu + Q_uu.T)
                Q_uu_reg = Q_uu - mu * torch.eye(m, dtype=x0.dtype)
                if (
                    not bool(torch.isfinite(Q_uu_reg).all())
                    or torch.linalg.eigvalsh(Q_uu_reg).max() >= 0
                ):
                    ok = False
                    break
                kt = -torch.linalg.solve(Q_uu_reg, Q_u)  # eq. (5)
                Kt = -torch.linalg.solve(Q_uu_reg, Q_ux)
                # eq. (6) with the regularized policy (Tassa et al. 2012)
                V0n = r + V0n + kt @ Q_u + 0.5 * kt @ Q_uu @ kt
                Vxn = Q_x + Kt.T @ Q_uu @ kt + Kt.T @ Q_u + Q_ux.T @ kt
                Vxxn = Q_xx + Kt.T @ Q_uu @ Kt + Kt.T @ Q_ux + Q_ux.T @ Kt
                Vxxn = 0.5 * (Vxxn + Vxxn.T)
                dV1 += float(kt @ Q_u)
                dV2 += float(kt @ Q_uu @ kt)
                ks[t], Ks[t], Vxs[t], Vxxs[t] = kt, Kt, Vxn, Vxxn
            if ok and all(bool(torch.isfinite(a).all()) for a in ks + Ks):
                break
            increase()
            if mu > st.mu_max:
                return {
                    **out,
                    "X": X,
                    "U": U,
                    "k": k,
                    "K": K,
                    "J": J,
                    "iterations": iterations,
                    "status": _F["reg"],
                }
        k, K = torch.stack(ks), torch.stack(Ks)
        Vx, Vxx = torch.stack(Vxs), torch.stack(Vxxs)
        # Rule 3: convergence.
        dV = dV1 + 0.5 * dV2
        small = dV <= st.tol_expected * (1 + abs(J)) and float(k.abs().max()) <= (
            st.tol_control * (1 + float(U.abs().max()))
        )
        result = {
            **out,
            "X": X,
            "U": U,
            "k": k,
            "K": K,
            "Vx": Vx,
            "Vxx": Vxx,
            "J": J,
            "iterations": iterations,
        }
        if small and mu <= st.mu_min:
            return {**result, "status": _F["converged"]}
        # Rule 4: iteration limit.
        if it == st.max_iterations:
            return {**result, "status": _F["max"]}
        iterations += 1
        if small:
            decrease()
            continue
        # Rule 5: line search, one step size at a time.
        best = None
        for a in alphas:
            xs, us = [X[0]], []
            for t in range(N):
                us.append(U[t] + a * k[t] + K[t] @ (xs[-1] - X[t]))
                xs.append(_one(problem.step, xs[-1], us[-1]))
            Xa, Ua = torch.stack(xs), torch.stack(us)
            Ja = sum(float(_one(problem.reward, Xa[t], Ua[t])) for t in range(N))
            Ja += float(_one(problem.final_reward, Xa[N]))
            if not (math.isfinite(Ja) and bool(torch.isfinite(Xa).all())):
                continue
            expected = a * dV1 + 0.5 * a * a * dV2
            if Ja - J > 0 and Ja - J >= st.accept_ratio * expected:
                if best is None or Ja > best[0]:
                    best = (Ja, Xa, Ua)
        if best is not None:
            J, X, U = best
            decrease()
        elif dV <= 100 * torch.finfo(x0.dtype).eps * (1 + abs(J)):
            return {**result, "iterations": iterations, "status": _F["converged"]}
        else:
            increase()
            if mu > st.mu_max:
                return {**result, "iterations": iterations, "status": _F["reg"]}
    raise AssertionError("unreachable")
