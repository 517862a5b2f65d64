"""Row selection of the solver's per-problem tensors (first dimension ``B``).

``index_select`` / ``index_copy_`` give the same numbers as ``value[idx]`` and
``value[idx] = new`` for a 1-D long index, without advanced indexing's overhead, which
dominates on the solver's small tensors (tens of microseconds a call).
"""

from __future__ import annotations

import torch
from torch import Tensor


def rows(value: Tensor, idx: Tensor) -> Tensor:
    """``value[idx]`` for row indices idx: (b,) (``index_select``, the same numbers without
    advanced indexing's overhead on small tensors)."""
    if isinstance(idx, Tensor) and idx.dim() == 1 and idx.dtype == torch.long:
        return value.index_select(0, idx)
    return value[idx]


def set_rows(value: Tensor, idx: Tensor, new: Tensor) -> None:
    """``value[idx] = new`` for row indices idx: (b,) (``index_copy_`` where the shapes
    match)."""
    if (isinstance(idx, Tensor) and idx.dim() == 1 and idx.dtype == torch.long
            and new.shape == (idx.shape[0], *value.shape[1:]) and new.dtype == value.dtype):
        value.index_copy_(0, idx, new)
    else:
        value[idx] = new
