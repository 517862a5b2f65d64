"""A safe OpenMP wait policy for the package's users, set before torch or numba start their
thread pools.

OpenMP's default policy lets a worker thread spin (busy-wait) for a while after each parallel
region instead of sleeping. For the solver's many small parallel calls (hundreds of tiny
batched Cholesky factorizations per iteration) that spinning competes with the work itself
for the cores, and on a loaded or shared machine it makes batched solves many times slower.

So ``import rhddp`` (and so any ``import rhddp.<module>``, which imports the package first)
sets ``OMP_WAIT_POLICY=PASSIVE`` in ``os.environ`` unless the user has set the variable to
anything: ``ACTIVE`` or a value of their own is kept. :mod:`rhddp` imports this module before
anything else, so that torch's OpenMP runtime, which reads the variable once when it starts
(at ``import torch``), finds it.

A process that imported torch (or another OpenMP library, e.g. numba's OpenMP threading layer)
*before* rhddp has already started its runtime with the policy it found then: setting the
variable afterwards does not change it. Such a script should import rhddp first, or set
``OMP_WAIT_POLICY=PASSIVE`` in its environment (the Makefile does for ``make`` targets).
"""

from __future__ import annotations

import os
import threading

#: The policy set for users who have not chosen one.
DEFAULT_WAIT_POLICY = "PASSIVE"

os.environ.setdefault("OMP_WAIT_POLICY", DEFAULT_WAIT_POLICY)


# ---------------------------------------------------------------------------------------
# Parallel chunks of the compiled kernels. The kernels release the GIL (numba ``nogil=True``),
# so Python threads run their chunks of a batch in parallel. numba's own ``parallel=True``
# loops would do the same, but one costs more to compile than the kernel it calls (docs/design.md
# §2, "Two implementations of the same equations"; docs/studies/test_warmup.md).
_POOL: list = [None, 0]  # the executor and its number of threads, of this process
_POOL_LOCK = threading.Lock()
#: The pool's thread names: a chunk that itself asks for chunks runs them on its own thread.
_THREAD_PREFIX = "rhddp-kernel"


def _forget_pool() -> None:
    """In a forked child: the parent's threads (and a lock one of them held) do not exist
    here; start a new pool on need."""
    global _POOL_LOCK
    _POOL[0], _POOL[1] = None, 0
    _POOL_LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def _executor(workers: int):
    from concurrent.futures import ThreadPoolExecutor

    with _POOL_LOCK:
        if _POOL[1] < workers:  # a larger pool; the old one is left to finish what it has
            _POOL[0], _POOL[1] = ThreadPoolExecutor(workers, _THREAD_PREFIX), workers
        return _POOL[0]


def run_parallel(fn, arg_tuples) -> None:
    """``fn(*args)`` for every ``args`` of ``arg_tuples``, at once: the first on the calling
    thread, the others on a pool of worker threads (kept for the next call); returns when all
    have finished, re-raising the first exception. For compiled functions that release the
    GIL, each writing its own part of the output, so that the result does not depend on the
    number of threads. Called from one of the pool's own threads, it runs them one after the
    other there (no thread waits for a pool it occupies)."""
    arg_tuples = list(arg_tuples)
    if len(arg_tuples) <= 1 or threading.current_thread().name.startswith(_THREAD_PREFIX):
        for args in arg_tuples:
            fn(*args)
        return
    pool = _executor(len(arg_tuples) - 1)
    futures = [pool.submit(fn, *args) for args in arg_tuples[1:]]
    try:
        fn(*arg_tuples[0])
    finally:
        for f in futures:  # wait for all, even when the first chunk raised
            f.exception()
    for f in futures:
        f.result()
