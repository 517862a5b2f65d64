"""The solver stands alone: ``rhddp.ddp`` imports nothing from the swimmer side, asks for a
problem's optional capabilities by protocol, and names its Q-models by an enum."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest
import torch

from rhddp.ddp import (
    CloudSamples,
    DDPSettings,
    FinalRewardDerivatives,
    LinearQuadraticProblem,
    PolicyRollout,
    Problem,
    QModel,
    Restrictable,
    RewardDerivatives,
    StepJacobians,
    capability,
    solve,
)
from rhddp.ddp.qmodel import Q_MODELS, CollocationModel, DerivativeModel

DDP_DIR = pathlib.Path(__file__).resolve().parents[1] / "rhddp" / "ddp"
#: what a module of rhddp/ddp may import from the rest of the package
ALLOWED = ("rhddp.ddp", "rhddp._lazy")


def _rhddp_imports(path: pathlib.Path) -> list[str]:
    """Every ``rhddp...`` module that ``path`` imports (at any depth, relative ones resolved)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.split(".")[0] == "rhddp"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the package rhddp.ddp
                base = ".".join(["rhddp", "ddp"][: 3 - node.level])
                out.append(f"{base}.{node.module}" if node.module else base)
            elif node.module and node.module.split(".")[0] == "rhddp":
                out.append(node.module)
    return out


@pytest.mark.parametrize("path", sorted(DDP_DIR.glob("*.py")), ids=lambda p: p.name)
def test_ddp_modules_import_only_the_solver_package(path):
    bad = [m for m in _rhddp_imports(path)
           if not any(m == a or m.startswith(a + ".") for a in ALLOWED)]
    assert not bad, f"{path.name} imports {bad} (rhddp.ddp must not depend on the swimmer)"


def test_the_import_graph_check_sees_a_swimmer_import(tmp_path):
    """The check above can fail: a module importing the swimmer is reported."""
    bad = tmp_path / "bad.py"
    bad.write_text("from rhddp.swimmer import Swimmer\nimport rhddp.problem\n")
    assert _rhddp_imports(bad) == ["rhddp.swimmer", "rhddp.problem"]


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=DDP_DIR.parents[1])
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_solving_a_linear_quadratic_problem_leaves_the_swimmer_unimported():
    out = _run(
        "import sys, torch\n"
        "from rhddp.ddp import LinearQuadraticProblem, solve\n"
        "I = torch.eye(2, dtype=torch.float64)\n"
        "p = LinearQuadraticProblem(I, I[:, :1], I, I[:1, :1])\n"
        "r = solve(p, torch.ones(1, 2, dtype=torch.float64), torch.zeros(1, 5, 1,"
        " dtype=torch.float64))\n"
        "print(r.status[0].name, sorted(m for m in sys.modules if m.startswith('rhddp')))\n"
    )
    status, _, modules = out.partition(" ")
    assert status == "CONVERGED"
    assert "swimmer" not in modules and "rhddp.problem" not in modules, modules


def test_settings_import_without_torch():
    assert _run("import sys, rhddp.ddp.settings; print('torch' in sys.modules)") == "False"


class _Plain:
    """A problem with the three required methods only."""

    state_dim, action_dim = 1, 1

    def step(self, x, u):
        return x + u

    def reward(self, x, u):
        return -(x**2).sum(-1) - (u**2).sum(-1)

    def final_reward(self, x):
        return -(x**2).sum(-1)


def test_capabilities_are_asked_for_by_protocol():
    lq = LinearQuadraticProblem(torch.eye(1), torch.eye(1), torch.eye(1), torch.eye(1))
    plain = _Plain()
    assert isinstance(plain, Problem) and isinstance(lq, Problem)
    assert capability(lq, Restrictable) is lq
    for kind in (Restrictable, StepJacobians, RewardDerivatives, FinalRewardDerivatives,
                 PolicyRollout, CloudSamples):
        assert capability(plain, kind) is None, kind


def test_a_problem_without_capabilities_is_solved_like_one_with_them():
    """The plain problem (autodiff, full rebuilds) and the same LQ problem reach the same
    optimum: capabilities change how, not what."""
    x0 = torch.tensor([[1.0], [-2.0]], dtype=torch.float64)
    U0 = torch.zeros(2, 6, 1, dtype=torch.float64)
    I = torch.eye(1, dtype=torch.float64)
    a = solve(_Plain(), x0, U0)
    b = solve(LinearQuadraticProblem(I, I, 2 * I, 2 * I), x0, U0)
    torch.testing.assert_close(a.U, b.U, rtol=1e-8, atol=1e-10)


def test_q_models_are_an_enum_with_a_registry():
    assert set(Q_MODELS) == set(QModel)
    assert Q_MODELS[QModel.derivatives] is DerivativeModel
    assert Q_MODELS[QModel.collocation] is CollocationModel
    st = DDPSettings(q_model="collocation")
    assert st.q_model is QModel.collocation and st.q_model == "collocation"
    with pytest.raises(ValueError, match="q_model must be one of 'derivatives', 'collocation', "
                                         "got 'newton'"):
        DDPSettings(q_model="newton")
