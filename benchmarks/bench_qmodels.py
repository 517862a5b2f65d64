"""Cheaper Q-models against collocation: iterations to the receding tolerance (at most 30) and
the objective reached, at warm re-solves of the deadline episode (``bench_deadline.py``: 10
links, converged ``MPCController``, the target 3 m to the side of the nose at step 110), each
solved from the same state and warm start by collocation (the default), Gauss–Newton
derivatives, derivatives with the full second-order term ``V'_x · F_zz``, and Gauss–Newton
plus the second-order term of the target entries only (whose dependence on the state is known
in closed form).

    python benchmarks/bench_qmodels.py [--links 10] [--at 1 5 20 60 110 111 115 152 153 155]
        [--jump 110] [--threads 1] [--out FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
from unittest import mock

import torch
from _common import jumped_target, report, set_threads

from rhddp import MPCController, RecedingSettings
from rhddp.ddp import solve
from rhddp.settings import default_ddp
from rhddp.swimmer import Swimmer, base_task, to_internal

#: Most iterations of each model's solve.
MAX_ITERATIONS = 30
#: The warm re-solves checked by default: swimming, the jump (110) and after, the arrival.
STEPS = (1, 5, 20, 60, 110, 111, 115, 152, 153, 155)


def _second_order_model(part: str):
    """A :class:`DerivativeModel` with the ``V'_x · F_zz`` term of the next state's entries
    ``part`` (``"all"`` or ``"target"``: only ``z'[:2]``), ``F_zz`` by central differences
    (h = 1e-5) of the swimmer task's complex-step Jacobians."""
    from rhddp.ddp.qmodel import DerivativeModel

    class Model(DerivativeModel):
        @classmethod
        def build(cls, problem, X, U, settings, context, kernels=None):
            return cls(problem, X, U)

        def __init__(self, problem, X, U, *, second_order=False):
            super().__init__(problem, X, U)
            n, h = X.shape[-1], 1e-5
            Z = torch.cat([X[:, :-1], U], -1)
            eye = torch.eye(Z.shape[-1], dtype=Z.dtype)

            def jac(Zs):
                _, F_x, F_u = problem.step_jacobians(Zs[..., :n].contiguous(),
                                                     Zs[..., n:].contiguous())
                return torch.cat([F_x, F_u], -1)

            F_zz = ((jac(Z.unsqueeze(2) + h * eye) - jac(Z.unsqueeze(2) - h * eye)) / (2 * h))
            F_zz = F_zz.permute(0, 1, 3, 4, 2)  # (B, N, n, n+m, n+m)
            self.F_zz = 0.5 * (F_zz + F_zz.transpose(-1, -2))
            if part == "target":
                self.F_zz[:, :, 2:] = 0.0
    return Model


def model_check(d: int, steps: tuple[int, ...], jump: int) -> list[str]:
    """Does a Q-model cheaper than the full quadratic fit converge like it? At the
    warm re-solves ``steps`` of the deadline episode (converged MPC, target jump at ``jump``),
    each model solves the same problem (state and warm start) to the receding tolerance, at
    most 30 iterations: collocation (the default), Gauss–Newton derivatives, derivatives with
    the full second-order term, and Gauss–Newton plus the second-order term of the target
    entries only (whose dependence on the state is known in closed form)."""
    from rhddp.ddp.qmodel import Q_MODELS
    from rhddp.ddp.settings import QModel

    sw = Swimmer(d)
    mpc = MPCController(sw, RecedingSettings())
    x, tg = base_task(sw)
    x = sw.step(x, mpc(to_internal(sw, x, tg)).u)
    cases = []
    for t in range(max(steps) + 1):
        if t == jump:
            tg = jumped_target(sw, x)
        z = to_internal(sw, x, tg)
        U_warm = mpc.U.clone()
        u = mpc(z).u
        if t in steps:
            cases.append((t, z, U_warm))
        x = sw.step(x, u)
    base = dataclasses.replace(default_ddp(), max_iterations=MAX_ITERATIONS)
    models = (("collocation", "collocation", None), ("Gauss–Newton", "derivatives", None),
              ("full second order", "derivatives", "all"),
              ("Gauss–Newton + target part", "derivatives", "target"))
    lines = [f"Iterations to the receding tolerance (at most 30) of warm re-solves of the {d}-link "
             f"deadline episode (target jump at step {jump}); the objective J reached.", "",
             "| step | " + " | ".join(name for name, _, _ in models) + " |",
             "|---|" + "---|" * len(models)]
    for t, z, U_warm in cases:
        cells = []
        for _, q_model, part in models:
            patch = (mock.patch.dict(Q_MODELS, {QModel.derivatives: _second_order_model(part)})
                     if part else contextlib.nullcontext())
            with patch:
                r = solve(mpc.task, z, U_warm, dataclasses.replace(base, q_model=q_model))
            tag = "" if r.status[0].name == "CONVERGED" else " (not converged)"
            cells.append(f"{int(r.iterations[0])}{tag}, J = {float(r.total_reward[0]):.6f}")
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--at", type=int, nargs="+", default=list(STEPS),
                    help="the episode's warm steps whose re-solves are checked")
    ap.add_argument("--jump", type=int, default=110, help="the step the target jumps at")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the table here (markdown)")
    args = ap.parse_args()
    set_threads(args.threads)
    report([model_check(args.links, tuple(args.at), args.jump)], args.threads, args.out)


if __name__ == "__main__":
    main()
