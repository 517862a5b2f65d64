"""Puts the repository root on ``sys.path`` (pytest's rootdir conftest), so that the tests
import the ``experiments`` package however pytest is started (``pytest`` or
``python -m pytest``); and, with ``RHDDP_TEST_WARMUP=1``, compiles the numba kernels once
into their on-disk cache before pytest-xdist starts its workers (:mod:`tests.numba_warmup`),
so that the workers load them instead of compiling them themselves. Off by default: on this
project's 2-core machine a fresh clone's suite took longer with it than without
(docs/testing.md, "Compiled kernels in a fresh clone")."""

from __future__ import annotations

import os

import pytest

if os.environ.get("PYTEST_XDIST_WORKER"):  # a worker: share compilations with the others
    from tests.numba_compile_lock import install

    install()


@pytest.hookimpl(trylast=True)  # after the terminal reporter is registered, to report to it
def pytest_configure(config) -> None:
    """In the xdist controller only (``-n N`` with N ≥ 1; not in a worker, not in a
    one-process run, whose kernels compile on first use all the same)."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    if config.option.collectonly or os.environ.get("RHDDP_TEST_WARMUP", "0") != "1":
        return
    from tests.numba_warmup import warm_up

    try:
        seconds = warm_up(processes=config.option.numprocesses)
        line = (f"numba kernels compiled or loaded from their cache in {seconds:.1f} s "
                "(tests/numba_warmup.py)")
    except Exception as e:  # an optimisation only: the tests (test_*.py) check the kernels
        line = f"numba warm-up failed ({e!r}): each worker compiles the kernels it calls"
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line(line)
