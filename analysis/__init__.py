"""Reproduction: the figure scripts (``fig1a`` … ``speed``, jupytext percent files) and their
helpers (``all``, ``common``, ``metrics``, ``results``, ``jobs``), which draw
docs/results.md from the pipeline's data; investigation: :mod:`analysis.studies`, the
studies behind a figure and their diagnostics (docs/studies/)."""
