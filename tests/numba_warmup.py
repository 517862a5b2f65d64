"""Compile the package's numba kernels once, into their on-disk cache, before the test workers
start (docs/testing.md, "Compiled kernels in a fresh clone").

The kernels are ``@numba.njit(cache=True)``: each signature is compiled on its first call and
saved in the source's ``__pycache__``, where later processes load it. In a fresh clone the
cache is empty, and each pytest-xdist worker compiles the signatures its tests call. With
``RHDDP_TEST_WARMUP=1`` the root ``conftest.py`` calls :func:`warm_up` in the controller
process first, so the workers only load (off by default: on 2 cores it did not pay). It
drives the kernels through the public API with the argument types the tests use (float64
and float32 swimmers, complex-step Jacobians, batches of one and of many, serial and
threaded numba, internal and absolute coordinates, both Q-models, full DDP's second-order
terms, the environments' observation modes), not through the kernels' private functions:
a signature it misses is only compiled later, in a worker, as before.

    python tests/numba_warmup.py          # the same by hand, in two processes
    python tests/numba_warmup.py float64  # one part (PARTS); NUMBA_DEBUG_CACHE=1 lists saves
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path


def _swimmer(dtype) -> None:
    """Steps, Jacobians and solves of a 3-link swimmer: the kernel's serial (batch 1) and
    blocked (batch 64, and 300 for several blocks) paths, with both Q-models in both
    coordinates."""
    import dataclasses

    import torch

    from rhddp import MPCController, RecedingSettings
    from rhddp.ddp import DDPSettings, solve
    from rhddp.swimmer import Swimmer, SwimmerTask, check_divergence, to_internal

    sw = Swimmer(3, dtype=dtype)
    m = sw.n_links - 1
    x = sw.straight_state(batch_shape=(300,))  # several SIMD blocks: the threaded blocked step
    sw.step(x, torch.full((300, m), 0.1, dtype=dtype))
    for B in (1, 64):
        x = sw.straight_state(batch_shape=(B,))
        u = torch.full((B, m), 0.1, dtype=dtype)
        sw.dynamics(x, u)
        x1 = sw.step(x, u)
        sw.step_jacobians(x, u)
        check_divergence(sw, u, x1)
        task = SwimmerTask(sw, sw.nose(x) + torch.tensor([5.0, 1.0], dtype=dtype))
        for q_model in ("collocation", "derivatives"):
            solve(task, task.initial_state(x), torch.zeros(B, 8, m, dtype=dtype),
                  DDPSettings(q_model=q_model, max_iterations=2))
        if dtype == torch.float64:  # full DDP's compiled terms and sweep, both coordinates
            _second_order(task, x, B, m)
    if dtype == torch.float64:  # receding horizon runs in float64 (internal coordinates)
        for q_model in ("collocation", "derivatives"):
            st = RecedingSettings()
            st = dataclasses.replace(st, ddp=dataclasses.replace(st.ddp, q_model=q_model),
                                     horizon=8, first_iterations=2, warm_iterations=2)
            mpc = MPCController(sw, st)
            x = sw.straight_state(batch_shape=(1,))
            z = to_internal(sw, x, sw.nose(x) + torch.tensor([5.0, 1.0], dtype=dtype))
            for _ in range(2):
                mpc(z)


def _second_order(task, x, B: int, m: int) -> None:
    """Full DDP on the swimmer's compiled adjoint (rhddp.swimmer.kernel_adjoint): the fused
    sweep of a solve, the per-step terms and the per-sample reference passes."""
    import torch

    from rhddp.ddp import DDPSettings, solve
    from rhddp.swimmer import SwimmerTask
    from rhddp.swimmer import kernel_adjoint as ka

    for coordinates in ("absolute", "internal"):
        t = SwimmerTask(task.swimmer, task.target, coordinates=coordinates)
        z = t.initial_state(x)
        U = torch.zeros(B, 8, m, dtype=z.dtype)
        solve(t, z, U, DDPSettings(q_model="derivatives", second_order=True, max_iterations=2))
        t.step_second_order(z, U[:, 0], z)
        if B == 1:
            a = (z.numpy(), U[:, 0].numpy(), z.numpy())
            ka.step_vjp(t.swimmer.kernel, *a, internal=coordinates == "internal")
            ka.step_second_order(t.swimmer.kernel, *a, internal=coordinates == "internal",
                                 blocked=False)


def _envs() -> None:
    """The environments' compiled step in each observation mode, single and vectorized."""
    import numpy as np

    from rhddp.envs import SwimmerEnv, SwimmerVectorEnv

    for angles in ("wrapped", "raw", "sincos"):
        for dtype in (np.float32, np.float64):
            env = SwimmerEnv(3, dtype=dtype, angles=angles)
            env.reset(seed=0)
            for _ in range(2):
                env.step(env.action_space.sample())
            vec = SwimmerVectorEnv(4, 3, dtype=dtype, angles=angles)
            vec.reset(seed=0)
            for _ in range(2):
                vec.step(vec.action_space.sample())


#: The warm-up's parts, each in its own process when several cores are free: their kernels'
#: signatures hardly overlap (numba saves a function's cache index whole, so two processes
#: adding signatures to the same function at the same moment could lose one: it would only
#: be compiled again later).
PARTS = {
    "float64": lambda: _swimmer(_dtype("float64")),
    "float32+envs": lambda: (_swimmer(_dtype("float32")), _envs()),
}


def _dtype(name: str):
    import torch

    return getattr(torch, name)


def warm_part(name: str) -> None:
    """Part ``name`` of :data:`PARTS`, with numba on one thread and on all (the serial and
    the threaded kernels)."""
    import numba

    threads = numba.get_num_threads()
    try:
        for n in sorted({1, threads}):
            numba.set_num_threads(n)
            PARTS[name]()
    finally:
        numba.set_num_threads(threads)


def warm_up(processes: int = 1) -> float:
    """Call every kernel once with the tests' argument types, the parts in up to
    ``processes`` processes at once (this one and subprocesses of this script); returns the
    seconds it took."""
    t0 = time.perf_counter()
    names = list(PARTS)
    others = names[1:] if processes > 1 else []
    path = [str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in path if p)}
    jobs = [subprocess.Popen([sys.executable, __file__, name], env=env) for name in others]
    for name in names:
        if name not in others:
            warm_part(name)
    for job in jobs:
        if job.wait() != 0:
            raise RuntimeError(f"the numba warm-up's part {job.args[-1]!r} failed")
    return time.perf_counter() - t0


if __name__ == "__main__":
    if len(sys.argv) > 1:
        for part in sys.argv[1:]:
            warm_part(part)
    else:
        print(f"numba kernels warmed up in {warm_up(processes=2):.1f} s")
