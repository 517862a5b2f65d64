"""The swimmer task's compiled solver hooks (docs/design.md §4): solver work done by the numba
kernels of :mod:`rhddp.swimmer.kernel` for :class:`rhddp.swimmer.task.SwimmerTask`.

:func:`open_loop_rollout` runs the solver's initial rollout, :func:`policy_rollout` the line
search's closed-loop rollouts and :func:`cloud_residuals` the collocation cloud's next-state
residuals (it knows the cloud's layout). Each returns None
where the compiled kernel does not apply, and the solver's own torch code runs instead: the
torch backend, gradients or dual tangents, non-CPU tensors, tensors not of the swimmer's
dtype, or fewer samples than one blocked batch of the kernel.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:  # only the annotations: the hooks reach the swimmer's kernel through
    from rhddp.swimmer.model import Swimmer  # its public handle (Swimmer.kernel, .uses_kernel)

try:
    from rhddp.swimmer.kernel import _BLOCKED_MIN_BATCH
except ImportError:  # pragma: no cover - numba missing (the swimmer then has no kernel)
    _BLOCKED_MIN_BATCH = 0


def _compiled_batch(swimmer: Swimmer, count: int, *tensors: torch.Tensor) -> bool:
    """The compiled batch kernels (rollouts, clouds) apply: ``count`` samples, at least a
    blocked batch, and tensors the kernel takes as they are (the swimmer's dtype)."""
    return (count >= _BLOCKED_MIN_BATCH and swimmer.uses_kernel(*tensors)
            and all(t.dtype == swimmer.dtype for t in tensors))


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.contiguous().numpy()


def open_loop_rollout(swimmer: Swimmer, x0: torch.Tensor, U: torch.Tensor, *,
                      internal: bool = False):
    """The solver's initial rollout ``X (B, N+1, n)`` from ``x0 (B, n)`` under ``U (B, N, m)``
    in compiled code: bitwise the states ``N`` calls of the swimmer's step give, without their
    per-call overhead. None where the compiled kernel does not apply (module docstring)."""
    if not (swimmer.uses_kernel(x0, U) and x0.dtype == U.dtype == swimmer.dtype):
        return None
    return torch.from_numpy(swimmer.kernel.rollout(_numpy(x0), _numpy(U), internal=internal))


def policy_rollout(swimmer: Swimmer, x0: torch.Tensor, X: torch.Tensor, U_ff: torch.Tensor,
                   K: torch.Tensor, *, internal: bool = False):
    """Closed-loop rollouts of the policies ``u_t = U_ff[b, a, t] + K[b, t] (x_t − X[b, t])``
    from ``x0 (B, n)`` (absolute or, ``internal``, internal states), in compiled code.

    X: (B, N+1, n) nominal; U_ff: (B, A, N, m); K: (B, N, m, n) ->
    ``(X^ (B, A, N+1, n), U^ (B, A, N, m))``, or None where the compiled kernel does not
    apply (module docstring; here fewer than 10 rollouts).
    """
    B, A, N, m = U_ff.shape
    if not _compiled_batch(swimmer, B * A, x0, X, U_ff, K):
        return None
    owner = np.repeat(np.arange(B, dtype=np.int64), A)
    x0s = np.repeat(_numpy(x0), A, axis=0)
    Xh, Uh = swimmer.kernel.policy_rollout(x0s, _numpy(X), _numpy(U_ff).reshape(B * A, N, m),
                                            _numpy(K), owner, internal=internal)
    n = X.shape[-1]
    return (torch.from_numpy(Xh).reshape(B, A, N + 1, n),
            torch.from_numpy(Uh).reshape(B, A, N, m))


def cloud_residuals(swimmer: Swimmer, X: torch.Tensor, U: torch.Tensor, offsets: torch.Tensor,
                    *, internal: bool = False):
    """The collocation cloud's next-state residuals in compiled code.

    X: (B, N+1, n) nominal (absolute or, ``internal``, internal states), U: (B, N, m),
    offsets: (p, n+m) -> ``dY (B, N, p, 1+n) = [1, F(x_k + dx_i, u_k + du_i) − x_{k+1}]``
    and, for internal states, each point's ``(cos, sin) (B, N, p, 2)`` of the rotation ``R``
    with ``z'[:2] = R z[:2] + c`` (docs/design.md §4, "Target-affine samples"; None for
    absolute ones); or None where the compiled kernel does not apply (module docstring).
    """
    B, N1, n = X.shape
    p = offsets.shape[0]
    if not _compiled_batch(swimmer, B * (N1 - 1) * p, X, U, offsets):
        return None
    offs = _numpy(offsets)
    expand = per_cloud(offsets, "expansion", lambda: kernel_expansion(offs))
    out = swimmer.kernel.cloud_residuals(_numpy(X), _numpy(U), offs, internal=internal,
                                          expand=expand, rotations=internal)
    dY, rot = out if internal else (out, None)
    dY = torch.from_numpy(dY).reshape(B, N1 - 1, p, 1 + n)
    return dY, None if rot is None else torch.from_numpy(rot).reshape(B, N1 - 1, p, 2)


_PER_CLOUD: dict[tuple, tuple] = {}


def per_cloud(offsets: torch.Tensor, what, compute):
    """``compute()`` once per cloud: cached by the offsets tensor's identity and version (the
    solver passes the same cached cloud at every step, ``CollocationCloud.cached``); the entry
    holds the tensor, so its id is not reused while cached."""
    key = (id(offsets), what)
    hit = _PER_CLOUD.get(key)
    if hit is not None and hit[0] is offsets and hit[1] == offsets._version:
        return hit[2]
    value = compute()
    if len(_PER_CLOUD) >= 32:
        _PER_CLOUD.clear()
    _PER_CLOUD[key] = (offsets, offsets._version, value)
    return value


def target_affine_expansion(offs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Which points of a cloud ``offs (p, n+m)`` the kernel must step, and how the others
    follow (docs/design.md §4, "Target-affine samples"), or None when none follows.

    A point whose offset differs from another point's only in the first two entries (the
    target in internal states, the position in absolute ones) follows from it: those entries
    enter one step affinely (a rotation and a shift for internal states, a shift for absolute
    ones) and no other entry depends on them. The minimal cloud of a 10-link swimmer has 65
    such points of 561 (the ``±e_p`` and ``e_p + e_j`` of the two target entries). Returns
    ``(computed (pc,), source (p,), shift (p, 2))``: the points to step; for each point, the
    index into ``computed`` of the point it is taken from (itself for a computed one) and the
    difference of their first two entries.
    """
    base: dict[bytes, int] = {}
    for i, row in enumerate(offs):  # the points with zero target entries, by their rest
        if row[0] == 0.0 and row[1] == 0.0:
            base.setdefault((row[2:] + 0.0).tobytes(), i)  # + 0.0: -0.0 is 0.0
    src = np.arange(len(offs))
    for i, row in enumerate(offs):
        j = base.get((row[2:] + 0.0).tobytes())
        if j is not None and j != i:
            src[i] = j
    out = None
    if (src != np.arange(len(offs))).any():
        computed = np.flatnonzero(src == np.arange(len(offs)))
        position = np.full(len(offs), -1, dtype=np.int64)
        position[computed] = np.arange(len(computed))
        source = position[src]
        shift = np.ascontiguousarray(offs[:, :2] - offs[src, :2], dtype=np.float64)
        out = (computed, source, shift)
    return out


def kernel_expansion(offs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:func:`target_affine_expansion` as ``Kernel.cloud_residuals`` takes it: the computed
    points' offsets (contiguous) instead of their indices, the shifts in the offsets' dtype;
    built once per cloud (:func:`per_cloud`)."""
    found = target_affine_expansion(offs)
    if found is None:
        return None
    computed, source, shift = found
    return np.ascontiguousarray(offs[computed]), source, shift.astype(offs.dtype)


def distinct_rows(offsets: torch.Tensor, columns: tuple[int, ...]
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """The distinct rows of ``offsets[:, columns]`` and, for each row of ``offsets``, the index
    of its distinct row: ``(rows (q, len(columns)), inverse (p,))``, once per cloud
    (:func:`per_cloud`). A quantity that depends only on those columns (the reward on the target
    entries and the torques) is then computed once per distinct row, with the same arithmetic."""
    def compute():
        sub = offsets[:, list(columns)] + 0.0  # -0.0 is 0.0
        return torch.unique(sub, dim=0, return_inverse=True)
    return per_cloud(offsets, ("distinct", columns), compute)
