"""The batched solver agrees with the slow unbatched reference DDP on small problems."""

from __future__ import annotations

import pytest
import torch
from reference_ddp import Cliff, Pendulum, Unicycle, reference_solve

from rhddp.ddp import DDPSettings, solve

DT = torch.float64


def _problems():
    return {
        "pendulum": (Pendulum(), torch.tensor([0.0, 0.0], dtype=DT), torch.zeros(10, 1, dtype=DT)),
        "unicycle": (
            Unicycle(torch.tensor([1.0, 0.5], dtype=DT)),
            torch.tensor([0.0, 0.0, 0.3, 0.0], dtype=DT),
            torch.zeros(12, 2, dtype=DT),
        ),
        "cliff": (Cliff(), torch.tensor([0.0], dtype=DT), torch.zeros(5, 1, dtype=DT)),
    }


SETTINGS = {
    "gauss-newton": DDPSettings(q_model="derivatives", max_iterations=40),
    "full DDP": DDPSettings(q_model="derivatives", second_order=True, max_iterations=40),
    "collocation": DDPSettings(q_model="collocation", max_iterations=40, collocation_scale=1e-2),
    "collocation symmetric": DDPSettings(
        q_model="collocation",
        max_iterations=40,
        collocation_scale=3e-2,
        collocation_pattern="symmetric",
    ),  # fmt: skip
    "damped start": DDPSettings(q_model="derivatives", max_iterations=40, mu_init=10.0),
}


FAST = {
    ("pendulum", "gauss-newton"),
    ("pendulum", "collocation"),
    ("unicycle", "full DDP"),
    ("unicycle", "collocation symmetric"),
    ("cliff", "damped start"),
}
CASES = [
    pytest.param(name, setting, marks=() if (name, setting) in FAST else pytest.mark.slow)
    for name in ("pendulum", "unicycle", "cliff")
    for setting in SETTINGS
]


@pytest.mark.parametrize(("name", "setting"), CASES)
def test_agrees_with_reference(name: str, setting: str) -> None:
    problem, x0, U0 = _problems()[name]
    st = SETTINGS[setting]
    ref = reference_solve(problem, x0, U0, st)
    res = solve(problem, x0[None], U0[None], st)
    assert res.status[0] is ref["status"]
    assert int(res.iterations[0]) == ref["iterations"]
    # the collocation fits differ in rounding only (scaled pseudo-inverse vs dense lstsq)
    tol = 1e-9 if st.q_model == "derivatives" else 1e-6
    assert float(res.total_reward[0]) == pytest.approx(ref["J"], rel=tol, abs=tol)
    torch.testing.assert_close(res.U[0], ref["U"], atol=tol, rtol=0)
    torch.testing.assert_close(res.X[0], ref["X"], atol=tol, rtol=0)
    torch.testing.assert_close(res.K[0], ref["K"], atol=tol * 100, rtol=tol)
    torch.testing.assert_close(res.k[0], ref["k"], atol=tol, rtol=0)
    if "Vxx" in ref:
        torch.testing.assert_close(res.Vx[0], ref["Vx"], atol=tol * 100, rtol=tol)
        torch.testing.assert_close(res.Vxx[0], ref["Vxx"], atol=tol * 100, rtol=tol)
