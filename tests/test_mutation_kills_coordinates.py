"""Tests written for mutants of rhddp/swimmer/coordinates.py that the other tests let live
(docs/testing.md, "Mutation testing")."""

from __future__ import annotations
