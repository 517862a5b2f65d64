"""Helpers shared by the receding-horizon benchmarks (``bench_receding.py``,
``bench_controller.py``, ``bench_deadline.py``, ``bench_receding_breakdown.py``,
``bench_qmodels.py``, ``bench_components.py``) and the library-trajectory benchmarks
(``bench_limited_build.py``, ``bench_library_horizon.py``).

Imports of ``rhddp`` stay inside the functions: ``bench_deadline.py`` runs its episodes in
subprocesses that import ``rhddp`` from another git revision's tree, where this module's
helpers must import too.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence

import torch

#: The receding default of iterations per warm re-solve, enough to converge to the tolerance
#: (``RecedingSettings().warm_iterations``; a test checks the two agree).
CONVERGED = 10


def set_threads(threads: int) -> None:
    """torch's and numba's thread counts (numba only where it imports, and at most the threads
    it started with)."""
    torch.set_num_threads(threads)
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except ImportError:
        pass


def median_time(fn: Callable[[], object], repeats: int = 20,
                clock: Callable[[], float] = time.perf_counter) -> float:
    """Median seconds of ``repeats`` calls of ``fn()`` after one untimed call, read on
    ``clock`` (wall time by default; ``time.thread_time`` for thread CPU seconds)."""
    fn()
    ts = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        ts.append(clock() - t0)
    return statistics.median(ts)


def step_times(sw, internal: bool, repeats: int, samples: int = 8192) -> list[float]:
    """Thread seconds per sample of each of ``repeats`` calls of swimmer ``sw``'s compiled
    step (``sw.kernel.step``, blocked) on ``samples`` seeded random states and controls,
    after one untimed call; internal states with ``internal``. At the caller's thread
    settings: one thread is the kernel's RK4 throughput that ``bench_qmodel_cost.py`` and
    ``bench_deadline.py`` print beside their times."""
    import numpy as np

    n = 2 * sw.n_links + 3 if internal else sw.state_dim
    rng = np.random.default_rng(0)
    X = 0.3 * rng.normal(size=(samples, n))
    U = rng.normal(size=(samples, sw.action_dim))
    sw.kernel.step(X, U, internal=internal)
    ts = []
    for _ in range(repeats):
        t0 = time.thread_time()
        sw.kernel.step(X, U, internal=internal)
        ts.append((time.thread_time() - t0) / samples)
    return ts


def percentile(values: Sequence[float], q: float) -> float:
    """Nearest-rank percentile: the smallest value with at least ``q`` % of the values at or
    below it (p99 of 220 steps: the third largest)."""
    v = sorted(values)
    return v[max(0, math.ceil(q / 100 * len(v)) - 1)]


def trajectory_library(points: int, queries: int, d: int):
    """A trajectory-like library (100 seeded random walks of ``points // 100`` internal states)
    and ``queries`` query states near its points: ``(TrajectoryLibrary, (queries, nz))``."""
    from rhddp import TrajectoryLibrary
    from rhddp.swimmer import internal_dim

    g = torch.Generator().manual_seed(0)
    nz, m = internal_dim(d), d - 1
    walks = torch.randn(100, points // 100, nz, generator=g, dtype=torch.float64) * 0.1
    z = torch.cumsum(walks, 1).reshape(-1, nz)
    lib = TrajectoryLibrary(z=z, u=torch.randn(len(z), m, generator=g, dtype=torch.float64),
                            K=torch.randn(len(z), m, nz, generator=g, dtype=torch.float64),
                            metadata={"n_links": d})
    q = z[torch.randint(0, len(z), (queries,), generator=g)]
    return lib, q + 0.05 * torch.randn(queries, nz, generator=g, dtype=torch.float64)


def jumped_target(sw, x: torch.Tensor) -> torch.Tensor:
    """The deadline episode's surprise: 3 m to the side of the nose, in the world frame.
    ``x: (1, n)`` world state; returns ``(1, 2)``."""
    return sw.nose(x) + torch.tensor([[0.0, 3.0]], dtype=sw.dtype)


def report(sections: Sequence[Sequence[str]], threads: int, out: str | None) -> str:
    """The benchmark's report: ``threads: N``, then the sections separated by blank lines;
    printed, and written to ``out`` (markdown) when given. Returns the text."""
    lines = [f"threads: {threads}", ""]
    for i, section in enumerate(sections):
        lines += ([""] if i else []) + list(section)
    text = "\n".join(lines)
    print("\n" + text)
    sys.stdout.flush()
    if out:
        with open(out, "w") as fh:
            fh.write(text + "\n")
    return text


def trajectory_args(doc: str, argv: list[str] | None, *, links: list[int], trajectories: int):
    """The parsed arguments of the benchmarks that time library trajectories
    (``bench_limited_build.py``, ``bench_library_horizon.py``): ``--links``,
    ``--trajectories``, ``--steps``, ``--repeats``, ``--threads``, ``--seed`` and ``--write``
    (a markdown file, its JSON beside it); bad values exit naming them."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=links)
    ap.add_argument("--trajectories", type=int, default=trajectories)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", default=None)
    a = ap.parse_args(argv)
    for name in ("trajectories", "repeats", "threads"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} must be >= 1, got {getattr(a, name)}")
    if a.steps < 2:  # (the warm re-solves are steps 1 on)
        ap.error(f"--steps must be >= 2, got {a.steps}")
    if a.write is not None and not a.write.endswith(".md"):
        ap.error(f"--write takes a markdown file (its JSON goes beside it), got {a.write!r}")
    for d in a.links:
        if not 3 <= d <= 10:
            ap.error(f"--links takes 3 to 10 links, got {d}")
    return a


def write_json_beside(out_md: str, data: dict) -> None:
    """``data`` as JSON beside the markdown report ``out_md`` (its suffix ``.json``)."""
    import json
    from pathlib import Path

    Path(out_md).with_suffix(".json").write_text(json.dumps(data, indent=1) + "\n")
