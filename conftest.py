"""Puts the repository root on ``sys.path`` (pytest's rootdir conftest), so that the tests
import the ``experiments`` package however pytest is started (``pytest`` or
``python -m pytest``); and, in a pytest-xdist worker, makes the workers share their numba
compilations (:mod:`tests.numba_compile_lock`; docs/testing.md, "Compiled kernels in a fresh
clone")."""

from __future__ import annotations

import os

# The pipeline's trajectory store (runtime.store, default ${out_dir}/store) of runs that tests
# start with their own output directory but the default out_dir: a scratch directory, never
# the repository's outputs/ (a test that checks the store names its own).
if "RHDDP_STORE" not in os.environ:
    import tempfile

    os.environ["RHDDP_STORE"] = tempfile.mkdtemp(prefix="rhddp-test-store-")

if os.environ.get("PYTEST_XDIST_WORKER"):  # a worker: share compilations with the others
    from tests.numba_compile_lock import install

    install()
