"""One compile per kernel signature across the pytest-xdist workers of a fresh clone.

The package's kernels are ``@numba.njit(cache=True)``: a signature is compiled on its first
call and saved in the source's ``__pycache__``, where later processes load it. In a fresh
clone two workers that call the same kernel at about the same time both compile it (about a
tenth of a fresh clone's compile time, docs/studies/test_warmup.md). :func:`install` wraps numba's
``Dispatcher.compile`` so that compiling a signature of a cached ``rhddp`` function holds an
exclusive ``flock`` named after the function and signature: a worker that needs a signature
another worker is compiling waits for it and then, numba's own first step in ``compile``,
loads it from the on-disk cache instead of compiling it again. Waiting never takes longer
than compiling: the other worker started first.

No deadlock between workers: a compilation holds its lock while it compiles the functions it
calls, whose locks are taken in the order of the call graph, which has no cycles. Within a
worker, numba's own compiler lock is taken inside this one at the top and outside it for a
callee, so two threads compiling *different* functions at once could deadlock; the tests'
threads (``rhddp._threads.run_parallel``) call a kernel together only on the same function
and signature, whose lock the second thread waits for (the forms tried that cover it were
slower: docs/studies/test_warmup.md). Installed by the root ``conftest.py`` in xdist
workers only (one process has no one to share with).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import tempfile
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]


def lock_dir() -> Path:
    """The lock files' folder: one per checkout, in the temp dir (never in the tree)."""
    tag = hashlib.sha1(str(_ROOT).encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"rhddp-numba-locks-{tag}"
    path.mkdir(exist_ok=True)
    return path


def install() -> None:
    from numba.core.caching import NullCache
    from numba.core.dispatcher import Dispatcher

    if getattr(Dispatcher.compile, "_rhddp_locked", False):
        return
    original = Dispatcher.compile
    folder = lock_dir()

    def compile(self, sig):  # noqa: A001 - numba's name
        module = getattr(self.py_func, "__module__", "") or ""
        if not module.startswith("rhddp") or isinstance(self._cache, NullCache):
            return original(self, sig)
        key = f"{module}.{self.py_func.__qualname__}{sig}"
        path = folder / (hashlib.sha1(key.encode()).hexdigest() + ".lock")
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            return original(self, sig)  # loads from the cache if another worker saved it
        finally:
            os.close(fd)  # releases the lock

    compile._rhddp_locked = True
    Dispatcher.compile = compile
