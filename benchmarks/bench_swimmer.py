"""Swimmer RK4 steps per second: numba kernel, eager torch, and a plainly written baseline.

For d links, batch sizes and dtypes, times ``Swimmer.step`` (one classical RK4 step of
``dt``) on the numba backend ("auto" with plain CPU tensors) and the eager torch backend, side
by side in the same run with a straightforward baseline: per state, form the dense
``(2+d) × (2+d)`` generalized mass matrix and the Euler–Lagrange right-hand side with batched
torch ops, call batched ``torch.linalg.solve``, and step with ``rhddp.integrators.rk4_step``.
The baseline is checked against ``Swimmer`` (1e-10 in float64) before anything is timed.

Reported: swimmer-steps per second (batch / time of one batched step), the median over
repeats, and the speed-up over the baseline, for 1 and 2 threads (``torch.set_num_threads``
and ``numba.set_num_threads`` together).

    python benchmarks/bench_swimmer.py                 # full table (a few minutes)
    python benchmarks/bench_swimmer.py --quick         # d 3 and 10, batch 1 and 4096, f64
    python benchmarks/bench_swimmer.py --out bench.md  # also write the table to a file
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # busy-waiting OpenMP ruins shared machines

import numba  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as tnf  # noqa: E402

from rhddp import Swimmer  # noqa: E402
from rhddp.integrators import rk4_step  # noqa: E402

DTYPES = {"float64": torch.float64, "float32": torch.float32}


class DenseBaseline:
    """The straightforward swimmer: dense mass matrix + right-hand side, generic solve.

    Written from docs/design.md §2 with ``x_i = c + Σ_j B_ij l_j t̂_j`` (``c`` the CoM):
    ``L = ½ M |ċ|² + ½ Σ_jk G_jk l_j l_k cos(θ_j − θ_k) θ̇_j θ̇_k + ½ Σ I_j θ̇_j²`` with
    ``G = Bᵀ diag(m) B``, so the angular mass matrix is ``H_jk = G_jk l_j l_k cos(θ_j − θ_k)
    + δ_jk I_j`` and the velocity terms are ``Σ_k G_jk l_j l_k sin(θ_j − θ_k) θ̇_k²``. The drag
    enters as ``∂D/∂q̇ = Σ_i (∂ẋ_i/∂q̇)ᵀ F_i`` plus the drag torques, the joint torques as
    ``τ_j − τ_{j−1}``.
    """

    def __init__(self, sw: Swimmer):
        d, dt = sw.n_links, sw.dtype
        self.d = d
        lengths, masses = sw.link_length.double(), sw.link_mass.double()
        # coefficient of l_j t̂_j in x_i − x_1, from the joint rule
        # x_{i+1} − x_i = ½ l_i t̂_i + ½ l_{i+1} t̂_{i+1}
        A = torch.zeros(d, d, dtype=torch.float64)
        for i in range(1, d):
            A[i] = A[i - 1]
            A[i, i - 1] += 0.5
            A[i, i] += 0.5
        B = A - (masses @ A / masses.sum())[None, :]
        G = B.T @ torch.diag(masses) @ B
        self.l = lengths.to(dt)
        self.Bl = (B * lengths[None, :]).to(dt)  # ∂x_i/∂(θ_j-direction) = B_ij l_j e_j
        self.B = B.to(dt)
        self.LL = (G * lengths[:, None] * lengths[None, :]).to(dt)
        self.I_diag = torch.diag(masses * lengths**2 / 12).to(dt)
        self.M = float(masses.sum())
        self.kn_l = (sw.kn * lengths).to(dt)
        self.kt_l = (sw.kt * lengths).to(dt)
        self.rot = (sw.kn * lengths**3 / 12).to(dt)
        self.dt = sw.dt
        self.dtype = dt

    def f(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``x: (B, 4+2d)``, ``u: (B, d−1)`` -> ``xdot (B, 4+2d)``."""
        d = self.d
        th, v, w = x[:, 2 : 2 + d], x[:, 2 + d : 4 + d], x[:, 4 + d :]
        c, s = torch.cos(th), torch.sin(th)
        diff = th[:, :, None] - th[:, None, :]
        mass = torch.zeros(x.shape[0], 2 + d, 2 + d, dtype=x.dtype)
        mass[:, 0, 0] = self.M
        mass[:, 1, 1] = self.M
        mass[:, 2:, 2:] = self.LL * torch.cos(diff) + self.I_diag
        velocity_terms = (self.LL * torch.sin(diff) * (w * w)[:, None, :]).sum(-1)
        t_hat = torch.stack((c, s), -1)
        n_hat = torch.stack((s, -c), -1)
        e = torch.stack((-s, c), -1)
        vel = v[:, None, :] + torch.einsum("ij,bjk->bik", self.Bl, w[..., None] * e)
        vn = (vel * n_hat).sum(-1, keepdim=True)
        vt = (vel * t_hat).sum(-1, keepdim=True)
        F = -self.kn_l[:, None] * vn * n_hat - self.kt_l[:, None] * vt * t_hat
        Q_theta = self.l * (e * torch.einsum("ij,bik->bjk", self.B, F)).sum(-1)
        tau = tnf.pad(u, (1, 1))
        Q_theta = Q_theta - self.rot * w + tau[:, 1:] - tau[:, :-1] - velocity_terms
        rhs = torch.cat((F.sum(1), Q_theta), -1)
        qdd = torch.linalg.solve(mass, rhs)
        return torch.cat((x[:, 2 + d :], qdd), -1)

    def step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return rk4_step(self.f, x, u, self.dt)


def random_inputs(sw: Swimmer, batch: int, seed: int):
    rng = np.random.default_rng(seed)
    d = sw.n_links
    x = np.concatenate((rng.normal(size=(batch, 2)), rng.uniform(-np.pi, np.pi, (batch, d)),
                        rng.normal(size=(batch, 2 + d))), -1)
    u = rng.normal(size=(batch, d - 1))
    return torch.from_numpy(x).to(sw.dtype), torch.from_numpy(u).to(sw.dtype)


def check_baseline(d: int, dtype: torch.dtype) -> float:
    """Relative max difference of the baseline's f and step from Swimmer's; raises if too big."""
    rng = np.random.default_rng(d)
    kw = dict(link_length=rng.uniform(0.5, 1.5, d).tolist(),
              link_mass=rng.uniform(0.5, 2.0, d).tolist())
    sw = Swimmer(d, **kw, dtype=dtype)
    base = DenseBaseline(sw)
    x, u = random_inputs(sw, 64, seed=d)
    err = 0.0
    for a, b in ((base.f(x, u), sw.dynamics(x, u)), (base.step(x, u), sw.step(x, u))):
        err = max(err, float((a - b).abs().max()) / max(1.0, float(b.abs().max())))
    tol = 1e-10 if dtype == torch.float64 else 1e-3
    if not err <= tol:
        raise AssertionError(f"baseline disagrees with Swimmer (d={d}, {dtype}): {err:.2e}")
    return err


def time_steps(step, x, u, repeats: int, min_time: float) -> float:
    """Median seconds per call of ``step(x, u)`` over ``repeats`` timed blocks."""
    step(x, u)  # warm-up (and compilation)
    t0 = time.perf_counter()
    step(x, u)
    once = max(time.perf_counter() - t0, 1e-7)
    calls = max(1, int(min_time / once))
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            step(x, u)
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def fmt(rate: float) -> str:
    return f"{rate:.3g}" if rate < 1e3 else f"{rate:.2e}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    p.add_argument("--batch", type=int, nargs="+", default=[1, 64, 4096])
    p.add_argument("--dtype", nargs="+", choices=list(DTYPES), default=["float64", "float32"])
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--repeats", type=int, default=7, help="timed blocks per case (median)")
    p.add_argument("--min-time", type=float, default=0.2, help="seconds per timed block")
    p.add_argument("--quick", action="store_true",
                   help="d 3 and 10, batch 1 and 4096, float64, 3 short repeats")
    p.add_argument("--no-baseline", action="store_true", help="skip the (slow) baseline")
    p.add_argument("--out", help="also write the markdown table to this file")
    args = p.parse_args(argv)
    if args.quick:
        args.links, args.batch, args.dtype = [3, 10], [1, 4096], ["float64"]
        args.repeats, args.min_time = 3, 0.05
    max_threads = numba.config.NUMBA_NUM_THREADS
    threads = [t for t in args.threads if 1 <= t <= max_threads]

    for d in args.links:  # agreement first: a fast wrong answer is worth nothing
        for name in args.dtype:
            err = check_baseline(d, DTYPES[name])
            print(f"baseline vs Swimmer, d={d} {name}: relative max diff {err:.1e}",
                  file=sys.stderr)

    header = ("| d | batch | dtype | threads | baseline steps/s | torch steps/s | numba steps/s "
              "| torch / baseline | numba / baseline |")
    rows = [header, "|" + "---|" * 9]
    for d in args.links:
        for name in args.dtype:
            dtype = DTYPES[name]
            fast = Swimmer(d, dtype=dtype)
            slow = Swimmer(d, dtype=dtype, backend="torch")
            base = DenseBaseline(fast)
            for batch in args.batch:
                x, u = random_inputs(fast, batch, seed=batch)
                for t in threads:
                    torch.set_num_threads(t)
                    numba.set_num_threads(t)
                    rate = {}
                    impls = {"torch": slow.step, "numba": fast.step}
                    if not args.no_baseline:
                        impls["baseline"] = base.step
                    for label, step in impls.items():
                        rate[label] = batch / time_steps(step, x, u, args.repeats, args.min_time)
                    b = rate.get("baseline")
                    ratios = [f"{rate[k] / b:.1f}×" if b else "–" for k in ("torch", "numba")]
                    row = (f"| {d} | {batch} | {name} | {t} | {fmt(b) if b else '–'} "
                           f"| {fmt(rate['torch'])} | {fmt(rate['numba'])} "
                           f"| {ratios[0]} | {ratios[1]} |")
                    rows.append(row)
                    print(row, flush=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    meta = (f"\ntorch {torch.__version__}, numba {numba.__version__}, python "
            f"{platform.python_version()}, {os.cpu_count()} CPUs, "
            f"load average {load[0]:.1f} at the end; median of {args.repeats} blocks of "
            f">= {args.min_time} s; steps/s = swimmer-steps (batch × RK4 steps) per second.")
    table = "\n".join(rows) + "\n" + meta + "\n"
    print("\n" + table)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
