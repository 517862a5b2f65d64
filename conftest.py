"""Puts the repository root on ``sys.path`` (pytest's rootdir conftest), so that the tests
import the ``experiments`` package however pytest is started (``pytest`` or
``python -m pytest``)."""
