"""``import rhddp`` sets a safe OpenMP wait policy for a user who has not chosen one, before
torch starts its thread pool (:mod:`rhddp._threads`). Each case runs in a fresh interpreter
whose environment has (or lacks) the variable."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Records the policy in the environment at the moment torch is first imported.
WATCH_TORCH = """
import importlib.abc, os, sys
seen = {}
class Watch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "torch" and "torch" not in seen:
            seen["torch"] = os.environ.get("OMP_WAIT_POLICY")
        return None
sys.meta_path.insert(0, Watch())
"""


def _run(code: str, policy: str | None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if policy is not None:
        env["OMP_WAIT_POLICY"] = policy
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, env=env)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_import_rhddp_sets_passive_when_unset():
    code = "import os, rhddp; print(os.environ.get('OMP_WAIT_POLICY'))"
    assert _run(code, None) == ["PASSIVE"]


@pytest.mark.parametrize("policy", ["ACTIVE", "passive"])
def test_a_users_policy_is_kept(policy):
    code = "import os, rhddp; print(os.environ.get('OMP_WAIT_POLICY'))"
    assert _run(code, policy) == [policy]


def test_the_policy_is_set_before_torch_is_imported():
    """A submodule that imports torch (the swimmer) imports the package first, so torch's
    OpenMP runtime starts with the policy in the environment."""
    code = WATCH_TORCH + (
        "import rhddp.swimmer.model\n"
        "print(seen.get('torch'), 'torch' in sys.modules)\n")
    assert _run(code, None) == ["PASSIVE", "True"]


def test_importing_the_package_imports_no_torch():
    """Setting the policy costs nothing: the package itself stays torch-free."""
    code = "import sys, rhddp; print('torch' in sys.modules)"
    assert _run(code, None) == ["False"]
