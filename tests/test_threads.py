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


def test_run_parallel_runs_every_chunk_and_reraises():
    """``run_parallel`` calls the function once per argument tuple (the first on the calling
    thread), returns after all of them, and re-raises a chunk's exception after waiting for
    the others."""
    import threading

    from rhddp._threads import run_parallel

    seen: list[tuple[int, int]] = []
    lock = threading.Lock()

    def chunk(a: int, b: int) -> None:
        with lock:
            seen.append((a, b, threading.get_ident()))

    spans = [(0, 3), (3, 5), (5, 9)]
    run_parallel(chunk, spans)
    assert sorted(s[:2] for s in seen) == spans
    assert seen and any(s[2] == threading.get_ident() for s in seen if s[:2] == (0, 3))

    def failing(a: int, b: int) -> None:
        chunk(a, b)
        if a == 3:
            raise ValueError(f"chunk {a}")

    seen.clear()
    with pytest.raises(ValueError, match="chunk 3"):
        run_parallel(failing, spans)
    assert sorted(s[:2] for s in seen) == spans


def test_run_parallel_works_in_a_forked_child():
    """A child forked after the pool started gets a pool of its own (the parent's threads do
    not exist there): the call returns instead of waiting forever."""
    import multiprocessing

    from rhddp._threads import run_parallel

    run_parallel(lambda a: None, [(0,), (1,)])  # the parent's pool exists
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child_sum, args=(q,))
    p.start()
    p.join(60)
    assert p.exitcode == 0 and q.get(timeout=5) == 6


def _child_sum(q) -> None:
    from rhddp._threads import run_parallel

    out = [0, 0, 0]

    def put(i: int) -> None:
        out[i] = i + 1

    run_parallel(put, [(0,), (1,), (2,)])
    q.put(sum(out))


def test_no_numba_parallel_loops_in_the_package():
    """The kernels thread through ``run_parallel``, not numba ``parallel=True`` loops, whose
    compilation costs more than the kernel they call (docs/design.md §2): none in the package."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "rhddp"
    hits = [f"{p.relative_to(root)}:{i + 1}" for p in sorted(root.rglob("*.py"))
            for i, line in enumerate(p.read_text().splitlines())
            if re.search(r"jit\(.*parallel\s*=\s*True|numba\.prange\(", line)]
    assert hits == []


def test_run_parallel_inside_a_chunk_and_with_nothing_to_run():
    """A chunk that itself asks for chunks gets them run on its own thread (no pool thread
    waits for a pool it occupies), and an empty list runs nothing."""
    import threading

    from rhddp._threads import run_parallel

    done: list[int] = []

    def inner(i: int) -> None:
        done.append(i)

    def outer(i: int) -> None:
        run_parallel(inner, [(10 * i + j,) for j in range(3)])

    t = threading.Thread(target=run_parallel, args=(outer, [(1,), (2,), (3,)]), daemon=True)
    t.start()
    t.join(30)
    assert not t.is_alive() and sorted(done) == [10, 11, 12, 20, 21, 22, 30, 31, 32]
    run_parallel(inner, [])
    assert len(done) == 9
