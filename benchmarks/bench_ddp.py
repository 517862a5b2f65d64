"""Benchmark of rhddp.ddp.solve on the swimmer against other solvers.

Task: a straight d-link swimmer at rest, a target 5 m from its nose (problem b of a batch
at angle 2 + 2 pi b / B), N = 40, dt = 0.05, from zero controls, absolute coordinates.

Reports, per (d, batch, solver): seconds per iteration, iterations, seconds to converge,
final reward (mean over the batch), problems x iterations per second and the statuses.
Peers, in the same run:

* ``plain``: a torch.func iLQR written the way a researcher would (per-step ``jacfwd`` and
  ``hessian`` in a Python loop over time, one problem at a time, a Python line search,
  stop on a small relative improvement);
* ``plain-batched``: the same iLQR for the whole batch at once (``vmap`` over the problems of
  the per-step derivatives, per-problem acceptance and ``mu``), budget ``peer_budget * min(B,
  8)`` for the batch;
* ``mpc``: locuslab's mpc.pytorch (PyPI ``mpc``) if it imports (reported plainly if not);
* ``lbfgs``: scipy's L-BFGS-B on the open-loop controls, autograd gradient.

Peers run under a wall-clock budget per problem (``--peer-budget``); a peer cut off by it
is reported with the iterations it completed. Usage::

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_ddp.py --links 3 5 10 --batch 1 64
"""

from __future__ import annotations

import argparse
import math
import os
import time

# numba's OpenMP threading layer slows every later MKL call (Cholesky, small matmuls) by
# 10-100x in this process; the workqueue layer does not. Must be set before numba loads.
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

import torch  # noqa: E402

from rhddp.ddp import DDPSettings, solve  # noqa: E402
from rhddp.swimmer import Swimmer, SwimmerTask  # noqa: E402

DT = torch.float64
N = 40


def make(d: int, B: int):
    sw = Swimmer(d)
    x0 = sw.straight_state(batch_shape=(B,))
    ang = 2.0 + 2.0 * math.pi * torch.arange(B, dtype=DT) / max(B, 1)
    target = sw.nose(x0) + 5.0 * torch.stack([torch.cos(ang), torch.sin(ang)], -1)
    return sw, SwimmerTask(sw, target), x0, torch.zeros(B, N, d - 1, dtype=DT)


def row(name, d, B, wall, iters, rewards, statuses="", batched=False):
    """One table row; ms/iteration is per iteration of the whole batch."""
    it = max(iters) if batched else sum(iters) / len(iters)
    per_it = wall / max(it, 1)
    pis = sum(iters) / wall if wall > 0 else float("nan")
    mean_r = sum(rewards) / len(rewards)
    return (
        f"| {d:2d} | {B:3d} | {name:24s} | {per_it * 1e3:9.1f} | {sum(iters) / len(iters):6.1f} "
        f"| {wall:8.2f} | {mean_r:12.5f} | {pis:8.1f} | {statuses} |"
    )


def bench_ours(d: int, B: int, q_model: str, repeats: int = 1) -> str:
    """The median wall time of ``repeats`` identical solves (the machine is shared)."""
    _, task, x0, U0 = make(d, B)
    st = DDPSettings(q_model=q_model, max_iterations=200)
    solve(task, x0, U0, DDPSettings(q_model=q_model, max_iterations=1))  # warm-up
    walls = []
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        res = solve(task, x0, U0, st)
        walls.append(time.perf_counter() - t)
    wall = sorted(walls)[len(walls) // 2]
    counts = {}
    for s in res.status:
        counts[s.name] = counts.get(s.name, 0) + 1
    return row(
        f"rhddp {q_model}",
        d,
        B,
        wall,
        res.iterations.tolist(),
        res.total_reward.tolist(),
        " ".join(f"{k}:{v}" for k, v in counts.items()),
        batched=True,
    )


# --------------------------------------------------------------------------- plain iLQR


def plain_ilqr(task: SwimmerTask, x0: torch.Tensor, U: torch.Tensor, budget: float):
    """Textbook iLQR on one problem (cost = -reward), per-step torch.func derivatives."""
    n, m = task.state_dim, task.action_dim

    def f(x, u):
        return task.step(x[None], u[None])[0]

    def c(x, u):
        return -task.reward(x[None], u[None])[0]

    def cf(x):
        return -task.final_reward(x[None])[0]

    def rollout(U):
        xs, J = [x0], 0.0
        for k in range(N):
            J += float(c(xs[-1], U[k]))
            xs.append(f(xs[-1], U[k]))
        return torch.stack(xs), J + float(cf(xs[-1]))

    X, J = rollout(U)
    mu, t0, it = 1e-6, time.perf_counter(), 0
    jac = torch.func.jacfwd(f, argnums=(0, 1))
    hess = torch.func.hessian(lambda z: c(z[:n], z[n:]))
    grad = torch.func.grad(lambda z: c(z[:n], z[n:]))
    while time.perf_counter() - t0 < budget and it < 200:
        it += 1
        Vx = torch.func.grad(cf)(X[N])
        Vxx = torch.func.hessian(cf)(X[N])
        ks, Ks = [None] * N, [None] * N
        for k in range(N - 1, -1, -1):
            fx, fu = jac(X[k], U[k])
            z = torch.cat([X[k], U[k]])
            g, H = grad(z), hess(z)
            Qx = g[:n] + fx.T @ Vx
            Qu = g[n:] + fu.T @ Vx
            Qxx = H[:n, :n] + fx.T @ Vxx @ fx
            Quu = H[n:, n:] + fu.T @ Vxx @ fu + mu * torch.eye(m, dtype=DT)
            Qux = H[n:, :n] + fu.T @ Vxx @ fx
            ks[k] = -torch.linalg.solve(Quu, Qu)
            Ks[k] = -torch.linalg.solve(Quu, Qux)
            Vx = Qx + Ks[k].T @ Quu @ ks[k] + Ks[k].T @ Qu + Qux.T @ ks[k]
            Vxx = Qxx + Ks[k].T @ Quu @ Ks[k] + Ks[k].T @ Qux + Qux.T @ Ks[k]
            Vxx = 0.5 * (Vxx + Vxx.T)
        for alpha in (1.0, 0.5, 0.25, 0.1, 0.05, 0.01):
            xs, us = [x0], []
            for k in range(N):
                us.append(U[k] + alpha * ks[k] + Ks[k] @ (xs[-1] - X[k]))
                xs.append(f(xs[-1], us[-1]))
            Un = torch.stack(us)
            Xn, Jn = rollout(Un)
            if Jn < J:
                break
        else:
            mu *= 10.0
            continue
        mu = max(mu / 10.0, 1e-6)
        done = abs(J - Jn) < 1e-6 * abs(J)
        X, U, J = Xn, Un, Jn
        if done:
            return -J, it, "converged"
    return -J, it, "budget"


def plain_ilqr_batched(sw, x0: torch.Tensor, targets: torch.Tensor, U: torch.Tensor,
                       budget: float):
    """The same textbook iLQR for B problems at once, the way a researcher would batch it:
    ``torch.func.vmap`` over the problems of the per-step ``jacfwd`` / ``hessian`` / ``grad``
    (still a Python loop over time), a Python line search over step sizes with a per-problem
    acceptance and ``mu``, stop per problem on a small relative improvement."""
    from rhddp.swimmer.reward import reward_from_offset

    B, n, m = x0.shape[0], sw.state_dim, sw.action_dim

    def f(x, u):
        return sw.step(x[None], u[None], check=False)[0]

    def c(z, tg):
        x, u = z[:n], z[n:]
        return -reward_from_offset(tg - sw.nose(x[None], check=False)[0], u)

    def cf(x, tg):
        return -reward_from_offset(tg - sw.nose(x[None], check=False)[0], x[:0])

    jac = torch.func.vmap(torch.func.jacfwd(f, argnums=(0, 1)))
    grad = torch.func.vmap(torch.func.grad(c))
    hess = torch.func.vmap(torch.func.hessian(c))
    grad_f = torch.func.vmap(torch.func.grad(cf))
    hess_f = torch.func.vmap(torch.func.hessian(cf))

    def rollout(U):
        xs, J = [x0], torch.zeros(B, dtype=DT)
        for k in range(N):
            J = J + torch.func.vmap(c)(torch.cat([xs[-1], U[:, k]], -1), targets)
            xs.append(sw.step(xs[-1], U[:, k], check=False))
        return torch.stack(xs, 1), J + torch.func.vmap(cf)(xs[-1], targets)

    X, J = rollout(U)
    mu = torch.full((B,), 1e-6, dtype=DT)
    running = torch.ones(B, dtype=torch.bool)
    iters = torch.zeros(B, dtype=torch.long)
    t0, it = time.perf_counter(), 0
    eye = torch.eye(m, dtype=DT)
    while time.perf_counter() - t0 < budget and it < 200 and bool(running.any()):
        it += 1
        iters += running.long()
        Vx, Vxx = grad_f(X[:, N], targets), hess_f(X[:, N], targets)
        ks, Ks = [None] * N, [None] * N
        for k in range(N - 1, -1, -1):
            fx, fu = jac(X[:, k], U[:, k])
            z = torch.cat([X[:, k], U[:, k]], -1)
            g, H = grad(z, targets), hess(z, targets)
            fxT, fuT = fx.transpose(1, 2), fu.transpose(1, 2)
            Qx = g[:, :n] + (fxT @ Vx[..., None])[..., 0]
            Qu = g[:, n:] + (fuT @ Vx[..., None])[..., 0]
            Qxx = H[:, :n, :n] + fxT @ Vxx @ fx
            Quu = H[:, n:, n:] + fuT @ Vxx @ fu + mu[:, None, None] * eye
            Qux = H[:, n:, :n] + fuT @ Vxx @ fx
            ks[k] = -torch.linalg.solve(Quu, Qu)
            Ks[k] = -torch.linalg.solve(Quu, Qux)
            KT = Ks[k].transpose(1, 2)
            Vx = Qx + (KT @ Quu @ ks[k][..., None])[..., 0] + (KT @ Qu[..., None])[..., 0] \
                + (Qux.transpose(1, 2) @ ks[k][..., None])[..., 0]
            Vxx = Qxx + KT @ Quu @ Ks[k] + KT @ Qux + Qux.transpose(1, 2) @ Ks[k]
            Vxx = 0.5 * (Vxx + Vxx.transpose(1, 2))
        accepted = torch.zeros(B, dtype=torch.bool)
        Xn, Un, Jn = X.clone(), U.clone(), J.clone()
        for alpha in (1.0, 0.5, 0.25, 0.1, 0.05, 0.01):
            xs, us = [x0], []
            for k in range(N):
                du = (Ks[k] @ (xs[-1] - X[:, k])[..., None])[..., 0]
                us.append(U[:, k] + alpha * ks[k] + du)
                xs.append(sw.step(xs[-1], us[-1], check=False))
            Xa, Ja = rollout(torch.stack(us, 1))
            take = running & ~accepted & (Ja < J)
            Xn[take], Un[take], Jn[take] = Xa[take], torch.stack(us, 1)[take], Ja[take]
            accepted |= take
            if bool((accepted | ~running).all()):
                break
        mu = torch.where(accepted, torch.clamp(mu / 10.0, min=1e-6), mu * 10.0)
        done = accepted & ((J - Jn).abs() < 1e-6 * J.abs())
        X, U, J = Xn, Un, Jn
        running &= ~done & (mu < 1e10)
    return (-J).tolist(), iters.tolist(), "running" if bool(running.any()) else "converged"


def bench_plain_batched(d: int, B: int, budget: float) -> str:
    sw, task, x0, U0 = make(d, B)
    t = time.perf_counter()
    rewards, iters, status = plain_ilqr_batched(sw, x0, task.target, U0.clone(), budget)
    wall = time.perf_counter() - t
    name = "plain iLQR, vmap batch"
    return row(name, d, B, wall, iters, rewards, "budget" if status == "running" else status,
               batched=True)


def bench_plain(d: int, B: int, budget: float) -> str:
    _, task1, x0, U0 = make(d, B)
    rewards, iters, statuses = [], [], []
    t = time.perf_counter()
    for b in range(B):  # the way a researcher would: one problem at a time
        task = SwimmerTask(task1.swimmer, task1.target[b])
        r, it, s = plain_ilqr(task, x0[b], U0[b].clone(), budget)
        rewards.append(r)
        iters.append(it)
        statuses.append(s)
    wall = time.perf_counter() - t
    return row("plain torch.func iLQR", d, B, wall, iters, rewards, " ".join(sorted(set(statuses))))


# --------------------------------------------------------------------------- L-BFGS-B


def bench_lbfgs(d: int, B: int, budget: float) -> str:
    import numpy as np
    from scipy.optimize import minimize

    _, task1, x0, U0 = make(d, B)
    rewards, iters = [], []
    t = time.perf_counter()
    for b in range(B):
        task = SwimmerTask(task1.swimmer, task1.target[b])

        def fun(u_flat, task=task, b=b):
            U = torch.tensor(u_flat, dtype=DT).view(N, d - 1).requires_grad_()
            x, J = x0[b : b + 1], 0.0
            for k in range(N):
                J = J + task.reward(x, U[k : k + 1])[0]
                x = task.step(x, U[k : k + 1])
            J = J + task.final_reward(x)[0]
            (g,) = torch.autograd.grad(-J, U)
            return float(-J), g.detach().numpy().ravel().astype(np.float64)

        t_b = time.perf_counter()
        state = {"it": 0}

        def callback(intermediate_result, t_b=t_b, state=state):
            state["it"] += 1
            if time.perf_counter() - t_b > budget:
                raise StopIteration

        out = minimize(fun, U0[b].numpy().ravel(), jac=True, method="L-BFGS-B",
                       callback=callback, options={"maxiter": 2000, "gtol": 1e-9})  # fmt: skip
        rewards.append(-float(out.fun))
        iters.append(state["it"])
    wall = time.perf_counter() - t
    return row("scipy L-BFGS-B", d, B, wall, iters, rewards)


def bench_mpc(d: int, B: int, budget: float) -> str:
    """locuslab's mpc.pytorch on the same problem: its box-DDP/iLQR with autograd dynamics
    Jacobians (``GradMethods.AUTO_DIFF``) and autograd cost Hessians, no control bounds.

    Its cost is one module applied at every one of T time steps to ``[x_t, u_t]``, so T = N+1
    with cost ``-reward(x, u)``: at t = N that is ``-final_reward(x_N) + cu |u_N|^2`` (the
    swimmer task's final reward is the state part of the step reward), minimized by
    ``u_N = 0``, so its optimum is ours. It is called one LQR iteration at a time, warm-started
    with its last controls, until the budget runs out or the reward stops improving
    (relative change < 1e-9), so its iterations can be timed and cut off like the others'.
    """
    try:
        import mpc  # noqa: F401
        from mpc import mpc as mpc_mod
    except Exception as exc:  # noqa: BLE001 - report whatever prevents it from running
        return f"| {d:2d} | {B:3d} | mpc.pytorch | not run: {type(exc).__name__}: {exc} |"
    _, task, x0, U0 = make(d, B)
    n, m = task.state_dim, task.action_dim

    class Dynamics(torch.nn.Module):
        def forward(self, x, u):
            return task.step(x, u)

    class Cost(torch.nn.Module):
        def forward(self, tau):
            return -task.reward(tau[..., :n], tau[..., n:])

    def reward(U):  # (T, B, m) -> (B,) our objective of the first N controls
        x, J = x0, torch.zeros(B, dtype=DT)
        for k in range(N):
            J = J + task.reward(x, U[k])
            x = task.step(x, U[k])
        return J + task.final_reward(x)

    u = torch.zeros(N + 1, B, m, dtype=DT)
    with torch.no_grad():
        J = reward(u)
    it, status, t = 0, "budget", time.perf_counter()
    try:
        while time.perf_counter() - t < budget and it < 200:
            solver = mpc_mod.MPC(n, m, N + 1, u_init=u, lqr_iter=1, n_batch=B,
                                 grad_method=mpc_mod.GradMethods.AUTO_DIFF,
                                 exit_unconverged=False, backprop=False, verbose=-1)
            _, u_new, _ = solver(x0, Cost(), Dynamics())
            u_new = u_new.detach()
            with torch.no_grad():
                J_new = reward(u_new)
            it += 1
            if not bool(torch.isfinite(J_new).all()):
                status = "non-finite"
                break
            done = bool(((J_new - J).abs() <= 1e-9 * J.abs()).all())
            u, J = u_new, J_new
            if done:
                status = "stalled"
                break
    except Exception as exc:  # noqa: BLE001 - report the peer's failure plainly
        wall = time.perf_counter() - t
        return (f"| {d:2d} | {B:3d} | mpc.pytorch | crashed after {it} iterations "
                f"({wall:.1f} s): {type(exc).__name__}: {str(exc)[:80]} |")
    wall = time.perf_counter() - t
    return row("mpc.pytorch (AUTO_DIFF)", d, B, wall, [it] * B, J.tolist(), status,
               batched=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 64])
    ap.add_argument("--peers", nargs="*", default=["plain", "plain-batched", "mpc", "lbfgs"])
    ap.add_argument("--peer-budget", type=float, default=20.0, help="seconds per problem")
    ap.add_argument("--repeats", type=int, default=5,
                    help="batch 1: the median of this many rhddp solves")
    ap.add_argument("--peer-max-batch", type=int, default=4,
                    help="peers solve at most this many problems of a batch")  # fmt: skip
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, numba threading layer "
          f"{os.environ.get('NUMBA_THREADING_LAYER')}, torch threads 1")  # fmt: skip
    print("| d | B | solver | ms/iteration | iterations | seconds | reward | prob*it/s | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for d in args.links:
        for B in args.batch:
            for q_model in ("derivatives", "collocation"):
                print(bench_ours(d, B, q_model, args.repeats if B == 1 else 1), flush=True)
            Bp = min(B, args.peer_max_batch)
            if "plain" in args.peers:
                print(bench_plain(d, Bp, args.peer_budget), flush=True)
            if "plain-batched" in args.peers:
                print(bench_plain_batched(d, B, args.peer_budget * min(B, 8)), flush=True)
            if "mpc" in args.peers:
                print(bench_mpc(d, Bp, args.peer_budget * Bp), flush=True)
            if "lbfgs" in args.peers:
                print(bench_lbfgs(d, Bp, args.peer_budget), flush=True)


if __name__ == "__main__":
    main()
