"""Compatibility path: internal coordinates live in :mod:`rhddp.swimmer.coordinates`."""

from rhddp.swimmer.coordinates import from_internal, internal_dim, internal_slices, to_internal

__all__ = ["from_internal", "internal_dim", "internal_slices", "to_internal"]
